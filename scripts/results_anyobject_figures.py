"""Figure for RESULTS.md: what the any-object locator is trained and tested on.

Top rows: camera images (320x200) of randomised training episodes and of test episodes (unseen
objects, unseen tables), the target's oracle (u, v) marked; under each, the cortical image the
ResNet sees (8k retina, x 0.35). Writes docs/results/anyobject_scenes.png.

    .venv/bin/python scripts/results_anyobject_figures.py
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from retinakit.retina.build import RetinaBuildConfig, build_retina
from retinakit.sim import HandEyeConfig, make_env

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "anyobject_scenes.png"
SCENES = (  # (label, environment options, seeds)
    ("trained on: randomised", {"randomise": ("objects", "colours", "table", "light", "camera")},
     range(10, 16)),
    ("tested on: unseen objects and tables", {"object": "random-test", "table": "test",
                                              "randomise": ("colours", "light")}, range(40, 43)),
    ("duck, teddy", {"object": "mesh-objects"}, range(50, 53)),
)


def main() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        _, retina = build_retina(RetinaBuildConfig(out=f"{tmp}/r.h5", nodes=8000, seed=0,
                                                   width=320, height=200), show_progress=False)
    retina = retina.with_cortical_scale(0.35)
    tiles = []
    for _, options, seeds in SCENES:
        env = make_env(HandEyeConfig(width=320, height=200, observation="image", **options))
        for seed in seeds:
            obs, info = env.reset(seed=seed)
            image = np.ascontiguousarray(obs["image"])
            cortex = np.asarray(retina.to_cortical(image, dtype=np.uint8))
            u, v = info["oracle_uv"]
            marked = image.copy()
            cv2.drawMarker(marked, (int((u + 1) * 160), int((v + 1) * 100)), (255, 0, 0),
                           cv2.MARKER_CROSS, 14, 2)
            big = cv2.resize(cortex, (320, int(320 * cortex.shape[0] / cortex.shape[1])),
                             interpolation=cv2.INTER_NEAREST)
            tiles.append(np.concatenate([marked, big], axis=0))
        env.close()
    gap = np.full((tiles[0].shape[0], 6, 3), 255, np.uint8)
    rows = [np.concatenate([x for t in tiles[i:i + 6] for x in (t, gap)][:-1], axis=1)
            for i in range(0, len(tiles), 6)]
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 8), (0, width - r.shape[1]), (0, 0)), constant_values=255)
            for r in rows]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(OUT), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
