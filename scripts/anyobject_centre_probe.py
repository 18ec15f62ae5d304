"""How well-defined is "the object's centre"? For each object set, with the view centred exactly
on the target's recorded centre (the centre of its world bounding box, what labels, rewards and
"centred" use), how far is the centroid of the object's silhouette from the view centre?

A locator that found the silhouette's centroid perfectly would still miss by that much; the
share of episodes where that alone exceeds the centred tolerance (|u|, |v| < 0.05) is the floor
of any silhouette-based locator's misses. Same episode seeds as the generalisation benchmark.
Beside it, the zoo any-object locator's own error near the view centre (|u| or |v| < 0.1), read
from its shipped image evaluations, for comparison.

    python scripts/anyobject_centre_probe.py --out results/anyobject/centre_probe.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np
import pybullet as p

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from retinakit.agent.evaluate import DEFAULT_EVAL_SEED  # noqa: E402
from retinakit.sim import make_env  # noqa: E402
from retinakit.sim.config import HandEyeConfig  # noqa: E402

WIDTH, HEIGHT = 320, 200
SETS = ("cube", "primitives", "random-train", "random-test", "duck", "teddy")
#: The zoo any-object locator's image evaluations (one fixation), by test set.
IMAGE_EVALUATIONS = {
    "cube": "results/anyobject/vision/anyobject_textured_test_cube.h5",
    "random-test": "results/anyobject/vision/anyobject_textured_test_random_test.h5",
}
#: "Near the view centre": the target within this of it, per axis.
NEAR = 0.1
#: The environment's default centred tolerance (|u|, |v| below it).
TOLERANCE = HandEyeConfig().centred_tolerance


def probe(obj: str, episodes: int) -> dict:
    """Silhouette-centroid offsets (px) of ``episodes`` episodes of ``obj``."""
    env = make_env(object=obj, width=WIDTH, height=HEIGHT)
    base = env.unwrapped
    offsets, residual = [], []
    try:
        for i in range(episodes):
            env.reset(seed=DEFAULT_EVAL_SEED + i)
            # Straight to the point over the recorded centre (the environment's own move, without
            # the action's scaling and clamp; IK gets there in a move or two).
            for _ in range(3):
                base._move(np.asarray(base.scene.target_centre[:2]))
            base.render_camera()  # the renderer is prepared
            cam = base.camera
            seg = p.getCameraImage(WIDTH, HEIGHT, cam.view, cam.projection,
                                   renderer=p.ER_BULLET_HARDWARE_OPENGL,
                                   physicsClientId=cam.client)[4]
            seg = np.asarray(seg).reshape(HEIGHT, WIDTH) & ((1 << 24) - 1)
            ys, xs = np.nonzero(seg == base.scene.objects[0])
            uv = base.oracle_uv()
            residual.append(float(np.abs(uv).max()))
            if len(xs):  # pixel centres, against the recorded centre's pixel position
                offsets.append((xs.mean() + 0.5 - (uv[0] + 1) * WIDTH / 2,
                                ys.mean() + 0.5 - (uv[1] + 1) * HEIGHT / 2))
    finally:
        env.close()
    o = np.asarray(offsets)
    distance = np.hypot(o[:, 0], o[:, 1])
    beyond = ((np.abs(o[:, 0]) >= TOLERANCE * WIDTH / 2)
              | (np.abs(o[:, 1]) >= TOLERANCE * HEIGHT / 2))
    return {"episodes": len(o), "median_px": float(np.median(distance)),
            "mean_px": float(distance.mean()), "p90_px": float(np.quantile(distance, 0.9)),
            "max_px": float(distance.max()), "share_beyond_tolerance": float(beyond.mean()),
            "view_residual_uv_max": float(max(residual))}


def near_centre_error(path: Path) -> dict:
    """Mean absolute error per axis of the image evaluation's predictions where the target is
    within NEAR of the view centre on that axis."""
    with h5py.File(path, "r") as f:
        predictions, targets = f["predictions"][:], f["targets"][:]
    out = {}
    for axis, name in enumerate("uv"):
        near = np.abs(targets[:, axis]) < NEAR
        out[f"mae_{name}"] = float(np.abs(predictions[near, axis] - targets[near, axis]).mean())
        out[f"images_{name}"] = int(near.sum())
    # Images with the target near the centre on both axes: how many would be a miss if the
    # agent centred where the locator says (an error of the centred tolerance or more).
    near = (np.abs(targets) < NEAR).all(axis=1)
    out["images_near_both"] = int(near.sum())
    out["share_near_both_off_by_tolerance"] = float(
        (np.abs(predictions[near] - targets[near]) >= TOLERANCE).any(axis=1).mean())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    args = parser.parse_args()
    result = {"camera": [WIDTH, HEIGHT], "seed": DEFAULT_EVAL_SEED, "sets": {}}
    for obj in SETS:
        result["sets"][obj] = probe(obj, args.episodes)
        r = result["sets"][obj]
        print(f"{obj}: median {r['median_px']:.1f} px, p90 {r['p90_px']:.1f}, max "
              f"{r['max_px']:.1f}, beyond the tolerance {100 * r['share_beyond_tolerance']:.0f}%")
    result["near_centre_locator_error"] = {"near": NEAR, "evaluations": {}}
    for obj, path in IMAGE_EVALUATIONS.items():
        r = result["near_centre_locator_error"]["evaluations"][obj] = {
            "artifact": path, **near_centre_error(ROOT / path)}
        print(f"zoo locator near the centre, {obj}: mean abs error u {r['mae_u']:.4f}, "
              f"v {r['mae_v']:.4f}; off by the tolerance or more in "
              f"{100 * r['share_near_both_off_by_tolerance']:.1f}% of {r['images_near_both']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
