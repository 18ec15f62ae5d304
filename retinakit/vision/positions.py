"""Where each cortical pixel looks: its camera-image (u, v), for the spatial soft-argmax head.

A cortical pixel is a normalised sum of node splats, and each node a normalised Gaussian average
of camera pixels, so putting the camera image's own coordinates through the retina gives every
cortical pixel the (weighted) mean image position it sees: ``u`` and ``v`` images (pixel centres,
the camera's convention, ``sim/camera.py``) in, two cortical images out. A third image says which
cortical pixels any node covers (1) and which are the empty corners (0). A "downscale" cortex is
a resized image: its pixels' positions are their centres; a "crop" the frame's centre window:
those of the camera pixels it keeps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retinakit.artifacts import locate_parent
from retinakit.errors import ConfigError
from retinakit.retina.retina import Retina
from retinakit.vision.data import CorticalMeta


def pixel_positions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) of the centres of an image's pixels, each (height, width) float32 in (-1, 1)."""
    u = (np.arange(width, dtype=np.float32) + 0.5) / (width / 2) - 1
    v = (np.arange(height, dtype=np.float32) + 0.5) / (height / 2) - 1
    return np.broadcast_to(u, (height, width)), np.broadcast_to(v[:, None], (height, width))


def retina_positions(retina: Retina) -> np.ndarray:
    """(3, Hc, Wc) float32: u, v and coverage of every pixel of ``retina``'s cortical image,
    for camera images of the retina's image size."""
    width, height = retina.image_size
    u, v = pixel_positions(height, width)
    image = np.stack([u, v, np.ones_like(u)], axis=-1)[None]          # (1, H, W, 3)
    samples = np.asarray(retina.sample(image, backend="torch"))      # (1, N, 3)
    # a node's kernel weights need not sum to 1 (clipped at the image edge): divide them out
    weights = np.where(samples[..., 2:] > 0, samples[..., 2:], 1.0)
    values = np.concatenate([samples[..., :2] / weights, np.ones_like(samples[..., 2:])], -1)
    cortex = np.asarray(retina.cortical(values))[0]                  # (Hc, Wc, 3)
    covered = cortex[..., 2] > 0.5
    # the splats are normalised where covered: u, v there are averages of node positions
    out = np.zeros((3, *cortex.shape[:2]), np.float32)
    out[0][covered] = cortex[..., 0][covered]
    out[1][covered] = cortex[..., 1][covered]
    out[2] = covered
    return out


def find_data_retina(meta: CorticalMeta) -> Path | None:
    """The file of the retina a cortical artifact was converted with: where the artifact
    recorded it, or beside the artifact; None when it is in neither place (or not recorded)."""
    record = next((p for p in meta.parents if p.get("kind") == "retina"), None)
    return None if record is None else locate_parent(record, Path(meta.path).parent)


def data_retina(meta: CorticalMeta) -> Retina:
    """The retina a cortical artifact was converted with, at the cortical scale it used;
    ConfigError (one line) when its file is not where the artifact recorded it (or beside it)."""
    found = find_data_retina(meta)
    if found is None:
        record = next((p for p in meta.parents if p.get("kind") == "retina"), None)
        name = "not recorded" if record is None else record.get("path", "?")
        raise ConfigError(
            f"{meta.path}: the retina it was converted with ({name}) is not available; a "
            "spatial network needs it to know where each cortical pixel looks"
        )
    retina = Retina.load(found)
    scale = meta.cortical_scale or meta.config.get("scale")
    return retina.with_cortical_scale(float(scale)) if scale else retina


def cortical_positions(meta: CorticalMeta) -> np.ndarray:
    """(3, Hc, Wc) float32 u, v, coverage of every pixel of the data's cortical images."""
    if meta.transform == "downscale":
        u, v = pixel_positions(meta.height, meta.width)
        return np.stack([u, v, np.ones_like(u)]).astype(np.float32)
    if meta.transform == "crop":  # the frame's centre window (convert.plain_frames' offset)
        u, v = pixel_positions(meta.image_height, meta.image_width)
        y0, x0 = (meta.image_height - meta.height) // 2, (meta.image_width - meta.width) // 2
        window = (slice(y0, y0 + meta.height), slice(x0, x0 + meta.width))
        return np.stack([u[window], v[window], np.ones((meta.height, meta.width))]).astype(
            np.float32)
    out = retina_positions(data_retina(meta))
    if out.shape[1:] != (meta.height, meta.width):
        raise ConfigError(
            f"{meta.path}: its retina gives {out.shape[1]}x{out.shape[2]} cortical images, the "
            f"data holds {meta.height}x{meta.width}"
        )
    return out
