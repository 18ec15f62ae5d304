"""Domain randomisation: how each episode's scene looks (Tobin et al., 2017).

``HandEyeConfig.randomise`` names the factors drawn per episode (:data:`FACTORS`):

- ``objects``: the target's shape is drawn from a set: ``object`` when it names one, else the
  ``train`` pool (primitives + random-train; see ``objects.py``);
- ``colours``: each object gets a colour of any hue, saturation and value, or (one time in
  four) keeps its own colours or texture;
- ``table``: the table top is drawn from ``table`` when it names a set, else from ``train``:
  the default wood, a shipped training texture, or a flat colour of any hue, one third each
  (``procedural``: a texture generated for the episode, from a training family and a fresh
  seed, instead of the 16 shipped ones: Tobin et al. drew a new texture for every scene;
  ``textured``: such a generated texture every episode, from the training families and two
  more, for a locator that must find objects on busy tables; ``cluttered``: half of those,
  half flat shapes of an object's size strewn over the table, so that a blob of the right
  size is not enough to be taken for the target);
- ``light``: the light's direction (anywhere above the table) and its intensity, or (one time
  in four) PyBullet's default light. The EGL renderer takes only the direction (it ignores
  light colour and coefficients), so the intensity is applied as the camera's exposure: the
  image is scaled by a gain of 0.6-1.4;
- ``camera``: the camera's height above the table jitters by up to ±2 cm.

A :class:`Look` is everything drawn for one episode; :func:`draw_look` draws it from a
generator the environment derives from the episode's seed, so the same seed gives the same
look (workers, resume). Without factors (and a plain ``table``) nothing is drawn and the scene
is the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from retinakit.errors import ConfigError
from retinakit.sim.textures import (
    PROCEDURAL_FAMILIES,
    PROCEDURAL_SEED0,
    TEXTURED_FAMILIES,
    procedural_texture,
    texture_file,
    texture_names,
)

FACTORS = ("objects", "colours", "table", "light", "camera")
#: Table specs that are sets (drawn per episode).
TABLE_SETS = {
    "train": "the default wood, the shipped training textures, or a flat colour (a third each)",
    "test": "the shipped test textures (never trained on; one family seen in no training set)",
    "procedural": "the default wood (a quarter), a flat colour (a quarter), or a texture generated "
                  "for the episode from a training family and a fresh seed (half)",
    "textured": "a texture generated for every episode from a training family or two more "
                "(cells, lines) and a fresh seed",
    "cluttered": "a generated texture every episode: half of them shapes of an object's size "
                 "strewn over a flat colour or a textured ground (scatter), half as textured",
}
#: Probability that a colour draw keeps the object's own colours, and that a light draw keeps
#: the default light (so the paper's scene stays well represented).
OWN_COLOUR_P = 0.25
DEFAULT_LIGHT_P = 0.25
#: Exposure gain range (light intensity) and camera height jitter (m).
EXPOSURE = (0.6, 1.4)
CAMERA_JITTER = 0.02
#: Lowest light elevation above the table, degrees.
LIGHT_MIN_ELEVATION = 20.0


@dataclass(frozen=True)
class TableLook:
    """The table top: "default" (pybullet_data's wood), "texture" (``texture``: a PNG) or
    "colour" (``colour``: RGB 0-1)."""

    kind: str = "default"
    texture: str = ""
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @property
    def label(self) -> str:
        if self.kind == "texture":
            return self.texture.rsplit("/", 1)[-1].removesuffix(".png")
        if self.kind == "colour":
            return "colour " + ",".join(f"{c:.2f}" for c in self.colour)
        return "default"


@dataclass(frozen=True)
class Look:
    """What one episode's scene looks like beyond its objects' shapes."""

    #: Per object (target first): an RGB colour, or None for the configured/own colour.
    colours: tuple[tuple[float, float, float] | None, ...] = ()
    table: TableLook = TableLook()
    #: Direction towards the light (world), or None for PyBullet's default.
    light_direction: tuple[float, float, float] | None = None
    #: Gain applied to the rendered image (1: none).
    exposure: float = 1.0
    #: Added to the camera's height above the table, metres.
    camera_offset: float = 0.0


def parse_colour(text: str) -> tuple[float, float, float]:
    """"R,G,B" in 0-1 (or 0-255 when any value exceeds 1) -> RGB tuple in 0-1."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or any(v < 0 for v in values):
        raise ConfigError(f"colour: expected R,G,B (0-1 or 0-255), found {text!r}")
    if any(v > 1 for v in values):
        if any(v > 255 for v in values):
            raise ConfigError(f"colour: expected R,G,B (0-1 or 0-255), found {text!r}")
        values = [v / 255 for v in values]
    return (values[0], values[1], values[2])


def parse_table(spec: str) -> TableLook | str:
    """A fixed :class:`TableLook`, or the name of a table set; ConfigError for anything else.

    ``default``; ``train`` / ``test`` (sets); a shipped texture name (``wood-1``) or an image
    path; ``R,G,B`` (a flat colour).
    """
    if spec == "default":
        return TableLook()
    if spec in TABLE_SETS:
        return spec
    file = texture_file(spec)
    if file is not None:
        return TableLook("texture", str(file))
    if "," in spec:
        return TableLook("colour", colour=parse_colour(spec))
    raise ConfigError(
        f"table: expected default, {', '.join(TABLE_SETS)}, a texture name "
        f"({', '.join(texture_names('all')[:3])}, ...), an image file or R,G,B; found {spec!r}"
    )


def random_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """Any hue and saturation, value 0.1-1 (OpenCV HSV -> RGB 0-1)."""
    hsv = np.array([[[rng.uniform(0, 180), rng.uniform(0, 255), rng.uniform(25, 255)]]])
    rgb = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0] / 255.0
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


def generated_table(families: tuple[str, ...], rng: np.random.Generator) -> TableLook:
    """A texture generated for one episode: a family drawn from ``families``, a fresh seed
    (above every shipped texture's)."""
    family = families[int(rng.integers(len(families)))]
    seed = PROCEDURAL_SEED0 + int(rng.integers(2**31 - PROCEDURAL_SEED0))
    return TableLook("texture", str(procedural_texture(family, seed)))


def draw_table(spec: str, rng: np.random.Generator) -> TableLook:
    """One table top from a table set (or the fixed one a spec names)."""
    table = parse_table(spec)
    if isinstance(table, TableLook):
        return table
    if table == "test":
        names = texture_names("test")
        return TableLook("texture", str(texture_file(names[int(rng.integers(len(names)))])))
    if table == "procedural":
        choice = int(rng.integers(4))
        if choice == 0:
            return TableLook()
        if choice == 1:
            return TableLook("colour", colour=random_colour(rng))
        return generated_table(PROCEDURAL_FAMILIES, rng)
    if table == "textured":
        return generated_table(TEXTURED_FAMILIES, rng)
    if table == "cluttered":
        return generated_table(("scatter",) if rng.random() < 0.5 else TEXTURED_FAMILIES, rng)
    choice = int(rng.integers(3))
    if choice == 0:
        return TableLook()
    if choice == 1:
        names = texture_names("train")
        return TableLook("texture", str(texture_file(names[int(rng.integers(len(names)))])))
    return TableLook("colour", colour=random_colour(rng))


def light_direction(rng: np.random.Generator) -> tuple[float, float, float]:
    """A unit vector towards a light anywhere above the table (elevation >= 20 degrees)."""
    azimuth = rng.uniform(0, 2 * np.pi)
    elevation = np.radians(rng.uniform(LIGHT_MIN_ELEVATION, 90.0))
    return (float(np.cos(elevation) * np.cos(azimuth)),
            float(np.cos(elevation) * np.sin(azimuth)), float(np.sin(elevation)))


def draw_look(factors: tuple[str, ...], table: str, n_objects: int,
              rng: np.random.Generator) -> Look:
    """The look of one episode: each factor in ``factors`` drawn from ``rng`` in a fixed order
    (so adding a factor never changes how the others are drawn for a given seed)."""
    streams = rng.spawn(4)
    colours: tuple[tuple[float, float, float] | None, ...] = (None,) * n_objects
    if "colours" in factors:
        colours = tuple(None if streams[0].random() < OWN_COLOUR_P else random_colour(streams[0])
                        for _ in range(n_objects))
    table_spec = "train" if ("table" in factors and table == "default") else table
    look_table = draw_table(table_spec, streams[1])
    direction, exposure = None, 1.0
    if "light" in factors and streams[2].random() >= DEFAULT_LIGHT_P:
        direction = light_direction(streams[2])
        exposure = float(streams[2].uniform(*EXPOSURE))
    offset = float(streams[3].uniform(-CAMERA_JITTER, CAMERA_JITTER)) if "camera" in factors \
        else 0.0
    return Look(colours, look_table, direction, exposure, offset)
