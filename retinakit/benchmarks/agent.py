"""``retinakit bench agent``: environment steps/s and DDPG updates/s while training.

For each state (dynamics with the oracle, dynamics with the threshold locator, features through
a vision model) it times, in one process: the environment alone (random actions), the updates
alone (``model.train`` on a filled buffer) and the whole training loop (one step + one update),
and extrapolates the wall time of a 100k-step run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class AgentBenchResult:
    """Rates of one state's training."""

    name: str
    obs_dim: int
    env_steps_per_s: float
    updates_per_s: float
    train_steps_per_s: float

    @property
    def minutes_per_100k(self) -> float:
        return 100_000 / self.train_steps_per_s / 60.0


def bench_state(
    name: str,
    state: str,
    locator: str,
    vision_model: Any = None,
    *,
    width: int | None = None,
    height: int | None = None,
    env_steps: int = 200,
    updates: int = 200,
    train_steps: int = 300,
    torch_threads: int = 1,
    seed: int = 0,
) -> AgentBenchResult:
    """Time one state's environment, updates and training loop (``learning_starts`` excluded)."""
    import torch

    from retinakit.agent.train import TrainAgentConfig, _make_vec_env, _new_model

    torch.set_num_threads(torch_threads)
    # The vision model is passed in memory; the config only records that one is used.
    cfg = TrainAgentConfig(
        state=state,
        locator=locator,
        vision="(in memory)" if state == "features" else None,
        steps=10**6,
        width=width,
        height=height,
        learning_starts=128,
        buffer_size=max(1000, train_steps + 400),
        torch_threads=torch_threads,
    )
    venv = _make_vec_env(cfg, vision_model)
    try:
        model = _new_model(cfg, venv, seed)
        # Environment alone.
        venv.reset()
        start = time.perf_counter()
        for _ in range(env_steps):
            venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
        env_rate = env_steps / (time.perf_counter() - start)
        # Fill past learning_starts, then updates alone and the full loop.
        model.learn(cfg.learning_starts + 64)
        start = time.perf_counter()
        model.train(updates, cfg.batch_size)
        update_rate = updates / (time.perf_counter() - start)
        start = time.perf_counter()
        model.learn(train_steps, reset_num_timesteps=False)
        train_rate = train_steps / (time.perf_counter() - start)
        obs_dim = int(np.prod(venv.observation_space.shape))
    finally:
        venv.close()
    return AgentBenchResult(name, obs_dim, env_rate, update_rate, train_rate)


def bench_agent(
    vision_model: Any = None,
    *,
    width: int | None = None,
    height: int | None = None,
    image_width: int = 160,
    image_height: int = 100,
    env_steps: int = 200,
    updates: int = 200,
    train_steps: int = 300,
    torch_threads: int = 1,
) -> list[AgentBenchResult]:
    """Dynamics (oracle, threshold) and, given a vision model, features."""
    kw = dict(
        env_steps=env_steps, updates=updates, train_steps=train_steps, torch_threads=torch_threads
    )
    results = [
        bench_state("dynamics / oracle", "dynamics", "oracle", width=width, height=height, **kw)
    ]
    results.append(
        bench_state(
            f"dynamics / threshold ({image_width}x{image_height})",
            "dynamics",
            "threshold",
            width=image_width,
            height=image_height,
            **kw,
        )
    )
    if vision_model is not None:
        size = getattr(vision_model, "image_size", None) or (image_width, image_height)
        results.append(
            bench_state(
                f"features {vision_model.feature_dim}-d ({size[0]}x{size[1]})",
                "features",
                "oracle",
                vision_model,
                width=int(size[0]),
                height=int(size[1]),
                **kw,
            )
        )
    return results
