"""Objects as data: what ``--object`` may name, and how one object is drawn and loaded.

An *object spec* is a string (``HandEyeConfig.object``, ``collect --object``, ``evaluate
--object``):

- a built-in name: ``cube`` (the paper's 5 cm blue cube), ``duck``, ``teddy``;
- a file: a URDF, or an OBJ/STL mesh (scaled by ``object_scale``), as a path or relative to
  pybullet_data (``sphere_small.urdf``, ``random_urdfs/017/017.urdf``);
- a named **set**, drawn from per episode (see :data:`SETS`): ``primitives`` (boxes,
  cylinders, spheres and capsules of 2-12 cm, random proportions, made procedurally),
  ``random-train`` / ``random-test`` (pybullet_data's 1000 ``random_urdfs``, split once by
  index: :func:`random_urdf_split`), ``random`` (all 1000), ``mesh-objects`` (duck, teddy:
  test-only, never trained on), ``train`` (primitives + random-train: the pool the
  any-object locator is trained on), and the awkward shapes (issue #58: objects whose box
  centre is not their middle): ``awkward-train`` (procedural L-shapes ``ell``, T-shapes
  ``tee``, bodies with a long arm ``arm``) and ``awkward-test`` (never trained on: procedural
  mugs ``handle`` and U-shapes ``ushape``, and pybullet_data's mug, :data:`AWKWARD_TEST_FILES`),
  each family also a set of its own;
- a comma list of any of these (``primitives,cube``): each episode draws one entry uniformly,
  then a member of it.

:func:`parse_objects` turns a spec into an :class:`ObjectSource`; ``source.draw(rng)`` gives
an :class:`ObjectDraw` (one concrete object), which :func:`load_object` creates in a PyBullet
client. Members of sets are scaled into :data:`SET_EXTENT` (pybullet_data's models span ~100x
in size); a single object larger than :data:`MAX_EXTENT` is refused in one line naming the file
(it would not fit the camera's view).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet_data

from retinakit.config import round_up
from retinakit.errors import ConfigError
from retinakit.sim._bullet import p, quiet_output

#: Half the side of the paper's cube, metres.
CUBE_HALF = 0.025
#: The paper's blue.
BLUE = (0.0, 0.0, 1.0)
#: pybullet_data models by built-in name.
BUILTIN_FILES = {"duck": "duck_vhacd.urdf", "teddy": "teddy_vhacd.urdf"}
#: Roll applied at spawn so models whose meshes are y-up stand upright.
UPRIGHT = {"duck_vhacd.urdf": np.pi / 2, "teddy_vhacd.urdf": np.pi / 2}
N_RANDOM_URDFS = 1000
#: Every 5th random_urdf (index % 5 == 0) is held out for testing: 800 train, 200 test.
RANDOM_TEST_EVERY = 5
#: Largest extent (m) of an object that fits the view (~0.6 x 1.0 m at the table, the clamp
#: keeps the centre within 0.26 x 0.40 m of the view centre).
MAX_EXTENT = 0.30
#: Fewest pixels an object file may span in the camera image, at the camera's height above the
#: table (a smaller one is refused: no locator can find it, and its label is noise).
MIN_PIXELS = 3.0
#: Members of sets are scaled so their largest extent lies in this range (m).
SET_EXTENT = (0.02, 0.15)
#: Primitive sizes (m): every dimension of a primitive lies in this range.
PRIMITIVE_SIZE = (0.02, 0.12)
PRIMITIVE_SHAPES = ("box", "cylinder", "sphere", "capsule")
MESH_SUFFIXES = (".obj", ".stl")
#: Procedural shapes made of parts (boxes, cylinders), by family: those a locator may train on,
#: and those held back for testing (a fix must generalise to them, not fit them).
AWKWARD_TRAIN = ("ell", "tee", "arm")
AWKWARD_TEST = ("handle", "ushape")
#: pybullet_data models of awkward shape held back for testing (never trained on): a mug (a
#: body with a handle). No pybullet_data model with a handle is in any training set.
AWKWARD_TEST_FILES = ("objects/mug.urdf",)

#: The named sets: name -> what it holds.
SETS = {
    "primitives": "procedural boxes, cylinders, spheres and capsules, 2-12 cm, random "
                  "proportions",
    "random-train": f"pybullet_data random_urdfs, the {N_RANDOM_URDFS * 4 // 5} with "
                    f"index % {RANDOM_TEST_EVERY} != 0",
    "random-test": f"pybullet_data random_urdfs, the {N_RANDOM_URDFS // 5} with "
                   f"index % {RANDOM_TEST_EVERY} == 0 (never trained on)",
    "random": f"all {N_RANDOM_URDFS} pybullet_data random_urdfs",
    "mesh-objects": "duck and teddy (test only, never trained on)",
    "train": "primitives + random-train (the any-object locator's training pool)",
    "awkward-train": "procedural L-shapes (ell), T-shapes (tee) and bodies with a long arm "
                     "(arm), 2-19 cm",
    "awkward-test": "procedural mugs (handle), U-shapes (ushape) and pybullet_data's "
                    f"{', '.join(AWKWARD_TEST_FILES)} (test only, never trained on)",
    "ell": "procedural L-shapes: two bars of one thickness meeting at a corner",
    "tee": "procedural T-shapes: a bar and a stem from its middle",
    "arm": "procedural bodies with a long arm: a flat cylinder with a thin bar out of its side",
    "handle": "procedural mugs: a cylinder with a handle (test only, never trained on)",
    "ushape": "procedural U-shapes: a bar with two prongs (test only, never trained on)",
}
BUILTINS = ("cube", "duck", "teddy")


def random_urdf_split(split: str) -> list[int]:
    """Indices of pybullet_data's random_urdfs in ``split``: "train", "test" or "all".

    Split once, by index (index % 5 == 0 is test), so the two never overlap and the rule is
    readable in every artifact that records it.
    """
    indices = range(N_RANDOM_URDFS)
    if split == "all":
        return list(indices)
    if split == "test":
        return [i for i in indices if i % RANDOM_TEST_EVERY == 0]
    if split == "train":
        return [i for i in indices if i % RANDOM_TEST_EVERY != 0]
    raise ValueError(f"split: expected train, test or all, found {split!r}")


def random_urdf(index: int) -> str:
    """The pybullet_data-relative path of random_urdf ``index``."""
    return f"random_urdfs/{index:03d}/{index:03d}.urdf"


@dataclass(frozen=True)
class ObjectDraw:
    """One concrete object, as drawn for an episode (enough to create it again exactly)."""

    #: What it is, for labels and tables: "cube", "duck", a file, or "box 0.050x0.031x0.080".
    name: str
    #: "cube", "urdf", "mesh", "primitive" or "compound" (procedural, made of parts).
    kind: str
    #: The file (urdf, mesh), resolved.
    path: str = ""
    #: Uniform scale of the file's model.
    scale: float = 1.0
    #: Primitive: "box", "cylinder", "sphere" or "capsule"; dims (m): box (x, y, z) sides,
    #: cylinder/capsule (diameter, length), sphere (diameter,).
    shape: str = ""
    dims: tuple[float, ...] = ()
    #: Roll at spawn (rad): models with y-up meshes, primitives lying on their side.
    roll: float = 0.0
    #: Colour used when no colour is configured or drawn; None keeps the model's own.
    default_colour: tuple[float, float, float] | None = None
    #: A member of a set: scaled into SET_EXTENT rather than refused when out of it.
    fit_to_set: bool = False
    #: kind "compound": its parts, each (shape, dims, (x, y, z) offset in the body frame, m),
    #: shape "box" (dims: x, y, z sides) or "cylinder" (dims: diameter, length along z).
    parts: tuple[tuple[str, tuple[float, ...], tuple[float, float, float]], ...] = ()
    #: The shape family it belongs to, for per-family reports; "": derived (:attr:`family_name`).
    family: str = ""

    @property
    def family_name(self) -> str:
        """The shape family: the cube, a primitive's shape, a compound's family, the random_urdfs
        split it was drawn from, or a file's name without its suffix (duck, teddy, mug)."""
        if self.family:
            return self.family
        if self.kind == "primitive":
            return self.shape
        return self.kind if self.kind == "cube" else Path(self.name).stem


def resolve_file(spec: str) -> Path | None:
    """The file a spec names: a path as given, else relative to pybullet_data; None if neither
    exists."""
    path = Path(spec).expanduser()
    if path.is_file():
        return path.resolve()
    data = Path(pybullet_data.getDataPath()) / spec
    return data if data.is_file() else None


class ObjectSource:
    """What a spec draws from: its entries, each a fixed :class:`ObjectDraw` or the name of a
    set. ``draw(rng)`` -> :class:`ObjectDraw`; ``is_set``: draws may differ between episodes;
    ``fixed``: the single objects it names (files are checked by :func:`check_objects`)."""

    def __init__(self, spec: str, entries: list[ObjectDraw | str]) -> None:
        self.spec = spec
        self.entries = entries

    @property
    def is_set(self) -> bool:
        return len(self.entries) > 1 or isinstance(self.entries[0], str)

    @property
    def fixed(self) -> list[ObjectDraw]:
        return [e for e in self.entries if isinstance(e, ObjectDraw)]

    def draw(self, rng: np.random.Generator) -> ObjectDraw:
        """One object: an entry drawn uniformly (comma lists), then a member of it (sets).
        A single fixed object draws nothing from ``rng``."""
        entry = self.entries[0]
        if len(self.entries) > 1:
            entry = self.entries[int(rng.integers(len(self.entries)))]
        return entry if isinstance(entry, ObjectDraw) else draw_from_set(entry, rng)


def _fixed(name: str, scale: float) -> ObjectDraw:
    if name == "cube":
        return ObjectDraw("cube", "cube", default_colour=BLUE)
    if name in BUILTIN_FILES:
        file = BUILTIN_FILES[name]
        return ObjectDraw(name, "urdf", str(resolve_file(file)), scale, roll=UPRIGHT.get(file, 0.0))
    path = resolve_file(name)
    if path is None:
        raise ConfigError(
            f"object {name!r}: no such file (as a path or in pybullet_data), and not a built-in "
            f"name ({', '.join(BUILTINS)}) or a set ({', '.join(SETS)})"
        )
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        return ObjectDraw(name, "urdf", str(path), scale, roll=UPRIGHT.get(path.name, 0.0))
    if suffix in MESH_SUFFIXES:
        return ObjectDraw(name, "mesh", str(path), scale)
    raise ConfigError(f"object {name!r}: expected a .urdf, .obj or .stl file, found {suffix!r}")


def parse_objects(spec: str, scale: float = 1.0) -> ObjectSource:
    """The :class:`ObjectSource` of a spec (see the module docstring); ConfigError (one line)
    for a name that is not a built-in, a set or an existing file."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"object: expected a name, a file or a set, found {spec!r}")
    if not scale > 0:
        raise ConfigError(f"object_scale: expected > 0, found {scale!r}")
    entries: list[ObjectDraw | str] = []
    for part in (s.strip() for s in spec.split(",")):
        if not part:
            raise ConfigError(f"object {spec!r}: empty entry in the list")
        entries.append(part if part in SETS else _fixed(part, scale))
    return ObjectSource(spec, entries)


def set_descriptions(spec: str) -> dict[str, str]:
    """Name -> contents of every set a spec draws from (``train`` spelled out as its parts)."""
    names = [part.strip() for part in spec.split(",") if part.strip() in SETS]
    if "train" in names:
        names += ["primitives", "random-train"]
    return {name: SETS[name] for name in dict.fromkeys(names)}


def draw_from_set(name: str, rng: np.random.Generator) -> ObjectDraw:
    """One member of a named set."""
    if name == "train":
        name = "primitives" if rng.random() < 0.5 else "random-train"
    if name == "primitives":
        return draw_primitive(rng)
    if name == "mesh-objects":
        return _fixed(("duck", "teddy")[int(rng.integers(2))], 1.0)
    if name in ("awkward-train", "awkward-test"):
        members = (AWKWARD_TRAIN if name == "awkward-train"
                   else (*AWKWARD_TEST, *AWKWARD_TEST_FILES))
        name = members[int(rng.integers(len(members)))]
        if name in AWKWARD_TEST_FILES:
            return ObjectDraw(name, "urdf", str(resolve_file(name)), fit_to_set=True,
                              family=Path(name).stem)
    if name in COMPOUND_FAMILIES:
        return draw_compound(name, rng)
    split = {"random-train": "train", "random-test": "test", "random": "all"}[name]
    indices = random_urdf_split(split)
    rel = random_urdf(indices[int(rng.integers(len(indices)))])
    family = "random-test" if split == "test" else "random-train" if split == "train" else "random"
    return ObjectDraw(rel, "urdf", str(resolve_file(rel)), fit_to_set=True, family=family)


def draw_primitive(rng: np.random.Generator) -> ObjectDraw:
    """A box, cylinder, sphere or capsule with dimensions in PRIMITIVE_SIZE; elongated ones
    lie on their side half of the time. Blue unless a colour is set or drawn."""
    lo, hi = PRIMITIVE_SIZE
    shape = PRIMITIVE_SHAPES[int(rng.integers(len(PRIMITIVE_SHAPES)))]
    if shape == "box":
        dims = tuple(float(d) for d in rng.uniform(lo, hi, size=3))
    elif shape == "sphere":
        dims = (float(rng.uniform(lo, hi)),)
    elif shape == "cylinder":
        dims = (float(rng.uniform(lo, hi)), float(rng.uniform(lo, hi)))
    else:  # capsule: total length at least its diameter
        diameter = float(rng.uniform(lo, 0.6 * hi))
        dims = (diameter, float(rng.uniform(diameter, hi)))
    lying = shape in ("cylinder", "capsule") and rng.random() < 0.5
    label = "x".join(f"{d:.3f}" for d in dims)
    return ObjectDraw(f"{shape} {label}", "primitive", shape=shape, dims=dims,
                      roll=np.pi / 2 if lying else 0.0, default_colour=BLUE)


def _box(sides, at) -> tuple[str, tuple[float, ...], tuple[float, float, float]]:
    return ("box", tuple(float(v) for v in sides), tuple(float(v) for v in at))


def _compound_parts(family: str, rng: np.random.Generator) -> tuple:
    """The parts of one member of a compound family (sizes in metres, drawn from ``rng``)."""
    u = rng.uniform
    if family == "ell":  # two bars of thickness t, outer corner at the origin
        t, a, h = u(0.015, 0.035), u(0.06, 0.13), u(0.02, 0.05)
        b = u(min(max(0.05, 2 * t), a), a)
        return (_box((a, t, h), (a / 2, t / 2, 0)),
                _box((t, b - t, h), (t / 2, t + (b - t) / 2, 0)))
    if family == "tee":  # a bar along y, a stem along x from its middle
        t, a, h = u(0.015, 0.035), u(0.07, 0.14), u(0.02, 0.05)
        s, w = u(0.04, 0.10), u(0.012, max(t, 0.012))
        return (_box((t, a, h), (0, 0, 0)), _box((s, w, h), (t / 2 + s / 2, 0, 0)))
    if family == "arm":  # a flat cylinder with a thin bar out of its side, flush on top
        d, h = u(0.04, 0.09), u(0.02, 0.05)
        length, w, k = u(0.05, 0.10), u(0.008, 0.018), u(0.006, 0.015)
        k = min(k, h)
        return (("cylinder", (float(d), float(h)), (0.0, 0.0, 0.0)),
                _box((length + d / 4, w, k), (d / 4 + length / 2 + d / 8, 0, h / 2 - k / 2)))
    if family == "handle":  # a mug: a cylinder, a handle of two spokes and an upright bar
        d, h = u(0.04, 0.08), u(0.05, 0.10)
        reach, k, g = u(0.015, 0.035), u(0.005, 0.010), u(0.4, 0.8) * h
        spoke = reach + d / 4
        x_spoke = d / 4 + spoke / 2
        return (("cylinder", (float(d), float(h)), (0.0, 0.0, 0.0)),
                _box((k, k, g), (d / 2 + reach - k / 2, 0, 0)),
                _box((spoke, k, k), (x_spoke, 0, g / 2 - k / 2)),
                _box((spoke, k, k), (x_spoke, 0, -(g / 2 - k / 2))))
    if family == "ushape":  # a bar along y and two prongs along x from its ends
        t, a, h = u(0.015, 0.03), u(0.07, 0.13), u(0.02, 0.05)
        s = u(0.04, 0.10)
        return (_box((t, a, h), (0, 0, 0)),
                _box((s, t, h), (t / 2 + s / 2, a / 2 - t / 2, 0)),
                _box((s, t, h), (t / 2 + s / 2, -(a / 2 - t / 2), 0)))
    raise ValueError(f"family: expected one of {', '.join(COMPOUND_FAMILIES)}, found {family!r}")


#: The procedural families made of parts.
COMPOUND_FAMILIES = (*AWKWARD_TRAIN, *AWKWARD_TEST)


def draw_compound(family: str, rng: np.random.Generator) -> ObjectDraw:
    """A member of a compound family (``ell``, ``tee``, ``arm``, ``handle``, ``ushape``), blue
    unless a colour is set or drawn."""
    parts = _compound_parts(family, rng)
    size = "x".join(f"{d:.3f}" for d in parts[0][1])
    return ObjectDraw(f"{family} {size}", "compound", parts=parts, default_colour=BLUE,
                      family=family)


# ------------------------------------------------------------------------------- loading
def _compound_shapes(draw: ObjectDraw, client: int) -> tuple[int, int]:
    c = {"physicsClientId": client}
    types, halves, radii, lengths, frames = [], [], [], [], []
    for shape, dims, at in draw.parts:
        if shape == "box":
            types.append(p.GEOM_BOX)
            halves.append([d / 2 for d in dims])
            radii.append(0.0)
            lengths.append(0.0)
        else:
            types.append(p.GEOM_CYLINDER)
            halves.append([0.0, 0.0, 0.0])
            radii.append(dims[0] / 2)
            lengths.append(dims[1])
        frames.append(list(at))
    collision = p.createCollisionShapeArray(types, radii=radii, halfExtents=halves,
                                            lengths=lengths, collisionFramePositions=frames, **c)
    visual = p.createVisualShapeArray(types, radii=radii, halfExtents=halves, lengths=lengths,
                                      visualFramePositions=frames, **c)
    return collision, visual


def _primitive_shapes(draw: ObjectDraw, client: int) -> tuple[int, int]:
    c = {"physicsClientId": client}
    if draw.shape == "box":
        half = [d / 2 for d in draw.dims]
        return (p.createCollisionShape(p.GEOM_BOX, halfExtents=half, **c),
                p.createVisualShape(p.GEOM_BOX, halfExtents=half, **c))
    if draw.shape == "sphere":
        radius = draw.dims[0] / 2
        return (p.createCollisionShape(p.GEOM_SPHERE, radius=radius, **c),
                p.createVisualShape(p.GEOM_SPHERE, radius=radius, **c))
    radius = draw.dims[0] / 2
    if draw.shape == "cylinder":
        length = draw.dims[1]
        return (p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length, **c),
                p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=length, **c))
    # capsule: dims[1] is the total length; PyBullet's length is the cylinder part
    length = max(draw.dims[1] - draw.dims[0], 1e-4)
    return (p.createCollisionShape(p.GEOM_CAPSULE, radius=radius, height=length, **c),
            p.createVisualShape(p.GEOM_CAPSULE, radius=radius, length=length, **c))


def _create(draw: ObjectDraw, client: int, scale: float) -> int:
    c = {"physicsClientId": client}
    # Mass 0 and a fixed base: objects never move, so teleport and simulate see the same scene.
    if draw.kind == "cube":
        half = [CUBE_HALF * scale] * 3  # scale: a cube of another side (cube_sizes)
        return p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_BOX, halfExtents=half, **c),
                                 p.createVisualShape(p.GEOM_BOX, halfExtents=half,
                                                     rgbaColor=[*BLUE, 1], **c),
                                 [0, 0, -1], **c)
    if draw.kind in ("primitive", "compound"):
        shapes = _primitive_shapes if draw.kind == "primitive" else _compound_shapes
        collision, visual = shapes(draw, client)
        return p.createMultiBody(0.0, collision, visual, [0, 0, -1], **c)
    if draw.kind == "mesh":
        mesh = [scale] * 3
        visual = p.createVisualShape(p.GEOM_MESH, fileName=draw.path, meshScale=mesh, **c)
        collision = p.createCollisionShape(p.GEOM_MESH, fileName=draw.path, meshScale=mesh, **c)
        if visual < 0 or collision < 0:
            raise p.error("createVisualShape/createCollisionShape failed")
        return p.createMultiBody(0.0, collision, visual, [0, 0, -1], **c)
    return p.loadURDF(draw.path, [0, 0, -1], useFixedBase=True, globalScaling=scale, **c)


def body_aabb(body: int, client: int) -> tuple[np.ndarray, np.ndarray]:
    """World AABB (lo, hi) of every link of a body."""
    c = {"physicsClientId": client}
    boxes = [p.getAABB(body, link, **c) for link in range(-1, p.getNumJoints(body, **c))]
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


def load_object(draw: ObjectDraw, client: int) -> int:
    """Create the object in ``client`` (below the table, to be placed); returns its body id.

    Members of sets are scaled into SET_EXTENT; anything else larger than MAX_EXTENT is refused
    (ConfigError naming the file), as is a file PyBullet cannot load.
    """
    try:
        with quiet_output():  # b3Warning lines: the error says it in one line
            body = _create(draw, client, draw.scale)
    except p.error as exc:
        raise ConfigError(f"object {draw.name!r}: {draw.path or draw.name} does not load in "
                          f"PyBullet ({exc})") from None
    lo, hi = body_aabb(body, client)
    extent = float(np.max(hi - lo))
    if draw.fit_to_set:
        target = float(np.clip(extent, *SET_EXTENT))
        if abs(target - extent) > 1e-6:
            p.removeBody(body, physicsClientId=client)
            with quiet_output():  # b3Warning lines: the error says it in one line
                body = _create(draw, client, draw.scale * target / extent)
    elif extent > MAX_EXTENT:
        p.removeBody(body, physicsClientId=client)
        size = " x ".join(f"{e:.2f}" for e in hi - lo)
        raise ConfigError(
            f"object {draw.name!r}: {draw.path or draw.name} is {size} m, too large for the "
            f"camera's view (at most {MAX_EXTENT:.2f} m; pass --object-scale "
            f"{MAX_EXTENT / extent * draw.scale:.3g} or less)"
        )
    return body


#: A physics-only PyBullet client, made on first use, that :func:`own_colours` loads URDFs in.
_COLOUR_CLIENT: int | None = None


def own_colours(draw: ObjectDraw, body: int, client: int) -> list[tuple[int, list[float]]]:
    """(link, rgba) of each visual shape of a loaded object in its own colours.

    A URDF's are read from a copy loaded in a physics-only client of its own: in a scene
    rendered through the EGL plugin that also holds a cloth (a textured or coloured table top,
    textures.py), ``getVisualShapeData`` gave each pybullet_data random_urdf loaded after the
    first that first one's colour (they all name their material "blockmat"), so every object
    was painted alike.
    """
    global _COLOUR_CLIENT
    source, source_client = body, client
    if draw.kind == "urdf":
        if _COLOUR_CLIENT is None or not p.isConnected(_COLOUR_CLIENT):
            _COLOUR_CLIENT = p.connect(p.DIRECT)
        with quiet_output():
            source = p.loadURDF(draw.path, [0, 0, -1], useFixedBase=True,
                                physicsClientId=_COLOUR_CLIENT)
        source_client = _COLOUR_CLIENT
    try:
        return [(int(s[1]), [float(v) for v in s[7]])
                for s in p.getVisualShapeData(source, physicsClientId=source_client)]
    finally:
        if source_client != client:
            p.removeBody(source, physicsClientId=source_client)


def remove_object(body: int, client: int) -> None:
    """Remove a body made by :func:`load_object`."""
    p.removeBody(body, physicsClientId=client)


def pixels_across(extent: float, view: Any) -> float:
    """How many image pixels ``extent`` metres span seen from the camera's height above the
    table (pinhole model: the vertical field of view over the image height; ``view``: a
    HandEyeConfig, or anything with ``height``, ``fov_deg`` and ``camera_height``)."""
    focal_px = view.height / 2 / np.tan(np.radians(view.fov_deg) / 2)
    return float(extent * focal_px / view.camera_height)


def check_objects(spec: str, scale: float = 1.0, view: Any = None) -> ObjectSource:
    """Parse a spec and load each single file it names once, in a scratch PyBullet client, so
    a file that does not load or does not fit the view fails before any work starts; with
    ``view`` (the scene's HandEyeConfig) a file smaller than :data:`MIN_PIXELS` in its image
    fails too, naming the smallest ``scale`` that works. A ``scale`` other than 1 for a spec
    with no file in it (the cube and the sets are sized by themselves) is refused: it would do
    nothing."""
    source = parse_objects(spec, scale)
    files = [d for d in source.fixed if d.kind in ("urdf", "mesh")]
    if not files and scale != 1.0:
        raise ConfigError(f"--object-scale {scale:g}: scales URDF and mesh files only; "
                          f"{spec!r} is sized by itself (the cube is 5 cm, members of sets "
                          f"{SET_EXTENT[0] * 100:g}-{SET_EXTENT[1] * 100:g} cm)")
    if files:
        client = p.connect(p.DIRECT)
        try:
            for draw in files:
                remove_object(load_object(draw, client), client)
                if view is not None:
                    # measured at scale 1: PyBullet pads collision boxes by a few mm, which
                    # would hide how small a scaled-down object really is
                    with quiet_output():
                        body = _create(draw, client, 1.0)
                    lo, hi = body_aabb(body, client)
                    remove_object(body, client)
                    _check_visible(draw, draw.scale * float(np.max(hi - lo)), view)
        finally:
            p.disconnect(physicsClientId=client)
    return source


def _check_visible(draw: ObjectDraw, extent: float, view: Any) -> None:
    """ConfigError when ``draw`` (``extent`` m across at its scale) spans fewer than
    :data:`MIN_PIXELS` in the camera image, naming the smallest scale that reaches it."""
    px = pixels_across(extent, view)
    if px >= MIN_PIXELS:
        return
    smallest = draw.scale * MIN_PIXELS / px
    raise ConfigError(
        f"object {draw.name!r}: at --object-scale {draw.scale:g} it is {extent * 100:.2g} cm "
        f"across, {px:.2g} px in the {view.width}x{view.height} image from the camera's "
        f"{view.camera_height:g} m (at least {MIN_PIXELS:g} px: --object-scale "
        f"{round_up(smallest)} or more)")
