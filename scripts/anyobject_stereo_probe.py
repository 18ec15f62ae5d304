"""How the stereo locator's settings were chosen (round 9 of "Any object"), on shapes and tables
the zoo any-object locator trained on: random-train objects on the default table and on
cluttered tables (generated per episode: half scatter, half the textured families; never
terrazzo nor a shipped test texture). Never on the test objects or the test tables.

For each table, frames of two kinds, one fixation grid of 9 (cheaper than the benchmark's 25):
- first frames: the episode's start, the object anywhere in view (where a fleck misleads the
  agent's first move); measured: mean |du| + |dv| and the share within 0.1;
- centred frames: the camera moved over the object (within 1 cm), where an episode ends;
  measured: the share within the centred tolerance (|du|, |dv| < 0.05).
Each frame is located three ways: one camera (the plain locator), and with the second view and
the table flattened to its median colour (blur 0) or smoothed (blur 0.1 of the width, what
`retinakit.vision.stereo.TABLE_BLUR` ships).

    python scripts/anyobject_stereo_probe.py --out results/anyobject/stereo_probe.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from retinakit.artifacts import software_versions  # noqa: E402
from retinakit.sim import make_env  # noqa: E402
from retinakit.vision import VisionLocator, load  # noqa: E402
from retinakit.vision.stereo import DEFAULT_STEREO, flatten_table, second_view  # noqa: E402

WIDTH, HEIGHT = 320, 200
MODEL = "model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5"
TABLES = ("default", "cluttered")
BLURS = (0.0, 0.1)
FIRST_SEED, CENTRED_SEED = 1000, 3000
TOLERANCE = 0.05


def frames(table: str, episodes: int, centred: bool):
    """(image, oracle uv, env) of each episode's start or of the view over its object."""
    env = make_env(object="random-train", table=table, width=WIDTH, height=HEIGHT,
                   observation="image")
    base = env.unwrapped
    try:
        for i in range(episodes):
            if centred:
                base.reset(seed=CENTRED_SEED + i)
                jitter = np.random.default_rng(i).uniform(-0.01, 0.01, 2)
                base._move(base.object_xyz[:2].astype(np.float64) + jitter)
                image = base.render_camera()
            else:
                obs, _ = base.reset(seed=FIRST_SEED + i)
                image = obs["image"]
            yield image, base.oracle_uv(), base
    finally:
        env.close()


def probe(table: str, episodes: int, locator: VisionLocator) -> dict:
    """Errors of the plain locator and of each blur, on first and on centred frames."""
    out: dict = {}
    for kind in ("first", "centred"):
        errors: dict[str, list] = {"one camera": [], **{f"stereo, blur {b:g}": [] for b in BLURS}}
        for image, truth, env in frames(table, episodes, kind == "centred"):
            errors["one camera"].append(locator.locate(image) - truth)
            standing = second_view(image, env, DEFAULT_STEREO)
            for b in BLURS:
                frame = flatten_table(image, standing.mask, b * WIDTH) if standing.found \
                    else image
                errors[f"stereo, blur {b:g}"].append(locator.locate(frame) - truth)
        summary = {}
        for name, e in errors.items():
            e = np.asarray(e, np.float64)
            summary[name] = (
                {"mean_abs_uv_sum": float(np.abs(e).sum(1).mean()),
                 "within_0.1": float((np.abs(e).sum(1) < 0.1).mean())} if kind == "first" else
                {"mean_abs_uv": np.abs(e).mean(0).round(5).tolist(),
                 "within_tolerance": float((np.abs(e) < TOLERANCE).all(1).mean())})
        out[kind] = summary
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    locator = VisionLocator(load(ROOT / MODEL), fixations=9)
    start = time.time()
    record = {"model": MODEL, "objects": "random-train", "episodes": args.episodes,
              "fixations": 9, "stereo": DEFAULT_STEREO, "image": [WIDTH, HEIGHT],
              "software": software_versions(),
              "tables": {t: probe(t, args.episodes, locator) for t in TABLES}}
    record["seconds"] = round(time.time() - start, 1)
    text = json.dumps(record, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
        print(f"wrote {args.out}")
    else:
        print(text)


if __name__ == "__main__":
    main()
