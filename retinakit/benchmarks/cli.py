"""How long the ``retinakit`` command line takes to start: ``retinakit --help`` and every
``retinakit CMD --help``, each in a fresh Python process (the median of ``repeats`` runs).

A user waits for the interpreter, the imports and the help's rendering, so each figure is the
wall time of the whole child process, as the console script runs it. The baseline is the eager
start-up the CLI had before #55: the same child, but importing first the library modules the
command modules imported as they loaded then (:data:`BASELINE_IMPORTS`, which bring in torch,
h5py, cv2 and scipy). It runs in the same rounds, alternating with the lazy start-up, so the
ratio compares two figures taken in the same machine state.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

#: What ``cli/commands/*.py`` imported at module level before #55 (train_vision.py, export.py,
#: zoo.py, inspect.py, evaluate.py, bench_artifacts.py): the baseline's eager start-up. Its
#: child ends up with the modules that CLI's --help held (checked against 3390b86's: 1,603),
#: plus this bench's own command module.
BASELINE_IMPORTS = (
    "retinakit.vision.train",
    "retinakit.zoo.export",
    "retinakit.zoo.registry",
    "retinakit.inspection",
    "retinakit.artifacts",
    "retinakit.benchmarks.artifacts",
    "retinakit.benchmarks.record",
)

#: Libraries a ``--help`` must not load (tests/test_cli_startup.py checks every command's).
HEAVY_MODULES = ("torch", "pybullet", "stable_baselines3", "ray", "cv2", "matplotlib", "h5py",
                 "scipy", "gymnasium", "tensorboard", "pyarrow", "pandas", "imageio", "minari")

# The child runs the CLI package at cli_dir (installed as `retinakit_cli`, or a checkout's
# `cli/` folder, which has another name) with the retinakit of this process, as the console
# script does: `from retinakit_cli.main import main; main()`.
_CHILD = """import sys
{pre}sys.path.insert(0, {root!r})
import importlib.util as _u
_s = _u.spec_from_file_location('retinakit_cli', {init!r}, submodule_search_locations=[{cli!r}])
_m = _u.module_from_spec(_s); sys.modules['retinakit_cli'] = _m; _s.loader.exec_module(_m)
sys.argv[0] = 'retinakit'
from retinakit_cli.main import main
main()
"""


@dataclass
class CliStartResult:
    """Start-up of one ``retinakit ... --help``: median seconds of the lazy start-up, and of the
    eager baseline where it was timed."""

    command: str
    seconds: float
    baseline_seconds: float | None = None


def child_code(cli_dir: str | os.PathLike, baseline: bool = False) -> str:
    """The ``python -c`` program that runs the CLI at ``cli_dir`` (eagerly with ``baseline``)."""
    import retinakit

    root = str(Path(retinakit.__file__).resolve().parents[1])
    cli = str(Path(cli_dir).resolve())
    pre = f"import {', '.join(BASELINE_IMPORTS)}\n" if baseline else ""
    return _CHILD.format(pre=pre, root=root, init=str(Path(cli) / "__init__.py"), cli=cli)


def time_command(code: str, argv: Sequence[str]) -> float:
    """Wall seconds of ``python -c code *argv`` (it must exit 0)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *argv], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"retinakit {' '.join(argv)} exited {done.returncode}: {last}")
    return seconds


def bench_cli(cli_dir: str | os.PathLike, commands: Sequence[Sequence[str]], repeats: int = 3,
              baseline: Sequence[Sequence[str]] = (("--help",),)) -> list[CliStartResult]:
    """Median start-up seconds of each argv in ``commands`` (each ends in ``--help``), and of
    those also in ``baseline`` with the eager imports, timed in alternating rounds."""
    lazy, eager = child_code(cli_dir), child_code(cli_dir, baseline=True)
    wanted = {tuple(b) for b in baseline}
    times: dict[tuple[str, ...], list[float]] = {tuple(c): [] for c in commands}
    eager_times: dict[tuple[str, ...], list[float]] = {c: [] for c in times if c in wanted}
    time_command(lazy, ["--help"])  # untimed: the first run reads the files from disk
    for _ in range(repeats):
        for argv in times:
            times[argv].append(time_command(lazy, argv))
            if argv in eager_times:
                eager_times[argv].append(time_command(eager, argv))
    return [
        CliStartResult(
            "retinakit " + " ".join(argv),
            statistics.median(t),
            statistics.median(eager_times[argv]) if argv in eager_times else None,
        )
        for argv, t in times.items()
    ]
