"""A picture of the scenes a configuration makes, before collecting thousands of them.

:func:`preview_scenes` renders the first view of a few episodes (the target's oracle (u, v)
marked with a cross) and, with a retina, the cortical image each becomes under it: what a
vision model would be trained or tested on. ``retinakit scene`` writes it as a PNG.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import cv2
import numpy as np

from retinakit.sim.config import HandEyeConfig

#: White gap between tiles, px.
GAP = 6


def _tile(image: np.ndarray, uv: np.ndarray, retina: Any) -> np.ndarray:
    height, width = image.shape[:2]
    marked = np.ascontiguousarray(image.copy())
    centre = (int((uv[0] + 1) * width / 2), int((uv[1] + 1) * height / 2))
    cv2.drawMarker(marked, centre, (255, 0, 0), cv2.MARKER_CROSS, max(8, width // 20), 2)
    if retina is None:
        return marked
    cortex = np.asarray(retina.to_cortical(image, dtype=np.uint8))
    tall = int(round(width * cortex.shape[0] / cortex.shape[1]))
    big = cv2.resize(cortex, (width, tall), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([marked, big], axis=0)


def preview_scenes(config: HandEyeConfig, seeds: Iterable[int], retina: Any = None,
                   columns: int = 6) -> np.ndarray:
    """A grid (uint8 RGB) of the reset view of each seed's episode, target marked; under each,
    its cortical image through ``retina`` (a :class:`~retinakit.retina.Retina` for the
    config's image size, already at the cortical scale wanted) when given."""
    from dataclasses import replace

    from retinakit.sim.env import make_env

    env = make_env(replace(config, observation="image"))
    try:
        tiles = []
        for seed in seeds:
            obs, info = env.reset(seed=int(seed))
            tiles.append(_tile(obs["image"], info["oracle_uv"], retina))
    finally:
        env.close()
    if not tiles:
        raise ValueError("preview_scenes: no seeds given")
    gap = np.full((tiles[0].shape[0], GAP, 3), 255, np.uint8)
    rows = [np.concatenate([x for t in tiles[i:i + columns] for x in (t, gap)][:-1], axis=1)
            for i in range(0, len(tiles), columns)]
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, GAP), (0, width - r.shape[1]), (0, 0)), constant_values=255)
            for r in rows]
    return np.concatenate(rows, axis=0)[:-GAP]


def write_png(image: np.ndarray, path) -> None:
    """Write an RGB uint8 image as PNG."""
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
