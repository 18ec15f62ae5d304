"""Several fixations per frame: a locator that looks at one image from a small grid of points.

The retina samples around one fixation point, so an object's estimated position carries an
error that depends on where the object falls on the retina's cells (measured on the any-object
locator: near the image centre a random_urdfs shape is off by ~3 px in v, and closed-loop
episodes stop on that error). Looking at the same frame from a few nearby fixations, like the
small eye movements of a fixating eye, puts the object on other cells each time; every look's
(u, v) is moved back by its own shift and the looks are averaged.

Moving the fixation by (-dx, -dy) pixels is moving the image content by (+dx, +dy): the retina
stays as it was built, the frame is translated by whole pixels (exact, no resampling; the edge
rows and columns repeat where the shift uncovers them), and a prediction on the shifted frame
is the true (u, v) plus (dx / (W / 2), dy / (H / 2)).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from retinakit.config import require

#: Fixations a locator may use: 1 (just the centre), or a k x k grid for odd k.
FIXATION_COUNTS = (1, 9, 25)
#: Grid spacing, as a fraction of the image height (10 px at 320x200; chosen on images of
#: random-train objects, never on the test objects).
DEFAULT_SACCADE = 0.05


def check_fixations(fixations: int, saccade: float) -> None:
    """One-line errors for a fixation count outside FIXATION_COUNTS or a negative spacing."""
    require(int(fixations) in FIXATION_COUNTS,
            f"--fixations: expected one of {', '.join(map(str, FIXATION_COUNTS))}, "
            f"found {fixations}")
    require(0.0 <= float(saccade) <= 0.25,
            f"--saccade: expected a fraction of the image height in [0, 0.25], found {saccade}")


def check_locator_fixations(locator: str | None, fixations: int, saccade: float,
                            stereo: float = 0.0) -> None:
    """A run's locator options: several fixations (and a stereo view,
    :mod:`retinakit.vision.stereo`) only for ``locator="vision"``, and valid."""
    from retinakit.vision.stereo import check_stereo

    require(int(fixations) == 1 or locator == "vision",
            "--fixations: only used with --locator vision")
    require(float(stereo) == 0.0 or locator == "vision",
            "--stereo: only used with --locator vision")
    if locator == "vision":
        check_fixations(fixations, saccade)
        check_stereo(stereo)


def locator_options(locator: str | None, fixations: int, saccade: float,
                    stereo: float = 0.0) -> dict | None:
    """The ``VisionLocator`` options of a run (``make_state_env(locator_options=...)``): its
    fixations and stereo disparity for ``locator="vision"``, None for the other locators."""
    if locator != "vision":
        return None
    return {"fixations": int(fixations), "saccade": float(saccade), "stereo": float(stereo)}


def fixation_shifts(fixations: int, saccade: float, height: int) -> np.ndarray:
    """Whole-pixel image shifts (dx, dy), int (n, 2), of a k x k grid centred on (0, 0) with a
    spacing of ``saccade * height`` pixels (rounded); (0, 0) comes first."""
    check_fixations(fixations, saccade)
    k = math.isqrt(int(fixations))
    step = int(round(float(saccade) * height))
    grid = [(dx * step, dy * step) for dy in range(-(k // 2), k // 2 + 1)
            for dx in range(-(k // 2), k // 2 + 1) if (dx, dy) != (0, 0)]
    grid.insert(0, (0, 0))  # the plain look first
    return np.asarray(grid, dtype=np.int64).reshape(-1, 2)


def shift_image(image: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``image`` (H, W, C) with its content moved by (dx, dy) whole pixels (right, down); the
    uncovered border repeats the nearest edge row or column."""
    h, w = image.shape[:2]
    rows = np.clip(np.arange(h) - dy, 0, h - 1)
    cols = np.clip(np.arange(w) - dx, 0, w - 1)
    return image[rows[:, None], cols[None, :]]


def shifted_views(image: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """The frame seen from every fixation: uint8 (n, H, W, C), one shifted copy per shift."""
    return np.stack([image if (dx, dy) == (0, 0) else shift_image(image, int(dx), int(dy))
                     for dx, dy in shifts])


def shifts_in_uv(shifts: np.ndarray, width: int, height: int) -> np.ndarray:
    """The (u, v) that each pixel shift adds to an object's position, float32 (n, 2)."""
    return (np.asarray(shifts, np.float64) / [width / 2, height / 2]).astype(np.float32)


def fixation_looks(model: Any, frame: np.ndarray, shifts: np.ndarray,
                   timings: dict[str, float] | None = None) -> np.ndarray:
    """Every fixation's (u, v) of the frame, moved back by its shift: float32 (n, 2), from a
    vision model (``to_cortical`` and ``predict_cortical``; the retina and the network run once
    on the batch of shifted frames). Their mean is the locator's answer, their spread how much
    it depends on where the object fell on the retina. ``timings`` gets the seconds spent in
    the retina (shifts included) and in the network."""
    frame = np.asarray(frame)
    start = time.perf_counter()
    views = shifted_views(frame, shifts)
    cortical = model.to_cortical(views, batch_size=len(views))
    mid = time.perf_counter()
    uv = np.asarray(model.predict_cortical(cortical, batch_size=len(views)), np.float32)
    if timings is not None:
        timings.update(retina=mid - start, network=time.perf_counter() - mid)
    return uv - shifts_in_uv(shifts, frame.shape[1], frame.shape[0])
