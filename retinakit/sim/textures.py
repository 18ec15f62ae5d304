"""Table textures: the shipped set (``datasets/textures/``) and the procedures that made it.

The set is generated once by :func:`write_texture_set` (``scripts/make_textures.py``) from
fixed seeds and shipped as PNGs with ``textures.json`` (name, family, split, seed). The
``train`` split is what ``collect --randomise table`` draws from (with the default wood and
random flat colours); the ``test`` split, including a whole family never trained on
(terrazzo), is for measuring how a locator does on tables it has never seen
(``evaluate --table test``).

PyBullet's EGL renderer applies ``changeVisualShape(textureUniqueId=...)`` with the wrong
texture (its internal texture ids differ from the public ones; bullet3 discussion #3419), so a
texture is not swapped onto the table: each one is a thin *cloth* mesh lying on the table top,
whose OBJ/MTL names the PNG, and the scene shows one cloth at a time (:func:`cloth_mesh`).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

#: The shipped textures.
TEXTURE_DIR = Path(__file__).resolve().parents[2] / "datasets" / "textures"
CARD = "textures.json"
SIZE = 256
#: Families and seeds: (family, seed, split). Terrazzo appears only in the test split.
RECIPE = [
    *[(family, seed, "train") for family in ("wood", "checker", "stripes", "noise", "marble",
                                             "tiles", "plaid", "dots") for seed in (1, 2)],
    *[(family, 3, "test") for family in ("wood", "checker", "stripes", "noise", "marble",
                                         "tiles")],
    ("terrazzo", 1, "test"), ("terrazzo", 2, "test"),
]


def _palette(rng: np.random.Generator, k: int) -> np.ndarray:
    """k RGB colours (0-255) of random hue, saturation and value."""
    hsv = np.stack([rng.uniform(0, 180, k), rng.uniform(0, 255, k), rng.uniform(40, 255, k)], 1)
    return cv2.cvtColor(hsv.astype(np.uint8)[None], cv2.COLOR_HSV2RGB)[0].astype(np.float64)


def _smooth_noise(rng: np.random.Generator, cells: int, size: int) -> np.ndarray:
    """Value noise in [0, 1]: a random grid upsampled smoothly."""
    grid = rng.random((cells, cells)).astype(np.float32)
    return cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _fractal(rng: np.random.Generator, size: int) -> np.ndarray:
    out = sum(_smooth_noise(rng, c, size) / (i + 1) for i, c in enumerate((4, 8, 16, 32)))
    return (out - out.min()) / (np.ptp(out) + 1e-9)


def _blend(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a[None, None] * (1 - t[..., None]) + b[None, None] * t[..., None]


def _scatter(rng: np.random.Generator, c: np.ndarray, size: int) -> np.ndarray:
    """Flat shapes the size of a target object (radius 1-14 texture pixels: 0.5-8 cm on the
    table) of any colour, strewn over a flat ground or over another generated texture, so a
    locator learns that a blob of the object's size is not yet the object (which stands up,
    shaded, with a shadow)."""
    if rng.random() < 0.5:
        img = np.broadcast_to(c[0], (size, size, 3)).copy()
    else:
        ground = SCATTER_GROUNDS[int(rng.integers(len(SCATTER_GROUNDS)))]
        img = make_texture(ground, int(rng.integers(2**31)), size).astype(np.float64)
    for _ in range(int(rng.integers(20, 300))):
        centre = rng.uniform(0, size, 2)
        radius = float(np.exp(rng.uniform(0, np.log(14))))
        colour = (c[1 + int(rng.integers(3))] if rng.random() < 0.5 else _palette(rng, 1)[0])
        shape = int(rng.integers(3))
        if shape == 0:  # an ellipse
            axes = (max(1, round(radius)), max(1, round(radius * rng.uniform(0.3, 1))))
            cv2.ellipse(img, (round(centre[0]), round(centre[1])), axes,
                        float(rng.uniform(0, 180)), 0, 360, colour.tolist(), -1)
            continue
        if shape == 1:  # a rotated rectangle
            sides = (2 * radius, 2 * radius * float(rng.uniform(0.2, 1)))
            box = ((float(centre[0]), float(centre[1])), sides, float(rng.uniform(0, 180)))
            corners = cv2.boxPoints(box)
        else:  # a polygon of 3-7 corners
            k = int(rng.integers(3, 8))
            angles = np.sort(rng.uniform(0, 2 * np.pi, k))
            reach = radius * rng.uniform(0.4, 1, k)
            corners = centre + np.stack([np.cos(angles) * reach, np.sin(angles) * reach], 1)
        cv2.fillPoly(img, [np.round(corners).astype(np.int32)], colour.tolist())
    return img


def make_texture(family: str, seed: int, size: int = SIZE) -> np.ndarray:
    """One procedural texture, uint8 (size, size, 3) RGB; same (family, seed), same pixels."""
    digest = hashlib.sha256(family.encode()).digest()
    rng = np.random.default_rng([seed, int.from_bytes(digest[:4], "little")])
    y, x = np.mgrid[0:size, 0:size].astype(np.float64) / size
    c = _palette(rng, 4)
    if family == "wood":
        c = _palette(rng, 2) * np.array([1.0, 0.8, 0.6])  # warm bias
        centre = rng.uniform(-1, 2, size=2)
        rings = np.hypot((x - centre[0]) * 0.3, y - centre[1]) * rng.uniform(8, 20)
        t = (np.sin(2 * np.pi * (rings + 0.6 * _fractal(rng, size))) + 1) / 2
        img = _blend(c[0], c[1], t ** 2)
    elif family == "checker":
        n = int(rng.integers(3, 12))
        t = ((np.floor(x * n) + np.floor(y * n)) % 2).astype(np.float64)
        img = _blend(c[0], c[1], t)
    elif family == "stripes":
        angle = rng.uniform(0, np.pi)
        s = (x * np.cos(angle) + y * np.sin(angle)) * rng.uniform(4, 16)
        img = np.where((np.floor(s * 3) % 3 == 0)[..., None], c[0], np.where(
            (np.floor(s * 3) % 3 == 1)[..., None], c[1], c[2]))
    elif family == "noise":
        img = _blend(c[0], c[1], _fractal(rng, size))
    elif family == "marble":
        turb = _fractal(rng, size)
        t = (np.sin(2 * np.pi * (x * rng.uniform(2, 6) + 4 * turb)) + 1) / 2
        img = _blend(c[0], c[1], t ** 3)
    elif family == "tiles":
        n = int(rng.integers(3, 9))
        jitter = rng.uniform(-30, 30, (n, n, 1))
        ix, iy = np.floor(x * n).astype(int), np.floor(y * n).astype(int)
        img = c[0][None, None] + jitter[iy, ix]
        grout = (np.minimum((x * n) % 1, (y * n) % 1) < 0.06)[..., None]
        img = np.where(grout, c[1], img)
    elif family == "plaid":
        a = (np.sin(2 * np.pi * x * rng.uniform(3, 8)) > 0.3).astype(float)
        b = (np.sin(2 * np.pi * y * rng.uniform(3, 8)) > 0.3).astype(float)
        img = _blend(c[0], c[1], 0.5 * a) * (1 - 0.5 * b[..., None]) + c[2] * 0.5 * b[..., None]
    elif family == "dots":
        n = rng.uniform(5, 12)
        d = np.hypot((x * n) % 1 - 0.5, (y * n) % 1 - 0.5)
        img = _blend(c[0], c[1], (d < rng.uniform(0.15, 0.35)).astype(float))
    elif family == "cells":  # Voronoi cells, each a flat palette colour (crazy paving, mosaic)
        k = int(rng.integers(8, 40))
        points = rng.random((k, 2))
        nearest = np.argmin((x[..., None] - points[:, 0]) ** 2 + (y[..., None] - points[:, 1]) ** 2,
                            axis=-1)
        colours = c[rng.integers(4, size=k)] + rng.uniform(-25, 25, (k, 1))
        img = colours[nearest]
    elif family == "lines":  # random strokes over a ground (scratches, cables, a busy desk)
        img = np.broadcast_to(c[0], (size, size, 3)).copy()
        for _ in range(int(rng.integers(10, 60))):
            a, b = rng.integers(size, size=2), rng.integers(size, size=2)
            cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])),
                     c[1 + int(rng.integers(3))].tolist(), int(rng.integers(1, 8)))
    elif family == "scatter":  # object-sized shapes strewn over a ground (litter, a busy desk)
        img = _scatter(rng, c, size)
    elif family == "terrazzo":
        img = np.broadcast_to(c[0], (size, size, 3)).copy()
        for _ in range(int(rng.integers(150, 300))):
            centre = (int(rng.integers(size)), int(rng.integers(size)))
            axes = (int(rng.integers(1, 6)), int(rng.integers(1, 6)))
            colour = c[1 + int(rng.integers(3))].tolist()
            cv2.ellipse(img, centre, axes, float(rng.uniform(0, 180)), 0, 360, colour, -1)
    else:
        raise ValueError(f"unknown texture family {family!r}")
    grain = rng.normal(0, 4, (size, size, 1))  # a little sensor-like grain on every texture
    return np.clip(img + grain, 0, 255).astype(np.uint8)


def write_texture_set(folder: str | os.PathLike = TEXTURE_DIR) -> Path:
    """Generate the shipped set into ``folder`` (PNGs + textures.json); returns the card."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for family, seed, split in RECIPE:
        name = f"{family}-{seed}"
        image = make_texture(family, seed)
        cv2.imwrite(str(folder / f"{name}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        entries.append({"name": name, "family": family, "seed": seed, "split": split,
                        "file": f"{name}.png"})
    card = folder / CARD
    card.write_text(json.dumps({"size": SIZE, "textures": entries}, indent=2) + "\n")
    return card


#: Families a ``procedural`` table is generated from: the training families (terrazzo, the
#: test-only family, never).
PROCEDURAL_FAMILIES = ("wood", "checker", "stripes", "noise", "marble", "tiles", "plaid", "dots")
#: Families a ``textured`` table is generated from: the training families and two more generic
#: ones (Voronoi cells, random strokes); terrazzo, the test-only family, still never.
TEXTURED_FAMILIES = (*PROCEDURAL_FAMILIES, "cells", "lines")
#: What the shapes of a ``scatter`` texture lie on, besides a flat colour.
SCATTER_GROUNDS = TEXTURED_FAMILIES
#: Families a ``cluttered`` table is generated from: half its tables are ``scatter`` (shapes of
#: an object's size over a flat colour or a textured ground), half a ``textured`` table.
CLUTTERED_FAMILIES = (*TEXTURED_FAMILIES, "scatter")
#: Seeds of generated tables start here, above every shipped texture's seed (1-3), so no
#: generated table is a test texture.
PROCEDURAL_SEED0 = 1000


def procedural_texture(family: str, seed: int) -> Path:
    """The PNG of ``make_texture(family, seed)`` in the temp directory: a table texture
    generated for one episode (written once, atomically: parallel workers may race)."""
    folder = Path(tempfile.gettempdir()) / "retinakit-textures"
    folder.mkdir(exist_ok=True)
    path = folder / f"{family}-{seed}.png"
    if not path.exists():
        scratch = path.with_name(f"{path.stem}.{os.getpid()}.tmp.png")
        cv2.imwrite(str(scratch), cv2.cvtColor(make_texture(family, seed), cv2.COLOR_RGB2BGR))
        os.replace(scratch, path)
    return path


def is_procedural(path: str | os.PathLike) -> bool:
    """Whether a texture path is a generated one (:func:`procedural_texture`)."""
    return Path(path).parent.name == "retinakit-textures"


def texture_names(split: str) -> list[str]:
    """Names of the shipped textures in ``split`` ("train", "test" or "all"), in card order."""
    entries = json.loads((TEXTURE_DIR / CARD).read_text())["textures"]
    return [e["name"] for e in entries if split == "all" or e["split"] == split]


def texture_file(name: str) -> Path | None:
    """The PNG of a shipped texture name, or of a path to an image file; None if neither."""
    shipped = TEXTURE_DIR / f"{name}.png"
    if shipped.is_file():
        return shipped
    path = Path(name).expanduser()
    if path.suffix.lower() in (".png", ".jpg", ".jpeg") and path.is_file():
        return path.resolve()
    return None


#: The table top (world, m): x0, x1, y0, y1 (see scene.py).
TABLE_TOP_XY = (-0.05, 0.95, -0.75, 0.75)


def cloth_mesh(texture: Path | None) -> Path:
    """An OBJ quad covering the table top whose material shows ``texture`` (None: plain
    white, for flat colours). Written once into the temp directory, atomically (parallel
    workers may race); the texture is copied beside it (PyBullet's MTL reader takes only
    paths relative to the MTL file)."""
    x0, x1, y0, y1 = TABLE_TOP_XY
    data = b"" if texture is None else Path(texture).read_bytes()
    digest = hashlib.sha256(data).hexdigest()[:12]
    folder = Path(tempfile.gettempdir()) / "retinakit-cloths"
    folder.mkdir(exist_ok=True)
    obj = folder / f"cloth-{digest}.obj"
    if obj.exists():
        return obj
    suffix = Path(texture).suffix.lower() if texture is not None else ""
    tex = f"map_Kd cloth-{digest}{suffix}\n" if texture is not None else ""
    mtl = f"newmtl cloth\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n{tex}"
    # The texture's rows run along world x (image up), its columns along world y.
    text = (f"mtllib cloth-{digest}.mtl\n"
            f"v {x0} {y0} 0\nv {x1} {y0} 0\nv {x1} {y1} 0\nv {x0} {y1} 0\n"
            "vt 0 0\nvt 0 1\nvt 1 1\nvt 1 0\nvn 0 0 1\nusemtl cloth\n"
            "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    files = [(folder / f"cloth-{digest}.mtl", mtl.encode()), (obj, text.encode())]
    if texture is not None:
        files.insert(0, (folder / f"cloth-{digest}{suffix}", data))
    for path, content in files:  # the OBJ last: once it exists, all of it does
        scratch = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        scratch.write_bytes(content)
        os.replace(scratch, path)
    return obj
