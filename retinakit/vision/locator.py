"""``VisionLocator``: the environment's Locator interface backed by a trained ResNet.

It turns the rendered camera image into a cortical image (through the retina, or by a resize for
a "downscale" model) and returns the network's (u, v); see :class:`retinakit.vision.VisionModel`.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from retinakit.errors import ConfigError
from retinakit.vision.api import VisionModel, load
from retinakit.vision.fixations import (
    DEFAULT_SACCADE,
    check_fixations,
    fixation_looks,
    fixation_shifts,
)
from retinakit.vision.stereo import check_stereo, second_view, stereo_frame


class VisionLocator:
    """Locates the object with a trained vision model: ``locate(image, env) -> (u, v)``.

    ``model`` is a :class:`VisionModel` or the path of a ``vision_model`` artifact.
    ``fixations`` > 1 looks at each frame from a k x k grid of fixations ``saccade`` image
    heights apart and averages what they give (:mod:`retinakit.vision.fixations`).
    ``stereo`` > 0 renders a second view beside the camera (the table ``stereo`` image widths
    apart in the two) and shows the network the frame with the table flattened around what
    stands up from it (:mod:`retinakit.vision.stereo`); it needs the environment.
    """

    needs_image = True

    def __init__(
        self, model: VisionModel | str | os.PathLike, name: str = "vision", device: str = "cpu",
        fixations: int = 1, saccade: float = DEFAULT_SACCADE, stereo: float = 0.0,
    ) -> None:
        check_fixations(fixations, saccade)
        check_stereo(stereo)
        self.model = model if isinstance(model, VisionModel) else load(model, device=device)
        self.name = name
        self.fixations = int(fixations)
        self.saccade = float(saccade)
        self.stereo = float(stereo)
        #: Seconds the last ``locate`` spent in the retina (camera -> cortical image), in the
        #: network and (with ``stereo``) on the second view (its render and the comparison).
        self.timings: dict[str, float] = {}

    def reset(self) -> None:
        """Nothing to reset: the network has no state between steps."""

    def locate(self, image: np.ndarray | None, env: Any = None) -> np.ndarray:
        """(u, v) float32 (2,) predicted from the camera image (uint8 (H, W, 3)); with
        ``stereo``, ``env`` (the HandEyeEnv that rendered it) renders the second view."""
        if image is None:
            raise ConfigError("the vision locator needs the camera image (got None); render it")
        frame = np.asarray(image)
        if self.stereo <= 0:
            return self._predict(frame)
        if env is None:
            raise ConfigError("the stereo vision locator needs the environment's camera")
        start = time.perf_counter()
        standing = second_view(frame, env, self.stereo)
        if standing.found:  # the network sees the table flattened around what stands up
            frame = stereo_frame(frame, standing)
        stereo_s = time.perf_counter() - start
        uv = self._predict(frame)
        self.timings["stereo"] = stereo_s
        return uv

    def _predict(self, frame: np.ndarray) -> np.ndarray:
        """(u, v) of one frame, from every fixation."""
        if self.fixations > 1:
            return self.looks(frame).mean(axis=0)
        # predict_images in its two parts, timed apart (the same numbers)
        start = time.perf_counter()
        cortical = self.model.to_cortical(frame[None])
        mid = time.perf_counter()
        uv = self.model.predict_cortical(cortical)[0].astype(np.float32)
        self.timings = {"retina": mid - start, "network": time.perf_counter() - mid}
        return uv

    def looks(self, image: np.ndarray) -> np.ndarray:
        """(u, v) of the frame from each of the locator's fixations, float32 (fixations, 2)
        (:func:`~retinakit.vision.fixations.fixation_looks`)."""
        shifts = fixation_shifts(self.fixations, self.saccade, np.asarray(image).shape[0])
        self.timings = {}
        return fixation_looks(self.model, image, shifts, self.timings)

    def __repr__(self) -> str:
        return (
            f"VisionLocator({self.model.architecture}, {self.model.transform}, {self.model.path}"
            f"{f', {self.fixations} fixations' if self.fixations > 1 else ''}"
            f"{f', stereo {self.stereo:g}' if self.stereo > 0 else ''})"
        )
