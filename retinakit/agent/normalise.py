"""Running mean/std standardisation of the state, optionally of some dimensions only.

The paper standardises the state with a running estimate of each dimension's mean and standard
deviation (all of ``[u, v, x, y]`` for dynamics states; only ``(x, y)`` for ResNet features,
which are already batch-normalised). :class:`MaskedVecNormalize` is SB3's VecNormalize with a
mask: SB3 stores the *raw* states in the replay buffer and standardises each sampled batch with
the current statistics, as He et al.'s DDPG does. :class:`NormaliserStats` is the frozen copy
saved in an agent artifact and applied at evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize


class MaskedVecNormalize(VecNormalize):
    """VecNormalize that standardises only the dimensions where ``mask`` is True.

    Rewards are left alone (the episode reward is the paper's metric). ``mask=None`` means all.
    """

    def __init__(
        self,
        venv: VecEnv,
        mask: np.ndarray | None = None,
        *,
        training: bool = True,
        clip_obs: float = 5.0,
        epsilon: float = 1e-8,
    ) -> None:
        super().__init__(
            venv,
            training=training,
            norm_obs=True,
            norm_reward=False,
            clip_obs=clip_obs,
            epsilon=epsilon,
        )
        dim = int(np.prod(self.observation_space.shape))
        self.mask = np.ones(dim, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if self.mask.shape != (dim,):
            raise ValueError(f"mask of shape ({dim},) expected, got {self.mask.shape}")

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        return stats_of(self).normalise(obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        return stats_of(self).unnormalise(obs)

    def load_stats(self, stats: NormaliserStats) -> None:
        """Continue from saved statistics (used on --resume)."""
        self.obs_rms.mean = stats.mean.astype(np.float64).copy()
        self.obs_rms.var = stats.var.astype(np.float64).copy()
        self.obs_rms.count = float(stats.count)
        self.mask = stats.mask.copy()
        self.clip_obs = stats.clip
        self.epsilon = stats.epsilon


@dataclass
class NormaliserStats:
    """Frozen running statistics: ``normalise(obs)`` standardises the masked dimensions."""

    mean: np.ndarray
    var: np.ndarray
    count: float
    mask: np.ndarray
    clip: float = 5.0
    epsilon: float = 1e-8

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        scaled = np.clip(
            (obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip
        )
        return np.where(self.mask, scaled, obs).astype(np.float32)

    def unnormalise(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        raw = obs * np.sqrt(self.var + self.epsilon) + self.mean
        return np.where(self.mask, raw, obs).astype(np.float32)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The statistics as arrays (what the agent artifact stores)."""
        return {
            "mean": np.asarray(self.mean, dtype=np.float64),
            "var": np.asarray(self.var, dtype=np.float64),
            "count": np.asarray(self.count, dtype=np.float64),
            "mask": np.asarray(self.mask, dtype=bool),
            "clip": np.asarray(self.clip, dtype=np.float64),
            "epsilon": np.asarray(self.epsilon, dtype=np.float64),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> NormaliserStats:
        return cls(
            mean=np.asarray(arrays["mean"], dtype=np.float64),
            var=np.asarray(arrays["var"], dtype=np.float64),
            count=float(np.asarray(arrays["count"])),
            mask=np.asarray(arrays["mask"], dtype=bool),
            clip=float(np.asarray(arrays["clip"])),
            epsilon=float(np.asarray(arrays["epsilon"])),
        )

    @classmethod
    def identity(cls, dim: int) -> NormaliserStats:
        """No standardisation (``normalise=False`` in the training config)."""
        return cls(np.zeros(dim), np.ones(dim), 0.0, np.zeros(dim, dtype=bool))


def stats_of(env: MaskedVecNormalize) -> NormaliserStats:
    """A frozen copy of the environment wrapper's current statistics."""
    return NormaliserStats(
        mean=np.asarray(env.obs_rms.mean, dtype=np.float64).copy(),
        var=np.asarray(env.obs_rms.var, dtype=np.float64).copy(),
        count=float(env.obs_rms.count),
        mask=env.mask.copy(),
        clip=float(env.clip_obs),
        epsilon=float(env.epsilon),
    )
