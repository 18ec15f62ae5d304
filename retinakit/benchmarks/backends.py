"""``retinakit bench ray``: collect on the local backend and on a Ray cluster, in the same run.

Figures: collect images/s at full size with ``workers`` local processes and with as many Ray
workers, in alternating rounds (each backend warmed up first: one collect of
``2 * workers`` episodes, so caches and first-frame costs are out of the figure), as the steady
rate (from the block written once a full window of ``2 * workers`` blocks has come back, i.e.
every worker is running, to the last: each collect starts its own workers) and the rate
including that start-up; their ratio. Then,
optionally, the Ray backend's rate for growing ``n`` at a small size (does the per-task
overhead stay flat, is a 10k-image collect linear?). Wall-clock on this machine; compare
ratios, not rates, when something else runs.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from statistics import median

from retinakit.backends import Backend, connect
from retinakit.data.collect import CollectConfig, collect


@dataclass
class BackendBenchResult:
    """One measured figure."""

    name: str
    backend: str
    n: int
    width: int
    height: int
    #: Images/s from the first block written to the last (start-up excluded).
    steady: float
    #: Images/s over the whole call (worker start-up included).
    total: float
    detail: str = ""



def _collect_rate(config: CollectConfig, out: Path, backend: Backend,
                  workers: int) -> tuple[float, float]:
    """(steady, total) images/s of one collect; steady: from the block written once every
    worker has delivered one (block ``2 * workers``, a full window) to the last."""
    marks: list[tuple[float, int]] = []
    start = time.perf_counter()
    collect(config, out, progress=False, backend=backend,
            on_block=lambda done: marks.append((time.perf_counter(), done)))
    total = config.n / (time.perf_counter() - start)
    out.unlink()
    steady = float("nan")
    first = min(2 * workers, len(marks) - 2)
    if first >= 0:
        (t0, d0), (t1, d1) = marks[first], marks[-1]
        steady = (d1 - d0) / (t1 - t0)
    return steady, total


def bench_backends(n: int = 60, width: int = 1280, height: int = 800, workers: int = 2,
                   rounds: int = 2, episode_length: int = 5, renderer: str = "auto",
                   address: str | None = None, scaling: tuple[int, ...] = (),
                   scaling_width: int = 64, scaling_height: int = 40,
                   ) -> list[BackendBenchResult]:
    """Local vs Ray collect rates (see the module docstring)."""
    ray_backend = Backend("ray", address=address, workers=workers)
    connect(ray_backend)  # the cluster's start is not part of any figure
    local = Backend("local")
    backends = {"local": local, "ray": ray_backend}
    results: list[BackendBenchResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)

        def config(count: int, w: int, h: int, seed: int) -> CollectConfig:
            return CollectConfig(n=count, seed=seed, width=w, height=h, workers=workers,
                                 episode_length=episode_length, renderer=renderer)

        warm = 2 * workers * episode_length
        for name, backend in backends.items():
            _collect_rate(config(warm, width, height, 99), folder / f"warm_{name}.h5", backend,
                          workers)
        rates: dict[str, list[tuple[float, float]]] = {name: [] for name in backends}
        for r in range(rounds):  # alternating: a load that changes hits both alike
            for name, backend in backends.items():
                rates[name].append(_collect_rate(config(n, width, height, r),
                                                 folder / f"{name}_{r}.h5", backend, workers))
        for name in backends:
            steady = median(s for s, _ in rates[name])
            total = median(t for _, t in rates[name])
            per_round = ", ".join(f"{s:.2f}" for s, _ in rates[name])
            results.append(BackendBenchResult(
                f"collect {width}x{height}, {workers} {name} worker(s)", name, n, width, height,
                steady, total, f"median of {rounds} rounds (steady: {per_round})"))
        pairs = list(zip(rates["local"], rates["ray"], strict=True))
        steady_ratio = median(r[0] / lo[0] for lo, r in pairs)
        total_ratio = median(r[1] / lo[1] for lo, r in pairs)
        per_round = ", ".join(f"{r[0] / lo[0]:.2f}" for lo, r in pairs)
        results.append(BackendBenchResult(
            "ray / local", "ratio", n, width, height, steady_ratio, total_ratio,
            f"median of the rounds' ratios (each round: both backends back to back; steady: "
            f"{per_round})"))
        for count in scaling:
            steady, total = _collect_rate(config(count, scaling_width, scaling_height, 7),
                                          folder / f"scale_{count}.h5", ray_backend, workers)
            results.append(BackendBenchResult(
                f"collect {scaling_width}x{scaling_height}, n={count:,}, ray", "ray", count,
                scaling_width, scaling_height, steady, total,
                f"{workers} Ray workers; {count // episode_length:,} tasks"))
    return results
