"""Noiseless episodes of a policy, and the per-episode measurements evaluation reports."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np


@dataclass
class EpisodeRecord:
    """One episode: its reward and where the target ended up (from the oracle, in info)."""

    reward: float
    rewards: list[float]
    #: Oracle (u, v) after each step (the reward's own measurement, whatever the locator).
    uv: list[np.ndarray]
    #: info["centred"] after each step.
    centred: list[bool]
    actions: list[np.ndarray]
    frames: list[np.ndarray] = field(default_factory=list)
    #: Oracle (u, v) at the reset, before the first move.
    start_uv: np.ndarray | None = None
    #: The (u, v) in the state the policy was given: at the reset, then after each step (only
    #: when ``run_episode(..., uv_in_state=True)``: dynamics states, whose first two entries
    #: are the locator's (u, v)). Against ``start_uv`` + ``uv`` it is the locator's error on the
    #: states the agent visits.
    seen_uv: list[np.ndarray] = field(default_factory=list)
    #: The environment's info after the last step (object, table, positions).
    final_info: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Centred after the last step."""
        return bool(self.centred[-1]) if self.centred else False

    @property
    def moves_needed(self) -> int:
        """The first step (1-based) after which the target was centred; 0 when never."""
        for i, c in enumerate(self.centred):
            if c:
                return i + 1
        return 0


def run_episode(
    env: gym.Env,
    act: Callable[[np.ndarray], np.ndarray],
    seed: int | None,
    frame: Callable[[gym.Env], np.ndarray | None] | None = None,
    *,
    uv_in_state: bool = False,
) -> EpisodeRecord:
    """Run one episode with ``act(state) -> action`` until the environment ends it.

    ``uv_in_state``: the state starts with the locator's (u, v) (dynamics states); it is kept
    in ``seen_uv``.
    """
    obs, info = env.reset(seed=seed)
    start_uv = np.asarray(info.get("oracle_uv", (np.nan, np.nan)), dtype=np.float32)
    seen = [np.array(obs[:2], dtype=np.float32)] if uv_in_state else []
    frames = []
    if frame is not None:
        image = frame(env)
        if image is not None:
            frames.append(image)
    rewards, uvs, centred, actions = [], [], [], []
    done = False
    while not done:
        action = np.asarray(act(obs), dtype=np.float32).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        actions.append(action)
        uvs.append(np.asarray(info.get("oracle_uv", (np.nan, np.nan)), dtype=np.float32))
        centred.append(bool(info.get("centred", False)))
        if uv_in_state:
            seen.append(np.array(obs[:2], dtype=np.float32))
        if frame is not None:
            image = frame(env)
            if image is not None:
                frames.append(image)
        done = bool(terminated or truncated)
    return EpisodeRecord(
        float(np.sum(rewards)), rewards, uvs, centred, actions, frames, start_uv, seen, info
    )


def mean_episode_reward(
    env: gym.Env, act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int
) -> float:
    """Mean reward of ``episodes`` episodes with seeds ``seed, seed + 1, ...`` (the curve)."""
    return episodes_summary(env, act, episodes, seed)[0]


def episodes_summary(
    env: gym.Env, act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int
) -> tuple[float, float]:
    """Mean reward and success rate of ``episodes`` episodes with seeds ``seed, seed + 1, ...``
    (a curve point and what TensorBoard's ``eval/success_rate`` shows)."""
    records = [run_episode(env, act, seed + i) for i in range(episodes)]
    return (float(np.mean([r.reward for r in records])),
            float(np.mean([r.success for r in records])))
