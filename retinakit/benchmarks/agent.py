"""``retinakit bench agent``: environment steps/s and DDPG updates/s while training.

For each state (dynamics with the oracle, dynamics with the threshold locator, features through
a vision model) it times, in one process: the environment alone (random actions), the updates
alone (``model.train`` on a filled buffer) and the whole training loop (one step + one update),
and extrapolates the wall time of a 100k-step run. The updates are timed twice on the same
model and buffer, in alternating rounds so that all see the same machine load: SB3's own
``TD3.train`` (``update="sb3"``, the stock update), the autograd step, the hand-fused step and
``update`` (e.g. "compiled"), each reported with its ratio to SB3's; and, in the same rounds,
the *matrix floor*: the updates/s if an update cost nothing but its matrix products (the
actor's and the critic's linear layers at the batch size, as many products as a DDPG update
has), which no implementation of the same maths on this CPU can beat.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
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
    #: SB3's own update (TD3.train with DDPG's settings) on the same networks and buffer.
    stock_updates_per_s: float = float("nan")
    #: The update implementation timed in ``updates_per_s`` and the training loop.
    update: str = "fused"
    #: Updates/s of every implementation timed (same run, alternating rounds).
    update_rates: dict[str, float] = field(default_factory=dict)
    #: Updates per stored transition in the timed training loop: 1, as the paper's DDPG, with
    #: any number of environments.
    updates_per_transition: float = float("nan")
    #: With a second thread count to compare: the loop's steps/s on each torch thread count
    #: (keys "1", "2", ...), timed in alternating rounds of the same run.
    loop_rates_by_threads: dict[str, float] = field(default_factory=dict)

    @property
    def update_speedup(self) -> float:
        """retinakit's update rate over SB3's, measured in the same run."""
        return self.updates_per_s / self.stock_updates_per_s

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
    torch_threads: int = 0,
    seed: int = 0,
    update: str = "fused",
    rounds: int = 3,
    n_envs: int = 1,
    compare_threads: int = 0,
) -> AgentBenchResult:
    """Time one state's environment, updates and training loop (``learning_starts`` excluded).

    ``compare_threads``: also time the loop on that many torch threads, in alternating rounds
    with ``torch_threads`` (the machine's speed drifts within minutes: only the same run
    compares)."""
    from retinakit.agent.train import TrainAgentConfig, _make_vec_env, _new_model
    from retinakit.threads import set_threads

    threads = set_threads(torch_threads)
    # The vision model is passed in memory; the config only records that one is used.
    cfg = TrainAgentConfig(
        state=state,
        locator=locator,
        vision="(in memory)" if state == "features" else None,
        steps=10**6,
        width=width,
        height=height,
        learning_starts=128,
        buffer_size=max(1000, train_steps * (2 if compare_threads else 1) + 400),
        torch_threads=torch_threads,
        update=update,
        n_envs=n_envs,
        gradient_steps=-1,  # one update per transition, as one environment trains, for any n_envs
    )
    venv = _make_vec_env(cfg, vision_model)
    try:
        model = _new_model(cfg, venv, seed)
        # Environment alone.
        venv.reset()
        start = time.perf_counter()
        for _ in range(env_steps):
            venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
        env_rate = env_steps * venv.num_envs / (time.perf_counter() - start)  # transitions
        # Fill past learning_starts, then updates alone and the full loop.
        model.learn(cfg.learning_starts + 64)
        modes = tuple(dict.fromkeys(("sb3", "autograd", "fused", update)))
        rates = dict(zip((*modes, MATRIX_FLOOR),
                         _update_rates(model, modes, updates, rounds), strict=True))
        stock_rate, update_rate = rates["sb3"], rates[update]
        model.update_mode = update
        done, updated = model.num_timesteps, model._n_updates
        loop_rates = _loop_rates(model, train_steps, threads, compare_threads, rounds)
        train_rate = loop_rates[str(threads)]
        per_transition = (model._n_updates - updated) / (model.num_timesteps - done)
        obs_dim = int(np.prod(venv.observation_space.shape))
    finally:
        venv.close()
    return AgentBenchResult(
        name, obs_dim, env_rate, update_rate, train_rate, stock_rate, update, rates,
        per_transition, loop_rates if compare_threads else {},
    )


def _loop_rates(
    model: Any, steps: int, threads: int, compare_threads: int, rounds: int
) -> dict[str, float]:
    """Training-loop steps/s on ``threads`` torch threads (one timing of ``steps``) or, given
    ``compare_threads``, on each of the two counts in alternating rounds (ABBA...), ~``steps``
    each; keyed by the count as a string."""
    import torch

    counts = [threads] if not compare_threads or compare_threads == threads else [
        threads, compare_threads]
    n_rounds = max(1, rounds) if len(counts) > 1 else 1
    per_round = max(1, steps // n_rounds)
    elapsed = dict.fromkeys(counts, 0.0)
    stepped = dict.fromkeys(counts, 0)
    for index in range(n_rounds):
        for count in counts if index % 2 == 0 else counts[::-1]:
            torch.set_num_threads(count)
            start, before = time.perf_counter(), model.num_timesteps
            model.learn(per_round, reset_num_timesteps=False)
            elapsed[count] += time.perf_counter() - start
            stepped[count] += model.num_timesteps - before
    torch.set_num_threads(threads)
    return {str(c): stepped[c] / elapsed[c] for c in counts}


#: The key of the matrix floor in ``AgentBenchResult.update_rates``.
MATRIX_FLOOR = "matrix floor"


def matrix_floor_step(model: Any):
    """A function doing exactly the matrix products of one DDPG update of ``model`` (SB3 TD3
    with one critic, policy delay 1) on random data: the actor's layers 4 times (target forward,
    forward, the two products of its backward) and the critic's 6 times (target forward, two
    forwards, weight and input gradients of the critic step, input gradients of the actor step).
    Each product has the FLOPs of that layer's forward at the batch size."""
    import torch
    from torch import nn

    def shapes(module: nn.Module) -> list[tuple[int, int]]:
        return [(m.in_features, m.out_features) for m in module.modules()
                if isinstance(m, nn.Linear)]

    batch = int(model.batch_size)
    passes = [(shapes(model.actor), 4), (shapes(model.critic), 6)]
    operands = [(torch.randn(batch, i), torch.randn(i, o), torch.empty(batch, o), n)
                for layers, n in passes for i, o in layers]

    def step() -> None:
        for x, w, out, n in operands:
            for _ in range(n):
                torch.mm(x, w, out=out)

    return step


def _update_rates(model: Any, modes: tuple[str, ...], updates: int, rounds: int) -> list[float]:
    """Updates/s of each update mode on the same model, then of the matrix floor
    (:func:`matrix_floor_step`), timed in alternating rounds (after a short warm-up of each) so
    that a change in the machine's load reaches all alike."""
    per_round = max(1, updates // max(1, rounds))
    floor = matrix_floor_step(model)
    elapsed = dict.fromkeys((*modes, MATRIX_FLOOR), 0.0)
    for mode in modes:
        model.update_mode = mode
        model.train(min(10, per_round), model.batch_size)
    for _ in range(min(10, per_round)):
        floor()
    for _ in range(max(1, rounds)):
        for mode in modes:
            model.update_mode = mode
            start = time.perf_counter()
            model.train(per_round, model.batch_size)
            elapsed[mode] += time.perf_counter() - start
        start = time.perf_counter()
        for _ in range(per_round):
            floor()
        elapsed[MATRIX_FLOOR] += time.perf_counter() - start
    return [per_round * max(1, rounds) / elapsed[key] for key in elapsed]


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
    torch_threads: int = 0,
    update: str = "fused",
    states: tuple[str, ...] = ("oracle", "threshold", "features"),
    n_envs: int = 1,
    compare_threads: int = 0,
) -> list[AgentBenchResult]:
    """Dynamics (oracle, threshold) and, given a vision model, features (those in ``states``)."""
    kw = dict(
        env_steps=env_steps,
        updates=updates,
        train_steps=train_steps,
        torch_threads=torch_threads,
        update=update,
        n_envs=n_envs,
        compare_threads=compare_threads,
    )
    results = []
    if "oracle" in states:
        results.append(
            bench_state("dynamics / oracle", "dynamics", "oracle", width=width, height=height, **kw)
        )
    if "threshold" in states:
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
    if vision_model is not None and "features" in states:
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


def loop_rates_text(rates: dict[str, float]) -> str:
    """``{"2": 160.0, "1": 117.0}`` as "2 threads 160.0 steps/s (1.37x), 1 thread 117.0 steps/s
    (1.00x)": each against the slowest."""
    slowest = min(rates.values())
    return ", ".join(f"{c} thread{'s' * (int(c) > 1)} {rate:,.1f} steps/s ({rate / slowest:.2f}x)"
                     for c, rate in rates.items())
