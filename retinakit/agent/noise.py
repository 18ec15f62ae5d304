"""Exploration noise whose scale decays during training (the paper: 1.0 -> 0.02 over 3/4).

SB3's Gaussian noise has a fixed sigma and no schedule, and with several environments SB3 wraps
the noise in :class:`~stable_baselines3.common.noise.VectorizedActionNoise` (one deep copy per
environment), so a schedule must reach every copy: :class:`NoiseDecayCallback` does.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise


def linear_noise_scale(
    step: int, total_steps: int, initial: float = 1.0, final: float = 0.02, fraction: float = 0.75
) -> float:
    """The noise multiplier at ``step``: linear from ``initial`` to ``final`` over the first
    ``fraction`` of ``total_steps``, then held at ``final``."""
    horizon = max(1.0, fraction * total_steps)
    progress = min(1.0, max(0.0, step / horizon))
    return float(initial + (final - initial) * progress)


class ScaledNormalNoise(ActionNoise):
    """Additive Gaussian noise N(mean, sigma) multiplied by a mutable ``scale``.

    Draws from NumPy's global generator like SB3's NormalActionNoise (SB3 seeds it from the
    model's seed), so the deep copies made for several environments draw different values.
    """

    def __init__(
        self, mean: np.ndarray, sigma: np.ndarray, scale: float = 1.0, dtype: type = np.float32
    ) -> None:
        super().__init__()
        self.mean = np.asarray(mean, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.scale = float(scale)
        self.dtype = dtype

    def __call__(self) -> np.ndarray:
        return (self.scale * np.random.normal(self.mean, self.sigma)).astype(self.dtype)

    def __repr__(self) -> str:
        return f"ScaledNormalNoise(mean={self.mean}, sigma={self.sigma}, scale={self.scale:.4f})"


def noise_copies(noise: ActionNoise | None) -> list[ActionNoise]:
    """Every noise object actually drawn from: the copies inside a VectorizedActionNoise."""
    if noise is None:
        return []
    if isinstance(noise, VectorizedActionNoise):
        return list(noise.noises)
    return [noise]


def set_noise_scale(noise: ActionNoise | None, scale: float) -> None:
    """Set ``scale`` on the noise and on every per-environment copy of it."""
    if isinstance(noise, VectorizedActionNoise):
        noise.base_noise.scale = scale  # type: ignore[attr-defined]
    for copy in noise_copies(noise):
        copy.scale = scale  # type: ignore[attr-defined]


class NoiseDecayCallback(BaseCallback):
    """Set the model's noise scale from its step count before every environment step.

    ``total_steps`` is the whole run's length (also when resuming), so the schedule depends
    only on ``model.num_timesteps``.
    """

    def __init__(
        self, total_steps: int, initial: float = 1.0, final: float = 0.02, fraction: float = 0.75
    ) -> None:
        super().__init__()
        self.total_steps = int(total_steps)
        self.initial = initial
        self.final = final
        self.fraction = fraction
        self.scale = initial

    def _update(self) -> None:
        self.scale = linear_noise_scale(
            self.num_timesteps, self.total_steps, self.initial, self.final, self.fraction
        )
        set_noise_scale(self.model.action_noise, self.scale)

    def _on_training_start(self) -> None:
        self._update()

    def _on_step(self) -> bool:
        self._update()
        return True
