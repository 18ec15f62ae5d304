"""The agent's state: what the environment observation becomes before the policy sees it.

- ``dynamics``: the environment's ``[u, v, x, y]`` with (u, v) from a locator (``oracle``,
  ``threshold``, or ``vision``: a trained ResNet's prediction, for evaluating a dynamics agent
  with the vision system in place of the oracle, paper IV.B).
- ``features``: the camera image goes through the vision model (retina -> cortical image ->
  ResNet) at every step and the pooled ResNet features are joined with the end effector's
  (x, y), paper IV.C. Only this vector reaches the replay buffer, never the image.
- ``features+uv``: the mixed state the paper suggests: the features, the ResNet's own (u, v)
  prediction (its fc layer on those features) and (x, y).

:func:`vision_states` computes these vectors for a batch of images in one pass (the retina and
the ResNet run once per batch); :class:`FeatureState` (one environment) and
:class:`~retinakit.agent.batched.BatchedVisionState` (a VecEnv of parallel environments) both
use it, so one environment and N parallel ones give the same states.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from retinakit.config import require
from retinakit.errors import ConfigError

STATES = ("dynamics", "features", "features+uv")
LOCATORS = ("oracle", "threshold", "vision")


def is_features(state: str) -> bool:
    """Whether the state is made from ResNet features (``features``, ``features+uv``)."""
    return state in ("features", "features+uv")


def state_dim(state: str, feature_dim: int) -> int:
    """Length of a features state: the features, (u, v) for ``features+uv``, and (x, y)."""
    return int(feature_dim) + (4 if state == "features+uv" else 2)


def vision_states(
    vision_model: Any, images: np.ndarray, ee_xy: np.ndarray, with_uv: bool = False
) -> np.ndarray:
    """``[features..., (u, v), x, y]`` (float32, (B, d)) for a batch of camera images: the
    retina and the ResNet run once for the whole batch (the features are the network without
    its fc layer; (u, v) is that fc layer and tanh on them, in float32, or a spatial network's
    soft-argmax)."""
    images = np.asarray(images)
    batch = max(1, len(images))
    cortical = vision_model.to_cortical(images, batch_size=min(batch, 16))  # OpenCV: <= 512 ch
    features = np.asarray(vision_model.features_cortical(cortical, batch_size=batch), np.float32)
    parts = [features.reshape(len(images), -1)]
    if with_uv and getattr(vision_model.net, "spatial", False):
        # a soft-argmax head reads the conv3 map, not the pooled features: a second pass
        parts.append(np.asarray(vision_model.predict_cortical(cortical, batch_size=batch),
                                np.float32).reshape(len(images), 2))
    elif with_uv:
        import torch

        net = vision_model.net
        with torch.no_grad():
            x = torch.as_tensor(features, device=net.fc.weight.device).to(net.fc.weight.dtype)
            parts.append(torch.tanh(net.fc(x)).float().cpu().numpy())
    parts.append(np.asarray(ee_xy, dtype=np.float32).reshape(len(images), 2))
    return np.concatenate(parts, axis=1).astype(np.float32, copy=False)


class FeatureState(gym.ObservationWrapper):
    """Image observation ``{"image", "ee_xy"}`` -> ``[ResNet features..., x, y]`` (float32);
    with ``with_uv`` ``[features..., u, v, x, y]`` (``features+uv``)."""

    def __init__(self, env: gym.Env, vision_model: Any, with_uv: bool = False) -> None:
        super().__init__(env)
        self.vision_model = vision_model
        self.with_uv = bool(with_uv)
        self.feature_dim = int(vision_model.feature_dim)
        dim = state_dim("features+uv" if with_uv else "features", self.feature_dim)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        image = np.asarray(observation["image"])[None]
        xy = np.asarray(observation["ee_xy"], dtype=np.float32)[None]
        return vision_states(self.vision_model, image, xy, self.with_uv)[0]


def normalise_mask(state: str, obs_dim: int, features: bool = False) -> np.ndarray:
    """Which state dimensions are standardised: all for dynamics; for features states only
    what is not batch-normalised: (x, y), and (u, v) for ``features+uv``; with ``features``
    the ResNet features as well (every dimension)."""
    if is_features(state) and not features:
        mask = np.zeros(obs_dim, dtype=bool)
        mask[-(4 if state == "features+uv" else 2) :] = True
        return mask
    return np.ones(obs_dim, dtype=bool)


def load_vision_model(path: str | Path, precision: str | None = None) -> Any:
    """A ``vision_model`` artifact loaded for inference (``retinakit.vision.load``; numerics:
    ``precision``, or those it was trained in)."""
    try:
        from retinakit.vision import load
    except ImportError as exc:  # the vision package is a later stage of the pipeline
        raise ConfigError(f"{path}: the vision package is not available ({exc})") from None
    return load(path, precision=precision)


def vision_image_size(vision_model: Any) -> tuple[int, int] | None:
    """(width, height) of the camera images the vision model's retina was built for."""
    for name in ("image_size", "input_size"):
        size = getattr(vision_model, name, None)
        if size is not None and len(size) == 2 and all(size):
            return int(size[0]), int(size[1])
    width = getattr(vision_model, "image_width", None)
    height = getattr(vision_model, "image_height", None)
    if width and height:
        return int(width), int(height)
    return None


def check_vision_matches(vision_model: Any, width: int, height: int, source: str) -> None:
    """One-line error when the model's retina was made for another camera image size."""
    size = vision_image_size(vision_model)
    if size is not None and size != (width, height):
        raise ConfigError(
            f"{source}: the vision model expects {size[0]}x{size[1]} camera images but the "
            f"environment renders {width}x{height}; pass --width {size[0]} --height {size[1]} "
            "or use a vision model made for this image size"
        )


def env_config(
    state: str,
    locator: str,
    *,
    width: int | None,
    height: int | None,
    episode_steps: int,
    obj: str = "cube",
    second_object: str | None = None,
    extra: dict[str, Any] | None = None,
):
    """The HandEyeConfig of a state: image observations for features, dynamics otherwise."""
    from retinakit.sim import HandEyeConfig

    kwargs: dict[str, Any] = dict(extra or {})
    if width is not None:
        kwargs["width"] = int(width)
    if height is not None:
        kwargs["height"] = int(height)
    kwargs.update(
        observation="image" if is_features(state) else "dynamics",
        locator=locator if locator in ("oracle", "threshold") else "oracle",
        max_episode_steps=int(episode_steps),
        object=obj,
        second_object=second_object,
    )
    return HandEyeConfig(**kwargs)


def make_state_env(
    state: str,
    locator: str = "oracle",
    vision_model: Any = None,
    *,
    width: int | None = None,
    height: int | None = None,
    episode_steps: int = 5,
    obj: str = "cube",
    second_object: str | None = None,
    extra: dict[str, Any] | None = None,
    locator_options: dict[str, Any] | None = None,
) -> gym.Env:
    """One environment that yields the agent's state vector.

    ``locator="vision"`` (dynamics state) uses ``VisionLocator(vision_model,
    **locator_options)`` for (u, v) (options: ``fixations``, ``saccade``);
    ``state="features"`` (or ``"features+uv"``) wraps the image environment in
    :class:`FeatureState`; ``state="images"`` gives the image environment itself (what
    :class:`~retinakit.agent.batched.BatchedVisionState` turns into states for several).
    """
    from retinakit.sim import make_env

    raw_images = state == "images"
    if raw_images:
        state = "features"
    require(state in STATES, f"state: expected one of {', '.join(STATES)}, found {state!r}")
    require(
        locator in LOCATORS, f"locator: expected one of {', '.join(LOCATORS)}, found {locator!r}"
    )
    cfg = env_config(
        state,
        locator,
        width=width,
        height=height,
        episode_steps=episode_steps,
        obj=obj,
        second_object=second_object,
        extra=extra,
    )
    if (is_features(state) and not raw_images) or locator == "vision":
        require(
            vision_model is not None,
            f"{f'--state {state}' if is_features(state) else '--locator vision'} needs a "
            "vision model (--vision vision.h5)",
        )
    if vision_model is not None and (is_features(state) or locator == "vision"):
        check_vision_matches(vision_model, cfg.width, cfg.height, "--vision")
    if raw_images:
        return make_env(cfg)
    if is_features(state):
        return FeatureState(make_env(cfg), vision_model, with_uv=state == "features+uv")
    if locator == "vision":
        from retinakit.vision import VisionLocator

        return make_env(cfg, locator=VisionLocator(vision_model, **(locator_options or {})))
    return make_env(cfg)


def needs_images(state: str, locator: str) -> bool:
    """Whether the state renders camera images at every step."""
    return is_features(state) or locator in ("threshold", "vision")


class SubprocessEnv:
    """One environment in its own process, driven through the plain Gymnasium calls.

    PyBullet's EGL renderer serves one environment per process (a second one falls back to
    TinyRenderer, whose colours differ), so where images are rendered the evaluation
    environment runs in a subprocess and renders exactly like the training one.
    """

    def __init__(self, factory) -> None:
        from stable_baselines3.common.vec_env import SubprocVecEnv

        self._venv = SubprocVecEnv([factory])
        self.observation_space = self._venv.observation_space
        self.action_space = self._venv.action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self._venv.env_method("reset", seed=seed, options=options)[0]

    def step(self, action):
        return self._venv.env_method("step", action)[0]

    def close(self) -> None:
        self._venv.close()
