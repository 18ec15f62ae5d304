"""Locators: where the target is in the camera image, as (u, v) in [-1, 1].

A locator is any object with this interface (later issues add a trained ResNet)::

    class Locator:
        name: str
        needs_image: bool        # False: the environment does not render for it
        def reset(self) -> None: ...            # called at every episode start
        def locate(self, image, env) -> np.ndarray: ...   # (2,) float32 (u, v) in [-1, 1]

``image`` is the full-size camera image (uint8 H x W x 3, RGB) when ``needs_image`` is True,
else None; ``env`` is the :class:`~retinakit.sim.env.HandEyeEnv` (for oracle access).
u is the horizontal offset of the object's centre from the image centre divided by half the
width, v the vertical offset divided by half the height (rows grow downwards).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import cv2
import numpy as np

from retinakit.errors import ConfigError

if TYPE_CHECKING:
    from retinakit.sim.env import HandEyeEnv

#: The paper's blue threshold, OpenCV HSV (H in 0-180).
BLUE_LOWER = (100, 150, 0)
BLUE_UPPER = (140, 255, 255)


@runtime_checkable
class Locator(Protocol):
    """The interface the environment uses to get (u, v)."""

    name: str
    needs_image: bool

    def reset(self) -> None:
        """Forget any per-episode state."""

    def locate(self, image: np.ndarray | None, env: HandEyeEnv) -> np.ndarray:
        """(u, v) of the target, float32 (2,), in [-1, 1]."""


class OracleLocator:
    """Projects the target's centre through the camera's view and projection matrices.

    Exact and needs no render (microseconds); the reward always uses it.
    """

    name = "oracle"
    needs_image = False

    def reset(self) -> None:
        """Nothing to reset."""

    def locate(self, image: np.ndarray | None, env: HandEyeEnv) -> np.ndarray:  # noqa: ARG002
        """The oracle (u, v), clipped to [-1, 1]."""
        return np.clip(env.oracle_uv(), -1.0, 1.0).astype(np.float32)


class ThresholdLocator:
    """The paper's colour locator: HSV threshold, then the centroid from image moments.

    Defaults find the blue cube (OpenCV HSV H 100-140, S 150-255, V 0-255). When no pixel
    passes, it returns the last position found this episode (the image centre at first) and
    sets ``found`` to False.
    """

    name = "threshold"
    needs_image = True

    def __init__(self, lower: tuple[int, int, int] = BLUE_LOWER,
                 upper: tuple[int, int, int] = BLUE_UPPER) -> None:
        self.lower = np.array(lower, dtype=np.uint8)
        self.upper = np.array(upper, dtype=np.uint8)
        self.found = False
        self._last = np.zeros(2, dtype=np.float32)

    def reset(self) -> None:
        """Forget the last position."""
        self.found = False
        self._last = np.zeros(2, dtype=np.float32)

    def mask(self, image: np.ndarray) -> np.ndarray:
        """The uint8 mask (0/255) of pixels inside the threshold."""
        hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
        return cv2.inRange(hsv, self.lower, self.upper)

    def locate(self, image: np.ndarray | None, env: HandEyeEnv | None = None) -> np.ndarray:  # noqa: ARG002
        """(u, v) of the centroid of the thresholded pixels (pixel centres at +0.5)."""
        if image is None or image.ndim != 3 or image.shape[2] != 3:
            found = None if image is None else image.shape
            raise ConfigError(f"threshold locator: expected an RGB image (H, W, 3), found {found}")
        moments = cv2.moments(self.mask(image), binaryImage=True)
        if moments["m00"] <= 0:
            self.found = False
            return self._last.copy()
        height, width = image.shape[:2]
        cx = moments["m10"] / moments["m00"] + 0.5
        cy = moments["m01"] / moments["m00"] + 0.5
        uv = np.array([cx / (width / 2) - 1.0, cy / (height / 2) - 1.0], dtype=np.float32)
        self.found = True
        self._last = np.clip(uv, -1.0, 1.0)
        return self._last.copy()


_LOCATORS = {"oracle": OracleLocator, "threshold": ThresholdLocator}


def make_locator(name: str) -> Locator:
    """A locator by name: "oracle" or "threshold"."""
    if name not in _LOCATORS:
        raise ConfigError(f"locator: expected one of {', '.join(_LOCATORS)}, found {name!r}")
    return _LOCATORS[name]()
