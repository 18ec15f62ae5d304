"""Stereo parallax: keep what stands up from the table, flatten the table itself.

A locator trained on randomised tables still takes a fleck of terrazzo or the edge of a stripe
for the object: in one image a flat blob and a small object standing on the table can look
alike, and at the 8k retina's peripheral resolution they often do. Two views tell them apart.
A second wrist camera beside the first (its image axes parallel, ``baseline`` metres along the
image's x axis) sees every point of the table top shifted by the same number of pixels (the
camera looks straight down), and anything standing on the table shifted by more (the nearer,
the more). Shift the second image back by the table's shift and subtract: the table cancels,
texture and all, and so does every shadow on it (the arm's included: shadows lie on the
table); what is left is the outline of what stands up (the object, and the gripper's fingers
in the corner of the view).

The baseline is chosen so that the table's shift is a whole number of pixels
(:func:`stereo_baseline`), so the two images of the table agree pixel for pixel, not after an
interpolation that would leave every sharp texture edge in the residual. What stands up is the
residual's regions, each filled by its convex hull (a flat-coloured object leaves only its
outline; a shift along x leaves no residual along its edges parallel to x, so the regions side
by side are grouped first) (:func:`standing_mask`). The locator then sees the frame with the
rest, the table, smoothed flat (:func:`flatten_table`: a blur over the table's pixels alone,
so flecks and stripes go and shading stays): a plain table with the object on it, a case its
training data holds (random flat table colours). Where nothing but the gripper stands out (an
object too low for the disparity, or one in the strip the second view does not cover) the
frame is left as it was.

The settings (:data:`DEFAULT_STEREO`, :data:`TABLE_BLUR`, ...) were chosen on shapes and
tables the zoo's any-object locator trained on (a probe, in the git history as
``scripts/anyobject_stereo_probe.py``). The cost is one more render per frame and its
comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from retinakit.config import require

#: The table's disparity between the two views, as a fraction of the image width (24 px at
#: 320 wide: an 8.6 cm baseline at the paper's 0.45 m above the table). A 5 cm tall object's
#: top then moves 3 px more than the table under it.
DEFAULT_STEREO = 0.075
#: Residual (grey levels, largest channel, after a Gaussian blur of sigma 1.5 px) above which a
#: pixel does not move with the table.
RESIDUAL_THRESHOLD = 25.0
#: Residual pixels are grown by this fraction of the image width (3 px at 320) before their
#: regions are filled: a margin around what stands up, and fewer breaks in an outline.
KEEP_RADIUS = 0.01
#: Sigma of the blur that smooths the table (flecks and stripes go, shading stays), as a
#: fraction of the image width (0: one flat colour).
TABLE_BLUR = 0.1
#: Residual regions side by side within this fraction of the image width (19 px at 320) are
#: one object's (the two sides of a flat top).
GROUP_WIDTH = 0.06
#: A group with fewer residual pixels than this fraction of the image is noise, not an object
#: (19 px at 320x200).
MIN_AREA = 3e-4
#: Residual regions touching the bottom edge are the gripper's fingers (always in view there);
#: they are kept in the frame but do not count as something found.
_BOTTOM_ROWS = 2


def check_stereo(stereo: float) -> None:
    """One-line error for a disparity outside [0, 0.25] of the image width."""
    require(0.0 <= float(stereo) <= 0.25,
            f"--stereo: expected the table's disparity as a fraction of the image width in "
            f"[0, 0.25] (0: one camera), found {stereo}")


def disparity_pixels(stereo: float, width: int) -> int:
    """The table's shift between the views in whole pixels (at least 1 when stereo > 0)."""
    check_stereo(stereo)
    return max(1, int(round(float(stereo) * width))) if stereo > 0 else 0


def stereo_baseline(camera: Any, disparity_px: int, table_z: float) -> np.ndarray:
    """The world offset (3,) of the second camera from ``camera`` (a
    :class:`~retinakit.sim.camera.Camera`) along its image x axis, such that a point of the
    plane z = ``table_z`` moves by exactly ``disparity_px`` pixels to the left in the second
    image (a camera looking straight down; the projection is linear in the offset)."""
    right = np.cross(np.asarray(camera.forward, np.float64), np.asarray(camera.up, np.float64))
    right /= np.linalg.norm(right)
    point = np.array([camera.eye[0], camera.eye[1], table_z])
    # pixels per metre of camera motion along `right`, from the camera's own projection
    du = camera.project_from(camera.eye + right, point)[0] - camera.project(point)[0]
    px_per_m = abs(du) * camera.width / 2
    require(px_per_m > 1e-9, "stereo: the table is not in front of the camera")
    sign = 1.0 if du < 0 else -1.0  # the table must move left: content shifts by -disparity
    return sign * right * (disparity_px / px_per_m)


@dataclass(frozen=True)
class StandingMask:
    """What :func:`standing_mask` finds."""

    residual: np.ndarray   # float32 (H, W): grey levels that do not move with the table
    objects: np.ndarray    # bool (H, W): what stands up, each part grown and filled (its hull)
    gripper: np.ndarray    # bool (H, W): the gripper's fingers (the hull of their residual)

    @property
    def found(self) -> bool:
        """Anything standing up other than the gripper's fingers."""
        return bool(self.objects.any())

    @property
    def mask(self) -> np.ndarray:
        """Every pixel kept when the table is flattened: objects and gripper."""
        return self.objects | self.gripper


def _hulls(labels: np.ndarray, which: list[int], shape: tuple[int, int]) -> np.ndarray:
    """The filled convex hull of each labelled region in ``which``: bool ``shape``."""
    out = np.zeros(shape, np.uint8)
    for label in which:
        points = np.argwhere(labels == label)[:, ::-1].astype(np.int32)
        cv2.fillConvexPoly(out, cv2.convexHull(points), 1)
    return out > 0


def standing_mask(first: np.ndarray, second: np.ndarray, disparity_px: int,
                  threshold: float = RESIDUAL_THRESHOLD,
                  keep_px: int | None = None) -> StandingMask:
    """What stands up from the table in ``first`` (uint8 (H, W, 3)), given ``second``, the
    view ``disparity_px`` pixels of table shift to the right of it (:func:`stereo_baseline`).
    The second image is shifted back by the table's shift; the strip it does not cover (the
    first image's leftmost ``disparity_px`` columns) has no residual. Residual pixels are
    grown by ``keep_px`` (default: :data:`KEEP_RADIUS` of the width) and grouped (side by side
    within :data:`GROUP_WIDTH`); each group with at least :data:`MIN_AREA` of the image in
    residual pixels becomes its convex hull (a flat-coloured object leaves only its outline,
    not always closed), those touching the bottom edge being the gripper's fingers."""
    first = np.asarray(first)
    second = np.asarray(second)
    require(first.shape == second.shape and first.ndim == 3,
            f"stereo: two images of one shape expected, found {first.shape} and {second.shape}")
    h, w = first.shape[:2]
    d = int(disparity_px)
    require(0 < d < w, f"stereo: disparity {d} px outside (0, {w})")
    if keep_px is None:
        keep_px = max(1, int(round(KEEP_RADIUS * w)))
    aligned = np.empty_like(second)
    aligned[:, d:] = second[:, :w - d]  # a table point at column c in `first` is at c - d
    aligned[:, :d] = first[:, :d]       # not covered by the second view: no evidence
    diff = cv2.absdiff(first, aligned).max(axis=2).astype(np.float32)
    residual = cv2.GaussianBlur(diff, (0, 0), 1.5)
    raw = residual > float(threshold)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * keep_px + 1, 2 * keep_px + 1))
    grown = cv2.dilate(raw.astype(np.uint8), kernel)
    # A shift along x leaves no residual along an edge parallel to x: a box's top face shows
    # its left and right edges only. Group what lies side by side within GROUP_WIDTH.
    gx = max(keep_px, int(round(GROUP_WIDTH * w)))
    groups = cv2.dilate(grown, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * gx + 1,
                                                                          2 * keep_px + 1)))
    count, labels = cv2.connectedComponents(groups, connectivity=8)
    area = np.bincount(labels[raw], minlength=count)  # residual pixels in each group
    big = [k for k in range(1, count) if area[k] >= MIN_AREA * h * w]
    bottom = set(np.unique(labels[h - _BOTTOM_ROWS:][grown[h - _BOTTOM_ROWS:] > 0]).tolist())
    labels = np.where(grown > 0, labels, 0)  # each group's hull is of its own pixels
    objects = _hulls(labels, [k for k in big if k not in bottom], (h, w))
    gripper = _hulls(labels, [k for k in big if k in bottom], (h, w))
    return StandingMask(residual=residual, objects=objects & ~gripper, gripper=gripper)


def flatten_table(image: np.ndarray, keep: np.ndarray, blur_px: float = 0.0) -> np.ndarray:
    """``image`` with the table smoothed flat: every pixel outside ``keep`` gets the table's
    colour there, blurred with a Gaussian of sigma ``blur_px`` over the table's pixels alone
    (what stands up does not bleed into it), so flecks and stripes go and shading stays;
    ``blur_px`` 0: the table's median colour everywhere. uint8 (H, W, 3)."""
    image = np.asarray(image)
    table = ~np.asarray(keep, bool)
    out = image.copy()
    if not table.any():
        return out
    if blur_px > 0:
        weight = table.astype(np.float32)
        total = cv2.GaussianBlur(image.astype(np.float32) * weight[..., None], (0, 0), blur_px)
        norm = cv2.GaussianBlur(weight, (0, 0), blur_px)
        smooth = total / np.maximum(norm, 1e-6)[..., None]
        out[table] = np.clip(smooth[table] + 0.5, 0, 255).astype(np.uint8)
    else:
        out[table] = np.median(image[table], axis=0).astype(np.uint8)
    return out


def second_view(image: np.ndarray, env: Any, stereo: float) -> StandingMask:
    """What stands up in ``image`` (the env's current camera image): renders the second view
    from the env's camera (:meth:`~retinakit.sim.camera.Camera.render_from`) and compares
    (:func:`standing_mask`)."""
    from retinakit.sim.scene import TABLE_TOP

    image = np.asarray(image)
    width = image.shape[1]
    d = disparity_pixels(stereo, width)
    camera = env.camera
    second = camera.render_from(camera.eye + stereo_baseline(camera, d, TABLE_TOP))
    return standing_mask(image, second, d)


def stereo_frame(image: np.ndarray, standing: StandingMask) -> np.ndarray:
    """The frame with the table flattened around what stands up (:func:`flatten_table`)."""
    image = np.asarray(image)
    return flatten_table(image, standing.mask, TABLE_BLUR * image.shape[1])
