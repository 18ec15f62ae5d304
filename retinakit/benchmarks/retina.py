"""Speed of the software retina: build, sampling and image -> cortical image per frame.

For a retina (default: the shipped 50k-node tessellation on RGB 1280 x 800) it measures the
build time, then per-frame times of ``sample`` and ``to_cortical`` at batch 1 and 8, on one
CPU thread and on all threads (and on CUDA when present, batches up to 64), for the torch path
(the sparse products, ``backend="torch"``) and the native path (the C kernels of
``retina/fast.py``, one thread, ``backend="native"``) side by side, and the per-node reference
loop (``sample_reference``) on an evenly spread subset of nodes, scaled to all nodes.
Everything is timed in the same run and the same way: one untimed warm-up of each, then
``repeats`` timed rounds in which the contenders of a row run in turn (a change of machine
load hits both), the median reported. One-thread rows also give the median CPU time of the
calling thread (``*_cpu_ms``), which another process on the same cores inflates much less than
the wall time. Input frames are random uint8 (the content does not change the work done).

With ``retinavision=`` (a RetinaVision node table, ``bench retina --retinavision``) it times
the retinas ``retina import`` makes of it, one per kernel placement (``centres``: sub-pixel and
rounded), side by side in the same rounds; every row names its ``centres``.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch

from retinakit.retina import fast
from retinakit.retina.receptive_fields import FieldRules, sample_reference
from retinakit.retina.retina import Retina
from retinakit.retina.tessellation import load_tessellation


@dataclass
class RetinaBenchResult:
    """The figures of one ``bench retina`` run (times in ms per frame unless named otherwise)."""

    nodes: int
    image_width: int
    image_height: int
    cortical_shape: tuple[int, int]
    cortical_scale: float
    nnz: int
    build_s: float
    #: rows: {"device", "threads", "batch", "path", "sample_ms", "to_cortical_ms",
    #: "sample_cpu_ms", "to_cortical_cpu_ms"} (CPU times on one-thread rows, else None)
    rows: list[dict] = field(default_factory=list)
    reference_ms: float = 0.0
    reference_cpu_ms: float = 0.0
    reference_nodes_timed: int = 0
    cpu_count: int = 0
    #: The native kernels that ran ("avx512", "scalar"), or None (extension not built).
    native: str | None = None
    lens_width: float | None = None
    repeats: int = 0
    #: The RetinaVision node table timed instead of a tessellation (else None), and the kernel
    #: placements timed side by side (rows' "centres"; [None] for a tessellation's retina).
    retinavision: str | None = None
    centres: list = field(default_factory=lambda: [None])

    def row(self, path: str, batch: int, threads: int = 1, device: str = "cpu",
            centres: str | None = None) -> dict | None:
        """The row of these settings (``centres``: default the first placement timed)."""
        centres = centres or self.centres[0]
        for r in self.rows:
            if (r["device"], r["threads"], r["batch"], r["path"], r.get("centres")) == (
                    device, threads, batch, path, centres):
                return r
        return None

    def speedup(self) -> float:
        """Reference loop per frame / the fastest sampling per frame (1 thread, batch 8)."""
        best = [r["sample_ms"] for r in self.rows if r["device"] == "cpu" and r["threads"] == 1
                and r["batch"] == 8]
        return self.reference_ms / min(best) if best else float("nan")

    def native_speedup(self, batch: int, key: str = "to_cortical_ms") -> float:
        """torch path / native path on one thread at ``batch`` (``key``: which figure)."""
        old, new = self.row("torch", batch), self.row("native", batch)
        if old is None or new is None or not new.get(key):
            return float("nan")
        return old[key] / new[key]


def _no_sync() -> None:
    pass


def _median_times(
    fns: dict[str, Callable[[], object]], repeats: int, sync: Callable[[], None]
) -> dict[str, tuple[float, float]]:
    """{name: (median wall s, median CPU s of this thread)}: each warmed up once, then
    ``repeats`` rounds in which every contender runs once, in turn."""
    for fn in fns.values():
        fn()
        sync()
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            sync()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.thread_time() - c0)
    return {k: (statistics.median(wall[k]), statistics.median(cpu[k])) for k in fns}


def _median_time(fn: Callable[[], object], repeats: int, sync: Callable[[], None]) -> float:
    """Median wall time of ``fn`` over ``repeats`` runs after one untimed warm-up."""
    return _median_times({"fn": fn}, repeats, sync)["fn"][0]


def bench_retina(
    tessellation: str = "50k",
    width: int = 1280,
    height: int = 800,
    *,
    scale: float = 0.7,
    batches: tuple[int, ...] = (1, 8),
    cuda_batches: tuple[int, ...] = (1, 8, 64, 256),
    repeats: int = 5,
    reference_nodes: int = 400,
    cuda: bool = True,
    lens_width: float | None = None,
    retinavision: str | None = None,
    log: Callable[[str], None] | None = None,
) -> RetinaBenchResult:
    """Run the retina benchmark; see the module docstring."""
    say = log or (lambda _msg: None)
    retinas: dict[str | None, Retina] = {}
    builds: dict[str | None, float] = {}
    if retinavision is None:
        points = load_tessellation(tessellation)
        t0 = time.perf_counter()
        retinas[None] = Retina.build(points, (width, height),
                                     rules=FieldRules(lens_width=lens_width))
        builds[None] = time.perf_counter() - t0
    else:
        from retinakit.retina.interop import CENTRES, import_retinavision
        from retinakit.retina.retina import retinavision_fixation

        table = import_retinavision(retinavision)
        for centres in CENTRES:  # as `retina import` makes them
            t0 = time.perf_counter()
            retinas[centres] = Retina.build(table, (width, height),
                                            retinavision_fixation((width, height)),
                                            centres=centres)
            builds[centres] = time.perf_counter() - t0
    for key in retinas:
        retinas[key] = retinas[key].with_cortical_scale(scale)
        say(f"built {retinas[key]!r}{f' ({key} centres)' if key else ''} in "
            f"{builds[key]:.2f} s")
    retina = next(iter(retinas.values()))
    result = RetinaBenchResult(
        nodes=retina.n_nodes, image_width=width, image_height=height,
        cortical_shape=retina.cortical_shape, cortical_scale=scale, nnz=retina.nnz,
        build_s=next(iter(builds.values())), cpu_count=os.cpu_count() or 1, native=fast.isa(),
        lens_width=lens_width, repeats=repeats, retinavision=retinavision,
        centres=list(retinas),
    )
    native = fast.available() and all(r._native_plan("kernels") is not None
                                      for r in retinas.values())
    backends = ("torch", "native") if native else ("torch",)
    if not native:
        say("native path not measured: " + (fast.unavailable_reason()
                                            or "the fields are not dense rectangles"))
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (max(batches), height, width, 3), dtype=np.uint8)

    previous_threads = torch.get_num_threads()
    previous_cv2 = cv2.getNumThreads()
    all_threads = os.cpu_count() or 1
    try:
        for threads in sorted({1, all_threads}):
            torch.set_num_threads(threads)
            cv2.setNumThreads(threads)
            for b in batches:
                batch = torch.from_numpy(frames[:b])
                fns = {}
                for key, ret in retinas.items():
                    for be in backends:
                        fns[("sample", be, key)] = (
                            lambda x=batch, be=be, r=ret: r.sample(x, backend=be))
                        fns[("to_cortical", be, key)] = (
                            lambda x=batch, be=be, r=ret: r.to_cortical(x, backend=be))
                times = _median_times(fns, repeats, _no_sync)
                for key in retinas:
                    for be in backends:
                        (s_wall, s_cpu), (c_wall, c_cpu) = (times[("sample", be, key)],
                                                            times[("to_cortical", be, key)])
                        one = threads == 1
                        result.rows.append({
                            "device": "cpu", "threads": threads, "batch": b, "path": be,
                            "centres": key,
                            "sample_ms": s_wall / b * 1e3, "to_cortical_ms": c_wall / b * 1e3,
                            "sample_cpu_ms": s_cpu / b * 1e3 if one else None,
                            "to_cortical_cpu_ms": c_cpu / b * 1e3 if one else None,
                        })
                        say(f"cpu threads={threads} batch={b} {be}"
                            f"{f' {key}' if key else ''}: sample {s_wall / b * 1e3:.2f} ms, "
                            f"to_cortical {c_wall / b * 1e3:.2f} ms per frame")
        torch.set_num_threads(1)
        # Reference loop on an evenly spread subset (centre to periphery), scaled to all nodes;
        # warmed up and timed as the rest.
        idx = np.linspace(0, retina.n_nodes - 1, min(reference_nodes, retina.n_nodes)).astype(int)
        sub = retina.table[idx]
        ref = _median_times({"ref": lambda: sample_reference(frames[0], sub, retina.fixation)},
                            repeats, _no_sync)["ref"]
        result.reference_ms = ref[0] * 1e3 * retina.n_nodes / len(idx)
        result.reference_cpu_ms = ref[1] * 1e3 * retina.n_nodes / len(idx)
        result.reference_nodes_timed = len(idx)
        say(f"reference loop: {result.reference_ms:.0f} ms per frame (from {len(idx)} nodes)")
    finally:
        torch.set_num_threads(previous_threads)
        cv2.setNumThreads(previous_cv2)

    if cuda and torch.cuda.is_available():
        for ret in retinas.values():
            ret.to("cuda")
        for b in cuda_batches:
            batch = torch.randint(0, 256, (b, height, width, 3), dtype=torch.uint8,
                                  device="cuda")
            fns = {}
            for key, ret in retinas.items():
                fns[("sample", key)] = lambda x=batch, r=ret: r.sample(x)
                fns[("to_cortical", key)] = lambda x=batch, r=ret: r.to_cortical(x)
            times = _median_times(fns, repeats, torch.cuda.synchronize)
            for key in retinas:
                result.rows.append({
                    "device": "cuda", "threads": 0, "batch": b, "path": "torch", "centres": key,
                    "sample_ms": times[("sample", key)][0] / b * 1e3,
                    "to_cortical_ms": times[("to_cortical", key)][0] / b * 1e3,
                    "sample_cpu_ms": None, "to_cortical_cpu_ms": None,
                })
        for ret in retinas.values():
            ret.to("cpu")
    return result
