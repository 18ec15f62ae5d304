"""A picture of a locator's failures: every episode of one group of a shipped evaluation
artifact that did not end centred, replayed (same agent, locator and episode seed, so the same
episode) and drawn as one image strip per episode, stacked into one PNG.

In each frame the cross is the view centre, the red dot the target's true centre and the yellow
ring where the locator saw it. The replay's final error is checked against the artifact's.

    python scripts/anyobject_failures.py results/anyobject/anyobject_textured/objects.h5 \\
        --group random-test --out docs/results/anyobject/failures_random_test.png \\
        --vision model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import cv2
import h5py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from retinakit.agent.evaluate import EvaluateAgentConfig, evaluate_agent  # noqa: E402

#: The replay must end where the recorded episode ended (pixels).
TOLERANCE_PX = 0.05


def failures(path: Path, group: str) -> tuple[dict, list[tuple[int, str, str, float]]]:
    """The artifact's evaluate config and its failed episodes of ``group``: (index within the
    group, object, table, final error px)."""
    with h5py.File(path, "r") as f:
        config = json.loads(f.attrs["config"])
        groups = json.loads(f.attrs["groups"])
        if group not in groups:
            raise SystemExit(f"{path}: no group {group!r} (it has {', '.join(groups)})")
        rows = np.where(f["group"][:] == groups.index(group))[0]
        success, objects = f["success"][:], f["objects"][:]
        tables, error = f["tables"][:], f["final_error_px"][:]
    out = [(int(k), objects[i].decode(), tables[i].decode(), float(error[i]))
           for k, i in enumerate(rows) if not success[i]]
    return config, out


def label(strip: np.ndarray, text: str) -> np.ndarray:
    """The strip with a white caption band above it."""
    band = np.full((18, strip.shape[1], 3), 255, np.uint8)
    cv2.putText(band, text, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([band, strip], axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evaluation", type=Path, help="an agent evaluation artifact")
    parser.add_argument("--group", required=True, help="the group (object set) to show")
    parser.add_argument("--vision", help="the vision model (default: the one the artifact "
                        "records, which may be a run file absent here)")
    parser.add_argument("--max", type=int, default=12, help="at most this many episodes")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(args.threads)

    config, failed = failures(args.evaluation, args.group)
    fields = {f.name for f in dataclasses.fields(EvaluateAgentConfig)}
    base = {k: v for k, v in config.items() if k in fields}
    if args.vision:
        base["vision"] = args.vision
    strips = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, obj, table, error in failed[: args.max]:
            video = Path(tmp) / f"{k}.png"
            cfg = EvaluateAgentConfig(**{**base, "object": args.group, "seed": base["seed"] + k,
                                         "episodes": 1, "video": str(video)})
            result = evaluate_agent(cfg, show_progress=False)
            replayed = float(result.final_error_px[0])
            if abs(replayed - error) > TOLERANCE_PX:
                raise SystemExit(f"episode {k}: the replay ends {replayed:.2f} px off, the "
                                 f"artifact says {error:.2f} px: not the same episode")
            strip = cv2.cvtColor(cv2.imread(str(video)), cv2.COLOR_BGR2RGB)
            name = obj.removeprefix("random_urdfs/").removesuffix(".urdf").split("/")[0]
            strips.append(label(strip, f"episode {k}: {name}, table {table}, "
                                       f"final error {error:.1f} px"))
            print(f"episode {k}: {obj} on {table}, {error:.1f} px (replayed {replayed:.1f})")
    if not strips:
        raise SystemExit(f"{args.evaluation}: every {args.group} episode ended centred")
    width = max(s.shape[1] for s in strips)
    strips = [np.pad(s, ((0, 4), (0, width - s.shape[1]), (0, 0)), constant_values=255)
              for s in strips]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(np.concatenate(strips, axis=0), cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out} ({len(strips)} of {len(failed)} failed episodes)")


if __name__ == "__main__":
    main()
