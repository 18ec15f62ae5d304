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
) -> EpisodeRecord:
    """Run one episode with ``act(state) -> action`` until the environment ends it."""
    obs, info = env.reset(seed=seed)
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
        if frame is not None:
            image = frame(env)
            if image is not None:
                frames.append(image)
        done = bool(terminated or truncated)
    return EpisodeRecord(float(np.sum(rewards)), rewards, uvs, centred, actions, frames)


def mean_episode_reward(
    env: gym.Env, act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int
) -> float:
    """Mean reward of ``episodes`` episodes with seeds ``seed, seed + 1, ...`` (the curve)."""
    return float(np.mean([run_episode(env, act, seed + i).reward for i in range(episodes)]))
