"""Speed of the software retina: build, sampling and image -> cortical image per frame.

For a retina (default: the shipped 50k-node tessellation on RGB 1280 x 800) it measures the
build time, then per-frame times of ``sample`` and ``to_cortical`` at batch 1 and 8, on one CPU
thread and on all threads (and on CUDA when present), and the per-node reference loop
(``sample_reference``) on an evenly spread subset of nodes, scaled to all nodes, in the same
run, so the speed-up is a ratio measured on the same machine at the same time. Each figure is
the median of ``repeats`` timed runs after one untimed warm-up. Input frames are random uint8
(the content does not change the work done).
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
    #: rows: {"device", "threads", "batch", "sample_ms", "to_cortical_ms"}
    rows: list[dict] = field(default_factory=list)
    reference_ms: float = 0.0
    reference_nodes_timed: int = 0
    cpu_count: int = 0

    def speedup(self) -> float:
        """Reference loop per frame / vectorised sampling per frame (1 thread, batch 8)."""
        best = [r["sample_ms"] for r in self.rows if r["device"] == "cpu" and r["threads"] == 1
                and r["batch"] == 8]
        return self.reference_ms / best[0] if best else float("nan")


def _no_sync() -> None:
    pass


def _median_time(fn: Callable[[], object], repeats: int, sync: Callable[[], None]) -> float:
    fn()
    sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_retina(
    tessellation: str = "50k",
    width: int = 1280,
    height: int = 800,
    *,
    scale: float = 0.7,
    batches: tuple[int, ...] = (1, 8),
    repeats: int = 5,
    reference_nodes: int = 400,
    cuda: bool = True,
    lens_width: float | None = None,
    log: Callable[[str], None] | None = None,
) -> RetinaBenchResult:
    """Run the retina benchmark; see the module docstring."""
    say = log or (lambda _msg: None)
    points = load_tessellation(tessellation)
    t0 = time.perf_counter()
    retina = Retina.build(points, (width, height), rules=FieldRules(lens_width=lens_width))
    build_s = time.perf_counter() - t0
    retina = retina.with_cortical_scale(scale)
    say(f"built {retina!r} in {build_s:.2f} s")
    result = RetinaBenchResult(
        nodes=retina.n_nodes, image_width=width, image_height=height,
        cortical_shape=retina.cortical_shape, cortical_scale=scale, nnz=retina.nnz,
        build_s=build_s, cpu_count=os.cpu_count() or 1,
    )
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
                sample = _median_time(lambda x=batch: retina.sample(x), repeats, _no_sync) / b
                cort = _median_time(lambda x=batch: retina.to_cortical(x), repeats, _no_sync) / b
                result.rows.append({"device": "cpu", "threads": threads, "batch": b,
                                    "sample_ms": sample * 1e3, "to_cortical_ms": cort * 1e3})
                say(f"cpu threads={threads} batch={b}: sample {sample * 1e3:.2f} ms, "
                    f"to_cortical {cort * 1e3:.2f} ms per frame")
        torch.set_num_threads(1)
        # Reference loop on an evenly spread subset (centre to periphery), scaled to all nodes.
        idx = np.linspace(0, retina.n_nodes - 1, min(reference_nodes, retina.n_nodes)).astype(int)
        t0 = time.perf_counter()
        sample_reference(frames[0], retina.table[idx], retina.fixation)
        result.reference_ms = (time.perf_counter() - t0) * 1e3 * retina.n_nodes / len(idx)
        result.reference_nodes_timed = len(idx)
        say(f"reference loop: {result.reference_ms:.0f} ms per frame (from {len(idx)} nodes)")
    finally:
        torch.set_num_threads(previous_threads)
        cv2.setNumThreads(previous_cv2)

    if cuda and torch.cuda.is_available():
        retina.to("cuda")
        for b in batches:
            batch = torch.from_numpy(frames[:b]).cuda()
            sync = torch.cuda.synchronize
            sample = _median_time(lambda x=batch: retina.sample(x), repeats, sync) / b
            cort = _median_time(lambda x=batch: retina.to_cortical(x), repeats, sync) / b
            result.rows.append({"device": "cuda", "threads": 0, "batch": b,
                                "sample_ms": sample * 1e3, "to_cortical_ms": cort * 1e3})
        retina.to("cpu")
    return result
