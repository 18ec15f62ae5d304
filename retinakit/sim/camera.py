"""The in-wrist camera: its matrices, the oracle projection and rendering (EGL or TinyRenderer).

Image coordinates: ``u`` is the horizontal offset of a point from the image centre divided by
half the width (positive to the right), ``v`` the vertical offset divided by half the height
(positive downwards, like image rows); both lie in [-1, 1] inside the view. A pixel's centre
``(col + 0.5, row + 0.5)`` maps to ``u = (col + 0.5) / (W / 2) - 1``, so the oracle projection
and an image-moment centroid use the same convention.
"""

from __future__ import annotations

import pkgutil
import warnings

import cv2
import numpy as np

from retinakit.sim._bullet import p, quiet_output

#: Near and far clipping planes, metres.
NEAR, FAR = 0.01, 5.0
#: Frames rendered and discarded after the EGL plugin starts (see Camera.render).
EGL_WARMUP_FRAMES = 3
#: Each renderer's own light when none is given (measured: passing these gives its images
#: exactly). PyBullet keeps the last light it was given, so every frame passes one; EGL takes
#: it as the light's position, TinyRenderer as a direction.
DEFAULT_LIGHT = {"egl": (-5.0, -40.0, 200.0), "tiny": (-50.0, 30.0, 100.0)}

_warned_fallback = False
#: The camera holding the EGL plugin in this process. Two EGL plugin instances in one process
#: draw into each other's GL context (blank images), so only one environment per process
#: renders with EGL at a time; others fall back to TinyRenderer (with a warning).
_egl_owner: Camera | None = None


def _warn_fallback(reason: str) -> None:
    global _warned_fallback
    if not _warned_fallback:
        warnings.warn(f"EGL renderer unavailable ({reason}); using TinyRenderer", stacklevel=3)
        _warned_fallback = True


def _project(pv: np.ndarray, point) -> np.ndarray:
    """(u, v) of a world point through a projection @ view matrix (4, 4)."""
    clip = pv @ np.array([point[0], point[1], point[2], 1.0])
    return np.array([clip[0] / clip[3], -clip[1] / clip[3]])


class Camera:
    """A pinhole camera fixed to a link, looking along the link's z axis.

    ``update(position, orientation)`` sets the pose (the link's world frame); ``project`` maps
    world points to (u, v); ``render`` draws the current view. The renderer is chosen by
    :meth:`prepare` (``"auto"``/``"egl"``: load the EGL plugin, fall back to TinyRenderer with
    one warning if that fails), which environments call only when they render, so those that
    never render never create a GL context.
    """

    def __init__(self, client: int, width: int, height: int, fov_deg: float,
                 renderer: str = "auto", shadows: bool = True) -> None:
        self.client = client
        self.width = int(width)
        self.height = int(height)
        self.fov_deg = float(fov_deg)
        self.requested_renderer = renderer
        self.shadows = shadows
        #: "egl" or "tiny" once resolved, "none" before the first render.
        self.renderer = "none"
        self._plugin: int | None = None
        self._warmup_pending = False
        self.projection = p.computeProjectionMatrixFOV(
            self.fov_deg, self.width / self.height, NEAR, FAR, physicsClientId=client
        )
        # Column-major 4x4 from PyBullet -> row-major numpy for projecting points.
        self._proj = np.asarray(self.projection, dtype=np.float64).reshape(4, 4).T
        # TinyRenderer samples pixels half a pixel off OpenGL's convention (its images sit
        # +0.5 px right and up of EGL's); shifting its projection by half a pixel makes both
        # renderers agree with `project` (checked with the threshold locator).
        shift = np.eye(4)
        shift[0, 3], shift[1, 3] = -1.0 / self.width, -1.0 / self.height
        self._tiny_projection = tuple((shift @ self._proj).T.reshape(-1))
        #: Unit direction towards the light (world); None: the renderer's default light.
        self.light_direction: tuple[float, float, float] | None = None
        #: Gain applied to rendered images: the light's intensity as the camera's exposure
        #: (the EGL renderer ignores light colour and coefficients).
        self.exposure = 1.0
        self.view: tuple[float, ...] = ()
        self._view = np.eye(4)
        self._pv = self._proj.copy()
        self.eye = np.zeros(3)
        self.up = np.array([1.0, 0.0, 0.0])
        self.forward = np.array([0.0, 0.0, -1.0])

    # ------------------------------------------------------------------ pose and projection
    def update(self, position, orientation) -> None:
        """Place the camera at a link frame: looking along its z axis, image up = its x axis."""
        rot = np.asarray(p.getMatrixFromQuaternion(orientation), dtype=np.float64).reshape(3, 3)
        self.eye = np.asarray(position, dtype=np.float64)
        self.forward = rot[:, 2]
        self.up = rot[:, 0]
        self.view = self._view_from(self.eye)
        self._view = np.asarray(self.view, dtype=np.float64).reshape(4, 4).T
        self._pv = self._proj @ self._view

    def project(self, point) -> np.ndarray:
        """(u, v) of a world point, float64; outside [-1, 1] when out of view."""
        return _project(self._pv, point)

    def _view_from(self, eye) -> list[float]:
        """The view matrix (PyBullet's flat list) of this camera moved to ``eye``."""
        eye = np.asarray(eye, dtype=np.float64)
        return p.computeViewMatrix(eye.tolist(), (eye + self.forward).tolist(),
                                   self.up.tolist(), physicsClientId=self.client)

    def project_from(self, eye, point) -> np.ndarray:
        """(u, v) of a world point seen by this camera moved to ``eye`` (same orientation)."""
        view = np.asarray(self._view_from(eye), dtype=np.float64).reshape(4, 4).T
        return _project(self._proj @ view, point)

    def render_from(self, eye) -> np.ndarray:
        """The view of a second camera at ``eye`` with this one's orientation, intrinsics,
        light and exposure (a stereo partner: the arm does not move, so neither do the
        shadows): uint8 (height, width, 3), RGB. This camera's pose is unchanged."""
        view = self.view
        self.view = self._view_from(eye)
        try:
            return self.render()
        finally:
            self.view = view

    def half_extent_at(self, distance: float) -> tuple[float, float]:
        """Half-extent of the view (along image height, along image width) at a distance."""
        half_h = distance * np.tan(np.radians(self.fov_deg) / 2)
        return half_h, half_h * self.width / self.height

    def matrices(self) -> dict[str, np.ndarray]:
        """Intrinsics/extrinsics needed to reproduce the labels (stored in datasets)."""
        return {
            "view_matrix": self._view.astype(np.float64),
            "projection_matrix": self._proj.astype(np.float64),
            "eye": self.eye.copy(),
            "forward": self.forward.copy(),
            "up": self.up.copy(),
        }

    # ------------------------------------------------------------------ rendering
    def prepare(self) -> bool:
        """Choose the renderer (once). Returns True when the EGL plugin was loaded now.

        The EGL plugin only draws visual shapes created after it was loaded, so call this
        before building the scene, or rebuild the scene when it returns True.
        """
        if self.renderer != "none":
            return False
        if self.requested_renderer == "tiny":
            self.renderer = "tiny"
            return False
        global _egl_owner
        try:
            if _egl_owner is not None:
                raise RuntimeError("another environment in this process holds the EGL renderer")
            loader = pkgutil.get_loader("eglRenderer")
            if loader is None:
                raise RuntimeError("pybullet's eglRenderer module is missing")
            with quiet_output():
                plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin",
                                      physicsClientId=self.client)
            if plugin < 0:
                raise RuntimeError("loadPlugin returned -1")
        except Exception as exc:  # noqa: BLE001 - any failure means: use TinyRenderer
            _warn_fallback(str(exc))
            self.renderer = "tiny"
            return False
        self._plugin = plugin
        _egl_owner = self
        self.renderer = "egl"
        self._warmup_pending = True
        return True

    def _grab(self, width: int, height: int) -> np.ndarray:
        egl = self.renderer == "egl"
        light = DEFAULT_LIGHT[self.renderer]
        if self.light_direction is not None:  # as far away as the default light
            light = tuple(float(np.linalg.norm(light)) * np.asarray(self.light_direction))
        _, _, rgba, _, _ = p.getCameraImage(
            width, height, self.view, self.projection if egl else self._tiny_projection,
            shadow=int(self.shadows),
            renderer=p.ER_BULLET_HARDWARE_OPENGL if egl else p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            lightDirection=list(light),
            physicsClientId=self.client,
        )
        # OpenCV drops the alpha channel ~30x faster than a numpy slice copy (0.2 vs 7 ms at
        # 1280x800) and returns a contiguous array.
        image = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4),
                             cv2.COLOR_RGBA2RGB)
        if self.exposure != 1.0:
            image = cv2.convertScaleAbs(image, alpha=self.exposure)  # saturates at 255
        return image

    def render(self) -> np.ndarray:
        """The current view as uint8 (height, width, 3), RGB. Call :meth:`prepare` first."""
        if self.renderer == "none":
            raise RuntimeError("Camera.prepare() must run before render()")
        if self.renderer == "egl" and self._warmup_pending:
            # The plugin's first frames lack the shadows of later ones (one or two frames,
            # depending on when the shapes were created): render a few throwaway frames, so
            # the same state always gives the same image, first frame or hundredth.
            try:
                with quiet_output():  # the plugin prints GL details on its first frame
                    for _ in range(EGL_WARMUP_FRAMES):
                        self._grab(self.width, self.height)
                    image = self._grab(self.width, self.height)
            except p.error as exc:
                self.close()
                _warn_fallback(str(exc))
                self.renderer = "tiny"
                return self.render()
            self._warmup_pending = False
            return image
        return self._grab(self.width, self.height)

    def close(self) -> None:
        """Unload the EGL plugin (if loaded), so another environment may use it."""
        global _egl_owner
        if self._plugin is not None:
            try:
                with quiet_output():
                    p.unloadPlugin(self._plugin, physicsClientId=self.client)
            except p.error:
                pass
            self._plugin = None
        if _egl_owner is self:
            _egl_owner = None
