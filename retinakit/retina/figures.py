"""Pictures of a retina: the paper's Fig. 2 (input with the fixation, backprojection, cortical
image) and a Fig. 1-style tessellation with receptive fields. Matplotlib, Agg backend."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from retinakit.errors import ArtifactError
from retinakit.retina.retina import Retina


def read_image(path: str | os.PathLike, index: int = 0) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB, or frame ``index`` of an ``images`` artifact (.h5)."""
    import cv2

    path = Path(path)
    if not path.exists():
        raise ArtifactError(f"{path}: no such image file")
    if path.suffix in (".h5", ".hdf5"):
        from retinakit.artifacts import open_artifact, require_dataset

        with open_artifact(path, "images") as fh:
            frames = require_dataset(fh, "images")
            if not 0 <= index < frames.shape[0]:
                raise ArtifactError(f"{path}: no frame {index} (it holds {frames.shape[0]})")
            return frames[index]
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ArtifactError(f"{path}: not a readable image (expected PNG, JPEG, ...)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def fit_image(retina: Retina, image: np.ndarray) -> np.ndarray:
    """The image resized (INTER_AREA) to the retina's image size when it differs."""
    import cv2

    w, h = retina.image_size
    if image.shape[:2] != (h, w):
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return image


def figure_2(retina: Retina, image: np.ndarray, out: str | os.PathLike, *, dpi: int = 110) -> Path:
    """Write the Fig. 2-style picture and the Fig. 1-style tessellation to ``out`` (one PNG).

    Panels: the tessellation (nodes, and the receptive fields of a sample of them), C the input
    with the fixation and the lens outline, B the backprojected retinal image, A the cortical
    image.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    image = fit_image(retina, image)
    samples = retina.sample(image)
    back = np.clip(retina.backproject(samples), 0, 255).astype(np.uint8)
    cort = retina.cortical(samples, dtype=np.uint8)

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    t = retina.table
    ax.scatter(t[:, 0], t[:, 1], s=max(0.02, 2000 / retina.n_nodes), c="k", linewidths=0)
    step = max(1, retina.n_nodes // 300)
    for x, y, _d5, sigma, _w in t[::step]:
        ax.add_patch(Circle((x, y), 2 * sigma, fill=False, lw=0.4, color="tab:blue"))
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_title(f"tessellation: {retina.n_nodes} nodes (circles: 2 sigma of every {step}th field)")
    ax = axes[0, 1]
    ax.imshow(image)
    fx, fy = retina.fixation
    radius = float(np.hypot(t[:, 0], t[:, 1]).max())
    ax.add_patch(Circle((fx, fy), radius, fill=False, lw=1, color="yellow"))
    ax.plot([fx], [fy], marker="+", color="red", markersize=14, mew=2)
    ax.set_xlim(-0.5, image.shape[1] - 0.5)
    ax.set_ylim(image.shape[0] - 0.5, -0.5)
    ax.set_title(f"C: input with the fixation and the lens\nfixation {retina.fixation_text}",
                 fontsize=10)
    ax = axes[1, 0]
    ax.imshow(back)
    ax.set_title("B: backprojected retinal image")
    ax = axes[1, 1]
    ax.imshow(cort)
    hc, wc = retina.cortical_shape
    ax.set_title(f"A: cortical image {wc}x{hc}")
    for a in axes.ravel()[1:]:
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
