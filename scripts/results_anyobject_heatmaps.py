"""Figure for RESULTS.md: where the spatial any-object locator looks, on tables it never saw.

Each column is one test scene (an unseen random-test object, random colour and light, a shipped
test table): on top the camera image (320x200) with the target's true position (green ring),
the pooled round-2 locator's answer (orange cross) and the spatial locator's (red cross); under
it the cortical image that network sees with its soft-argmax probability map laid over it (the
brighter, the more weight that cell's position gets). Writes docs/results/anyobject_heatmaps.png.

    .venv/bin/python scripts/results_anyobject_heatmaps.py [SPATIAL.h5 [POOLED.h5]]

Defaults: the models the any-object runs wrote in runs/results/anyobject (see
scripts/results_anyobject_spatial.sh); HEATMAPS_OUT=PATH writes the picture elsewhere.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import cv2
import numpy as np

from retinakit.sim import HandEyeConfig, HandEyeEnv
from retinakit.sim.preview import GAP, write_png
from retinakit.vision import load

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "results" / "anyobject"
OUT = ROOT / "docs" / "results" / "anyobject_heatmaps.png"
SCENE = {"object": "random-test", "table": "test", "randomise": ("colours", "light")}
SEEDS = range(40, 48)
#: Cortical images are drawn this many times larger.
ZOOM = 4


def _to_px(uv: np.ndarray, width: int, height: int) -> tuple[int, int]:
    return int(round((uv[0] + 1) * width / 2)), int(round((uv[1] + 1) * height / 2))


def _column(image: np.ndarray, truth: np.ndarray, pooled: np.ndarray, spatial: np.ndarray,
            cortical: np.ndarray, heat: np.ndarray) -> np.ndarray:
    height, width = image.shape[:2]
    top = np.ascontiguousarray(image)
    cv2.circle(top, _to_px(truth, width, height), 9, (0, 220, 0), 2)
    for uv, colour in ((pooled, (255, 150, 0)), (spatial, (230, 0, 0))):
        cv2.drawMarker(top, _to_px(uv, width, height), colour, cv2.MARKER_CROSS, 14, 2)
    hc, wc = cortical.shape[:2]
    big = cv2.resize(cortical, (wc * ZOOM, hc * ZOOM), interpolation=cv2.INTER_NEAREST)
    # the map is over conv3 cells (every second cortical pixel): back to cortical pixels
    cells = np.kron(heat / max(heat.max(), 1e-9), np.ones((2 * ZOOM, 2 * ZOOM)))
    cells = cells[: hc * ZOOM, : wc * ZOOM, None]
    grey = big.mean(axis=2, keepdims=True) * 0.5
    overlay = grey * (1 - cells) + cells * np.array([255.0, 40.0, 40.0])
    bottom = np.full((hc * ZOOM, width, 3), 255, np.uint8)
    left = (width - wc * ZOOM) // 2
    bottom[:, left : left + wc * ZOOM] = np.clip(overlay, 0, 255).astype(np.uint8)
    return np.concatenate([top, np.full((GAP, width, 3), 255, np.uint8), bottom], axis=0)


def main(argv: list[str]) -> None:
    spatial = load(argv[0] if argv else RUNS / "resnet64cs_anyobject.h5")
    pooled = load(argv[1] if len(argv) > 1 else RUNS / "resnet64c_anyobject4.h5")
    env = HandEyeEnv(HandEyeConfig(width=320, height=200, **SCENE))
    columns = []
    try:
        for seed in SEEDS:
            env.reset(seed=seed)
            image = np.asarray(env.render_camera())[..., :3]
            cortical = spatial.to_cortical(image[None])
            columns.append(_column(
                image, env.oracle_uv(), pooled.predict_images(image[None])[0],
                spatial.predict_cortical(cortical)[0], cortical[0],
                spatial.heatmap_cortical(cortical)[0]))
    finally:
        env.close()
    rows = [_side_by_side(columns[:4], axis=1), _side_by_side(columns[4:], axis=1)]
    out = Path(os.environ.get("HEATMAPS_OUT", OUT))
    write_png(_side_by_side(rows, axis=0), out)
    print(f"wrote {out}")


def _side_by_side(images: list[np.ndarray], axis: int) -> np.ndarray:
    """Images joined along ``axis`` (1: a row, 0: a column) with white gaps between them."""
    shape = list(images[0].shape)
    shape[axis] = GAP
    gap = np.full(shape, 255, np.uint8)
    parts = [part for image in images for part in (image, gap)][:-1]
    return np.concatenate(parts, axis=axis)


if __name__ == "__main__":
    main(sys.argv[1:])
