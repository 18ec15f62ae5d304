"""Where an object's centre is: the label conventions (``HandEyeConfig.label_centre``).

The label of every image (the target's (u, v)), the reward, "centred" and the clamp all follow
one point per object, its *centre*. Seen from the wrist camera looking straight down, a user
means by it a point over the object, in its middle; for a cube or a cylinder every reasonable
definition agrees, but for a mug (a body with a handle), an L or a pan with a long arm they do
not (``docs/concepts/object-centre.md``, with the measurements). The conventions, each computed
from the object's top-down silhouette (the visual shapes, orthographic, as placed this
episode) except ``box``:

- ``box``: the centre of the object's world bounding box (PyBullet's AABB of its collision
  shapes); the label before issue #58, and what artifacts without ``label_centre`` meant;
- ``silhouette``: the centroid (centre of area) of the top-down silhouette;
- ``hull``: the centroid of the silhouette's convex hull;
- ``inscribed``: the centre of the largest circle inside the silhouette (ties: the ridge point
  nearest the ridge's centroid);
- ``core``: the silhouette's *core* -- the silhouette without its thin parts (a morphological
  opening by a disk of half the largest inscribed radius: handles, arms and spouts thinner than
  that radius go) -- its centroid, moved onto the core's interior (the points at least that
  radius from the silhouette's edge) when it falls outside. Always over the object, in its
  body; equal to ``silhouette`` for shapes without thin parts.

Cubes and the procedural primitives (boxes, cylinders, spheres, capsules) are symmetric about
their box centre seen from above: every convention is their box centre, computed without a
render. The z of every centre is the box centre's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from retinakit.sim._bullet import p, quiet_output

#: The label conventions, in the order the docs and tables list them.
LABEL_CENTRES = ("box", "silhouette", "hull", "inscribed", "core")
#: The label of new scenes and datasets (chosen in docs/concepts/object-centre.md).
DEFAULT_LABEL_CENTRE = "core"
#: What an artifact that records no ``label_centre`` meant (everything before issue #58).
LEGACY_LABEL_CENTRE = "box"
#: Pixels across the square top-down render of one object (its largest extent plus a margin).
SILHOUETTE_PIXELS = 192
#: Where TinyRenderer samples a pixel, from its centre, in (row, col) pixels (measured against
#: the exact centroids of procedural L-, T- and U-shapes: tests/test_centre.py).
SAMPLE_SHIFT = np.array([0.5, -0.5])
#: The core: the silhouette opened by a disk of this fraction of the largest inscribed radius.
CORE_FRACTION = 0.5
#: Kinds whose silhouette is symmetric about their box centre (no render needed).
SYMMETRIC_KINDS = ("cube", "primitive")


def label_centre_of(config: dict) -> str:
    """The label convention an artifact's recorded config means (``box`` when it records none:
    it was made before the option existed)."""
    return str(config.get("label_centre") or LEGACY_LABEL_CENTRE)


@dataclass
class Silhouette:
    """A top-down silhouette: ``mask[row, col]`` (row 0 at the largest world x, col 0 at the
    largest world y: the wrist camera's orientation), pixel size ``pixel`` metres, and the
    world (x, y) of the centre of the grid ``origin``."""

    mask: np.ndarray
    pixel: float
    origin: np.ndarray

    def world(self, rc: np.ndarray) -> np.ndarray:
        """World (x, y) of (row, col) pixel coordinates (fractional; pixel centres at +0.5)."""
        rc = np.asarray(rc, dtype=np.float64) + SAMPLE_SHIFT
        n_r, n_c = self.mask.shape
        x = self.origin[0] + (n_r / 2 - rc[..., 0]) * self.pixel
        y = self.origin[1] + (n_c / 2 - rc[..., 1]) * self.pixel
        return np.stack([x, y], axis=-1)

    def pixel_of(self, xy: np.ndarray) -> tuple[int, int]:
        """(row, col) of the pixel holding world (x, y) (may lie outside the grid)."""
        n_r, n_c = self.mask.shape
        r = n_r / 2 - (xy[0] - self.origin[0]) / self.pixel - SAMPLE_SHIFT[0]
        c = n_c / 2 - (xy[1] - self.origin[1]) / self.pixel - SAMPLE_SHIFT[1]
        return int(np.floor(r)), int(np.floor(c))

    def contains(self, xy: np.ndarray) -> bool:
        """Whether world (x, y) lies on the silhouette."""
        r, c = self.pixel_of(xy)
        n_r, n_c = self.mask.shape
        return 0 <= r < n_r and 0 <= c < n_c and bool(self.mask[r, c])

    def edge_distance(self, xy: np.ndarray) -> float:
        """Distance (m) from world (x, y) to the silhouette's edge: positive inside, negative
        outside (pixel resolution)."""
        inside = ndimage.distance_transform_edt(np.pad(self.mask, 1))[1:-1, 1:-1]
        outside = ndimage.distance_transform_edt(~self.mask)
        r, c = self.pixel_of(xy)
        if not (0 <= r < self.mask.shape[0] and 0 <= c < self.mask.shape[1]):
            return -float("inf")
        d = inside[r, c] - 0.5 if self.mask[r, c] else -(outside[r, c] - 0.5)
        return float(d * self.pixel)


def _centroid(rc: np.ndarray) -> np.ndarray:
    return rc.mean(axis=0) + 0.5  # pixel centres


def _hull_centroid(rc: np.ndarray) -> np.ndarray:
    """Area centroid of the convex hull of the pixels' corners."""
    corners = np.concatenate([rc + d for d in ((0, 0), (0, 1), (1, 0), (1, 1))]).astype(float)
    try:
        hull = ConvexHull(corners)
    except QhullError:  # degenerate (a line of pixels): its mean
        return _centroid(rc)
    poly = corners[hull.vertices]
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * area)


def _nearest(points: np.ndarray, target: np.ndarray) -> np.ndarray:
    return points[int(np.argmin(np.sum((points + 0.5 - target) ** 2, axis=1)))] + 0.5


def mask_centres(mask: np.ndarray) -> dict[str, np.ndarray]:
    """(row, col) of each silhouette convention (``silhouette``, ``hull``, ``inscribed``,
    ``core``) of a boolean mask, in pixel coordinates (pixel centres at +0.5). ValueError for
    an empty mask."""
    mask = np.asarray(mask, dtype=bool)
    rc = np.argwhere(mask)
    if rc.size == 0:
        raise ValueError("the silhouette is empty")
    inside = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    radius = float(inside.max())
    ridge = np.argwhere(inside >= radius - 0.5)
    centres = {"silhouette": _centroid(rc), "hull": _hull_centroid(rc),
               "inscribed": _nearest(ridge, _centroid(ridge))}
    # the core: thin parts (thinner than the disk) removed by the opening
    r = max(CORE_FRACTION * radius, 1.0)
    yy, xx = np.mgrid[-int(r):int(r) + 1, -int(r):int(r) + 1]
    disk = xx ** 2 + yy ** 2 <= r ** 2
    opened = ndimage.binary_opening(np.pad(mask, int(r) + 1), structure=disk)
    opened = opened[int(r) + 1:-int(r) - 1, int(r) + 1:-int(r) - 1]
    core = np.argwhere(opened) if opened.any() else rc
    point = _centroid(core)
    interior = np.argwhere(inside >= r)
    i, j = np.clip(np.floor(point).astype(int), 0, np.array(mask.shape) - 1)
    if interior.size and inside[i, j] < r:
        point = _nearest(interior, point)
    centres["core"] = point
    return centres


#: A physics-only PyBullet client for the top-down renders, made on first use.
_SILHOUETTE_CLIENT: int | None = None


#: The top-down render looks from this far (m) through a narrow field of view: nearly
#: orthographic (TinyRenderer draws nothing through an orthographic matrix), the scale of a
#: point 10 cm above or below the box centre off by 0.5%, its position by < 0.1 mm.
VIEW_DISTANCE = 20.0


def render_silhouette(body: int, client: int, pixels: int = SILHOUETTE_PIXELS) -> Silhouette:
    """The top-down silhouette of a loaded ``body`` as it stands in ``client`` (its pose kept):
    a TinyRenderer segmentation from straight above (nearly orthographic: VIEW_DISTANCE), of
    the body's pixels alone (call it in a client where nothing else is in the way)."""
    from retinakit.sim.objects import body_aabb

    lo, hi = body_aabb(body, client)
    half = float(np.max(hi[:2] - lo[:2])) / 2 * 1.1 + 1e-3
    centre = (lo + hi) / 2
    eye = centre[2] + VIEW_DISTANCE
    view = p.computeViewMatrix([centre[0], centre[1], eye], [centre[0], centre[1], lo[2] - 1.0],
                               [1, 0, 0])
    fov = float(np.degrees(2 * np.arctan(half / VIEW_DISTANCE)))
    depth = float(hi[2] - lo[2]) + 0.1
    projection = p.computeProjectionMatrixFOV(fov, 1.0, VIEW_DISTANCE - depth,
                                              VIEW_DISTANCE + depth)
    _, _, _, _, seg = p.getCameraImage(
        pixels, pixels, view, projection, renderer=p.ER_TINY_RENDERER, shadow=0,
        physicsClientId=client)
    seg = np.asarray(seg).reshape(pixels, pixels)
    return Silhouette(mask=seg == body, pixel=2 * half / pixels, origin=centre[:2].copy())


def silhouette_of(draw, orientation, pixels: int = SILHOUETTE_PIXELS) -> tuple[Silhouette,
                                                                             np.ndarray]:
    """The top-down silhouette of ``draw`` (an ObjectDraw) at ``orientation`` (quaternion),
    loaded alone in a physics-only client, and the world (x, y) of its box centre there."""
    from retinakit.sim.objects import body_aabb, load_object, remove_object

    global _SILHOUETTE_CLIENT
    if _SILHOUETTE_CLIENT is None or not p.isConnected(_SILHOUETTE_CLIENT):
        _SILHOUETTE_CLIENT = p.connect(p.DIRECT)
    client = _SILHOUETTE_CLIENT
    body = load_object(draw, client)
    try:
        with quiet_output():
            p.resetBasePositionAndOrientation(body, [0, 0, 1], orientation,
                                              physicsClientId=client)
            silhouette = render_silhouette(body, client, pixels)
        lo, hi = body_aabb(body, client)
        return silhouette, ((lo + hi) / 2)[:2]
    finally:
        remove_object(body, client)


def centre_offsets(draw, orientation, pixels: int = SILHOUETTE_PIXELS) -> dict[str, np.ndarray]:
    """Each convention's world (x, y) offset from the box centre, for ``draw`` at
    ``orientation`` (the offset moves with the object: compute it once per placement)."""
    if draw.kind in SYMMETRIC_KINDS:
        return {name: np.zeros(2) for name in LABEL_CENTRES}
    silhouette, box = silhouette_of(draw, orientation, pixels)
    offsets = {"box": np.zeros(2)}
    if not silhouette.mask.any():  # nothing drawn (random_urdfs/168's vertices are NaN)
        return {name: np.zeros(2) for name in LABEL_CENTRES}
    for name, rc in mask_centres(silhouette.mask).items():
        offsets[name] = silhouette.world(rc) - box
    return offsets


def centre_offset(draw, orientation, convention: str) -> np.ndarray:
    """World (x, y) offset of ``convention``'s centre from the box centre (zero for ``box``)."""
    if convention == "box" or draw.kind in SYMMETRIC_KINDS:
        return np.zeros(2)
    return centre_offsets(draw, orientation)[convention]
