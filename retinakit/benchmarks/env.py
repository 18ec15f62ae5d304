"""``retinakit bench env``: how fast the hand-eye environment steps and ``collect`` writes.

Figures: steps/s for "dynamics" + oracle (no render, the agent's training loop), steps/s for
"image" observations at full size with each renderer that works here, and collect images/s
with 1 and 2 workers on a small N (steady rate after the first block, and the rate
including worker start-up). Numbers are wall-clock on this machine in one run.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retinakit.data.collect import CollectConfig, collect
from retinakit.sim import HandEyeConfig, make_env


@dataclass
class EnvBenchResult:
    """One measured figure."""

    name: str
    rate: float        # per second
    unit: str          # "steps" or "img"
    detail: str = ""


def _steps_per_s(config: HandEyeConfig, steps: int, seed: int = 0) -> tuple[float, str]:
    env = make_env(config)
    try:
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        env.step(np.zeros(2, np.float32))  # warm up (first frame, plugin start-up)
        start = time.perf_counter()
        for _ in range(steps):
            _, _, _, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            if truncated:
                env.reset()
        return steps / (time.perf_counter() - start), env.renderer
    finally:
        env.close()


def bench_env(dynamics_steps: int = 2000, image_steps: int = 10, collect_n: int = 20,
              width: int = 1280, height: int = 800,
              renderers: tuple[str, ...] = ("egl", "tiny"),
              workers: tuple[int, ...] = (1, 2),
              episode_length: int = 5) -> list[EnvBenchResult]:
    """Measure every figure; renderers that fall back are reported under their real name."""
    results = []
    rate, _ = _steps_per_s(HandEyeConfig(), dynamics_steps)
    results.append(EnvBenchResult("dynamics + oracle (no render)", rate, "steps",
                                  f"{dynamics_steps} steps"))
    for renderer in renderers:
        rate, used = _steps_per_s(
            HandEyeConfig(observation="image", width=width, height=height, renderer=renderer),
            image_steps)
        note = "" if used == renderer else f" (fell back to {used})"
        results.append(EnvBenchResult(f"image {width}x{height} {renderer}{note}", rate, "steps",
                                      f"{image_steps} steps"))
    if "egl" in renderers:
        # The detailed arm meshes, for comparison with the low-poly default.
        rate, used = _steps_per_s(
            HandEyeConfig(observation="image", width=width, height=height, renderer="egl",
                          arm_mesh="visual"), image_steps)
        results.append(EnvBenchResult(f"image {width}x{height} {used}, visual arm meshes", rate,
                                      "steps", f"{image_steps} steps"))
    with tempfile.TemporaryDirectory() as tmp:
        for w in workers:
            cfg = CollectConfig(n=collect_n, seed=0, width=width, height=height, workers=w,
                                episode_length=episode_length)
            marks: list[tuple[float, int]] = []

            def mark(done: int, marks: list = marks) -> None:
                marks.append((time.perf_counter(), done))

            start = time.perf_counter()
            collect(cfg, Path(tmp) / f"w{w}.h5", progress=False, on_block=mark)
            total = collect_n / (time.perf_counter() - start)
            # Steady rate: from the first block written to the last (start-up excluded).
            steady = float("nan")
            if len(marks) > 1:
                (t0, d0), (t1, d1) = marks[0], marks[-1]
                steady = (d1 - d0) / (t1 - t0)
            results.append(EnvBenchResult(f"collect {width}x{height}, {w} worker(s)", steady,
                                          "img", f"n={collect_n}; {total:.1f} img/s incl. "
                                          "start-up"))
    return results
