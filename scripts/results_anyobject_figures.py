"""Figure for RESULTS.md: what the any-object locator is trained and tested on.

Top rows: camera images (320x200) of randomised training episodes and of test episodes (unseen
objects, unseen tables), the target's oracle (u, v) marked; under each, the cortical image the
ResNet sees (8k retina, x 0.35). Writes docs/results/anyobject_scenes.png.

    .venv/bin/python scripts/results_anyobject_figures.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retinakit.retina.build import RetinaBuildConfig, build_retina
from retinakit.sim import HandEyeConfig
from retinakit.sim.preview import GAP, preview_scenes, write_png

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
    grids = [preview_scenes(HandEyeConfig(width=320, height=200, **options), seeds, retina)
             for _, options, seeds in SCENES]
    # the first scene set fills one row; the two test sets share the second
    second = np.concatenate([grids[1], np.full((grids[1].shape[0], GAP, 3), 255, np.uint8),
                             grids[2]], axis=1)
    width = max(grids[0].shape[1], second.shape[1])
    rows = [np.pad(g, ((0, GAP), (0, width - g.shape[1]), (0, 0)), constant_values=255)
            for g in (grids[0], second)]
    write_png(np.concatenate(rows, axis=0), OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
