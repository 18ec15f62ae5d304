"""The file a ``retinakit bench ... --json PATH`` writes: the figures and the state they were
measured in.

Benchmark figures on a shared machine mean little without that state (this project's machine
varies ~2.5x between sessions), so every record carries the machine (CPUs, load average when the
bench started), the software versions and the command's options; RESULTS.md's benchmark tables
are printed from these files (``retinakit report``: :mod:`retinakit.report.bench`), never typed
in.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
from pathlib import Path
from typing import Any

from retinakit.allocator import keeps_freed_memory
from retinakit.artifacts import software_versions


def machine_state() -> dict[str, Any]:
    """CPUs, the CPU's name and whether it has bf16 units, the 1/5/15-min load averages, and
    whether malloc keeps freed memory (retinakit/allocator.py), as a bench starts."""
    state: dict[str, Any] = {"cpu_count": os.cpu_count(), "machine": platform.machine(),
                             "keeps_freed_memory": keeps_freed_memory()}
    try:
        state["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every OS
        state["load_average"] = None
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        state["cpu"] = names[0] if names else None
    except OSError:  # pragma: no cover - not Linux
        state["cpu"] = None
    try:
        import torch

        from retinakit.vision.precision import native_bf16

        state["torch_threads"] = torch.get_num_threads()
        state["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
        # whether bf16 figures are the CPU's bf16 units or slow kernels (vision/precision.py)
        state["cpu_bf16_units"] = native_bf16(torch.device("cpu"))
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    return state


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def bench_record(bench: str, figures: dict[str, Any], options: dict[str, Any],
                 machine: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON document of one bench run: ``figures`` (dataclasses become dicts) at the top
    level, beside ``bench``, ``options``, ``machine`` (pass the state taken *before* the run)
    and ``software``."""
    return {
        "bench": bench,
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "options": _plain(options),
        "machine": machine if machine is not None else machine_state(),
        "software": software_versions(),
        **_plain(figures),
    }


def write_bench_json(path: str | os.PathLike, record: dict[str, Any]) -> Path:
    """Write ``record`` as indented JSON (``-`` prints it on stdout); returns the path."""
    text = json.dumps(record, indent=1, default=str) + "\n"
    if str(path) == "-":
        print(text, end="")
        return Path("-")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return out


def read_bench_json(path: str | os.PathLike) -> dict[str, Any]:
    """A record written by :func:`write_bench_json`."""
    return json.loads(Path(path).read_text())
