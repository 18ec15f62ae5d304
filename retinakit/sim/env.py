"""The hand-eye Gymnasium environment: centre the wrist camera over an object on a table.

Each step moves the end effector in x/y: target = current (x, y) + action * action_scale,
clamped to within action_scale of the object (so it stays in view) and to the arm's reach, at
a fixed height with the camera pointing down; joints from iterated IK. The reward is
-(|u| + |v|) of the oracle (u, v) after the move; an episode is truncated after
``max_episode_steps``. See :class:`~retinakit.sim.config.HandEyeConfig` for the options and
``scene.py`` for the geometry.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from retinakit.sim._bullet import p
from retinakit.sim.appearance import Look, draw_look, draw_table
from retinakit.sim.camera import Camera
from retinakit.sim.config import HandEyeConfig
from retinakit.sim.locators import Locator, make_locator
from retinakit.sim.motion import ObjectPath, draw_path
from retinakit.sim.reward import centring_reward
from retinakit.sim.scene import Scene

#: Bound of the (x, y) part of observations, metres (the reach is well inside).
XY_BOUND = 1.0


class HandEyeEnv(gym.Env):
    """PyBullet hand-eye environment (Gymnasium API; id ``retinakit/HandEye-v0``).

    ``HandEyeEnv(config, locator=None, render_mode=None, **overrides)``: ``overrides`` are
    HandEyeConfig fields (so ``gymnasium.make("retinakit/HandEye-v0", observation="image")``
    works); ``locator`` replaces the one named in the config (a name such as "threshold" sets
    the config's).

    Observation: "dynamics" -> float32 [u, v, x, y] ((u, v) from the locator, (x, y) the end
    effector); "image" -> {"image": uint8 (H, W, 3), "ee_xy": float32 (2,)}.
    ``info``: "oracle_uv", "object_xyz", "ee_xy", "centred", "in_view", "renderer",
    "ik_error" (metres between the reached and the requested position), "target_xy" (the
    clamped request), "step", "object" (what the target is this episode), "family" (its shape
    family, ``ObjectDraw.family_name``), "table" (the table
    top's label), "objects_xyz" (centres of the target and the second object, float32 (k, 3)).

    A moving target (``object_motion``, ``motion.py``) moves ``object_speed * dt`` along its
    path at the start of every step, before the arm moves. ``timings`` holds the seconds the last
    reset or step spent per stage ("object", "ik", "render", "locate"); ``last_image`` the last
    image rendered for the observation (None when the observation needs none).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: HandEyeConfig | None = None, locator: Locator | str | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        super().__init__()
        config = config if config is not None else HandEyeConfig()
        if isinstance(locator, str):  # a locator's name, as gymnasium.make(..., locator=...)
            overrides["locator"], locator = locator, None
        if overrides:
            config = dataclasses.replace(config, **overrides)
        if locator is not None and getattr(locator, "name", None):
            # Record what really gives (u, v), so configs stored by later stages say so.
            config = dataclasses.replace(config, locator=str(locator.name))
        self.config = config
        self.render_mode = render_mode
        self.locator: Locator = locator if locator is not None else make_locator(config.locator)
        self.client = p.connect(p.DIRECT)
        self.camera = Camera(self.client, config.width, config.height, config.fov_deg,
                             renderer=config.renderer, shadows=config.shadows)
        # Observations that need images choose the renderer now (the EGL plugin must exist
        # before the scene's shapes); others only if render_camera() is ever called.
        self._needs_image = config.observation == "image" or self.locator.needs_image
        if self._needs_image:
            self.camera.prepare()
        self.scene = Scene(self.client, config)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        ee_space = spaces.Box(-XY_BOUND, XY_BOUND, shape=(2,), dtype=np.float32)
        if config.observation == "image":
            self.observation_space = spaces.Dict({
                "image": spaces.Box(0, 255, shape=(config.height, config.width, 3), dtype=np.uint8),
                "ee_xy": ee_space,
            })
        else:
            self.observation_space = spaces.Box(
                np.array([-1, -1, -XY_BOUND, -XY_BOUND], dtype=np.float32),
                np.array([1, 1, XY_BOUND, XY_BOUND], dtype=np.float32),
                dtype=np.float32,
            )
        self._scale = np.asarray(config.action_scale, dtype=np.float64)
        self._steps = 0
        self._ik_error = 0.0
        self._target_xy = np.zeros(2)
        self._ready = False
        self._path: ObjectPath | None = None
        self.timings: dict[str, float] = {}
        self.last_image: np.ndarray | None = None

    # ------------------------------------------------------------------ state access
    @property
    def ee_xy(self) -> np.ndarray:
        """Current end-effector (x, y), metres, float32."""
        return self.camera.eye[:2].astype(np.float32)

    @property
    def object_xyz(self) -> np.ndarray:
        """World position of the target object's centre, float32."""
        return self.scene.target_centre.astype(np.float32)

    @property
    def renderer(self) -> str:
        """The renderer in use: "egl", "tiny", or "none" before anything was rendered."""
        return self.camera.renderer

    def oracle_uv(self) -> np.ndarray:
        """Exact (u, v) of the target's centre in the current view (float32, unclipped)."""
        return self.camera.project(self.scene.target_centre).astype(np.float32)

    def render_camera(self) -> np.ndarray:
        """Render the current camera view: uint8 (height, width, 3), RGB."""
        if self.camera.renderer == "none" and self.camera.prepare():
            self.scene.reload()  # the EGL plugin arrived after the scene's shapes
            self._sync_camera()
        return self.camera.render()

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: the camera view."""
        if self.render_mode == "rgb_array":
            return self.render_camera()
        return None

    # ------------------------------------------------------------------ Gymnasium API
    def _sync_camera(self) -> None:
        position, orientation = self.scene.ee_pose()
        self.camera.update(position, orientation)

    def _move(self, target_xy: np.ndarray) -> None:
        start = time.perf_counter()
        self._target_xy = self.scene.clamp_target(target_xy)
        target = np.array([self._target_xy[0], self._target_xy[1], self.scene.ee_height])
        self._ik_error = self.scene.move_to(target)
        self._sync_camera()
        self.timings["ik"] = time.perf_counter() - start

    def _observe(self) -> tuple[Any, np.ndarray | None]:
        ee = np.clip(self.ee_xy, -XY_BOUND, XY_BOUND).astype(np.float32)
        start = time.perf_counter()
        image = self.render_camera() if self._needs_image else None
        rendered = time.perf_counter()
        self.timings["render"] = rendered - start if image is not None else 0.0
        self.last_image = image
        if self.config.observation == "image":
            self.timings["locate"] = 0.0
            return {"image": image, "ee_xy": ee}, image
        uv = np.asarray(self.locator.locate(image, self), dtype=np.float32).reshape(2)
        self.timings["locate"] = time.perf_counter() - rendered
        return np.concatenate([np.clip(uv, -1.0, 1.0), ee]).astype(np.float32), image

    def _start_path(self, rng: np.random.Generator) -> None:
        """A moving target's path, drawn from a child of ``rng`` (a static target draws
        nothing, so its episodes stay as they were); the target goes to the path's start."""
        cfg = self.config
        self._path = None
        if cfg.object_motion == "static":
            return
        self._path = draw_path(cfg.object_motion, self.scene.target_centre[:2],
                               cfg.object_speed, cfg.spawn_region, rng.spawn(1)[0],
                               radius=cfg.motion_radius, walk_turn=cfg.walk_turn)
        self.scene.move_target_to(self._path.start)

    def _move_object(self) -> None:
        start = time.perf_counter()
        if self._path is not None:
            self.scene.move_target_to(self._path.advance(self.config.dt))
        self.timings["object"] = time.perf_counter() - start

    @property
    def object_path(self) -> ObjectPath | None:
        """The target's path this episode (None: static)."""
        return self._path

    def _info(self) -> dict[str, Any]:
        uv = self.oracle_uv()
        return {
            "oracle_uv": uv,
            "object_xyz": self.object_xyz,
            "ee_xy": self.ee_xy,
            "target_xy": self._target_xy.astype(np.float32),
            "centred": bool(np.all(np.abs(uv) < self.config.centred_tolerance)),
            "in_view": bool(np.all(np.abs(uv) <= 1.0)),
            "renderer": self.renderer,
            "ik_error": float(self._ik_error),
            "step": self._steps,
            "object": self.scene.target_name,
            "family": self.scene.target_family,
            "table": self.scene.look.table.label,
            "objects_xyz": self.scene.centres.astype(np.float32),
        }

    def _apply_look(self, rng: np.random.Generator) -> None:
        """The episode's look (appearance.py): drawn from a child of ``rng``, so it leaves the
        spawn and start draws as they are without randomisation."""
        cfg = self.config
        n = len(self.scene.sources)
        look = (draw_look(cfg.randomise, cfg.table, n, rng.spawn(1)[0]) if cfg.randomises_look
                else Look(colours=(None,) * n, table=draw_table(cfg.table, rng)))
        self.scene.apply_look(look)
        self.camera.light_direction = look.light_direction
        self.camera.exposure = look.exposure

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episode: spawn the object(s), put the end effector at a random point within
        ``action_scale`` of the target (clamped to the reach), reset the locator."""
        super().reset(seed=seed)
        rng = self.np_random
        self.scene.reset_arm()
        self.scene.spawn(rng)
        self._apply_look(rng)
        self._start_path(rng)
        self.timings = {"object": 0.0}
        offset = rng.uniform(-1.0, 1.0, size=2) * self._scale
        self._move(self.scene.target_centre[:2] + offset)
        self._steps = 0
        self._ready = True
        self.locator.reset()
        obs, _ = self._observe()
        return obs, self._info()

    def step(self, action):
        """Move by ``action * action_scale`` (clamped); reward -(|u| + |v|) of the oracle."""
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self._move_object()
        self._move(self.camera.eye[:2] + action * self._scale)
        self._steps += 1
        obs, _ = self._observe()
        info = self._info()
        reward = centring_reward(info["oracle_uv"])
        truncated = self._steps >= self.config.max_episode_steps
        return obs, reward, False, truncated, info

    def close(self) -> None:
        """Release the renderer and the PyBullet client."""
        if getattr(self, "client", None) is not None and self.client >= 0:
            self.camera.close()
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1
        super().close()


def make_env(config: HandEyeConfig | None = None, locator: Locator | None = None,
             **overrides: Any) -> HandEyeEnv:
    """A :class:`HandEyeEnv` from a config; ``locator`` replaces the named one."""
    return HandEyeEnv(config, locator=locator, **overrides)
