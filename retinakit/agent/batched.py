"""Feature states for several parallel environments, computed in one batch per step.

``train-agent --state features --envs N`` runs N image environments in subprocesses (SB3's
SubprocVecEnv: one PyBullet EGL renderer per process, as EGL serves one environment per
process) and :class:`BatchedVisionState` turns their N camera images into N state vectors in
the main process with one pass of the retina and one ResNet forward for the whole batch (the
terminal observations of episodes that ended in that step join the same batch). The vectors
are those :class:`~retinakit.agent.states.FeatureState` gives one environment (both call
:func:`~retinakit.agent.states.vision_states`), and only they reach the replay buffer, so an
update costs the same as for the dynamics state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from retinakit.agent.states import state_dim, vision_states


class BatchedVisionState(VecEnvWrapper):
    """A VecEnv of image environments (``{"image", "ee_xy"}``) -> features states (float32).

    ``with_uv``: ``[features..., u, v, x, y]`` (``features+uv``), else ``[features..., x, y]``.
    """

    def __init__(self, venv: VecEnv, vision_model: Any, with_uv: bool = False) -> None:
        space = venv.observation_space
        if not isinstance(space, spaces.Dict) or "image" not in space.spaces:
            raise ValueError(f"image observations expected, found {space}")
        self.vision_model = vision_model
        self.with_uv = bool(with_uv)
        dim = state_dim("features+uv" if with_uv else "features", vision_model.feature_dim)
        box = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        super().__init__(venv, observation_space=box)

    def _states(self, images: np.ndarray, ee_xy: np.ndarray) -> np.ndarray:
        return vision_states(self.vision_model, images, ee_xy, self.with_uv)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        return self._states(obs["image"], obs["ee_xy"])

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = [i for i, info in enumerate(infos) if info.get("terminal_observation") is not None]
        images, ee_xy = [obs["image"]], [obs["ee_xy"]]
        for i in ended:  # the last observation of each finished episode, in the same batch
            last = infos[i]["terminal_observation"]
            images.append(np.asarray(last["image"])[None])
            ee_xy.append(np.asarray(last["ee_xy"])[None])
        states = self._states(np.concatenate(images), np.concatenate(ee_xy))
        n = self.num_envs
        for k, i in enumerate(ended):
            infos[i]["terminal_observation"] = states[n + k]
        return states[:n], rewards, dones, infos
