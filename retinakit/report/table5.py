"""The report of ``experiments/table5.yaml``: Table V and Fig. 4's measure.

Every number comes from a file the repository ships: evaluation artifacts in results/zoo/ (the
zoo's models by the paper's protocol, and every zoo locator on one fresh test set) and
results/anyobject/ (the oracle and cube-only rows of its Table V comparison, the same protocol
and seeds), and the paper's Table V in results/paper.json. None is typed in.
"""

from __future__ import annotations

import json
from pathlib import Path

from retinakit.report.blocks import RESULTS, Block, entry, made_by, read_evaluation, source

EXPERIMENT = "table5.yaml"

#: The results/anyobject/ folder of the zoo's resnet64_retina_anyobject as its card says to use
#: it (25 fixations per frame, round 8), and that count.
ANYOBJECT_ZOO, ANYOBJECT_FIXATIONS = "anyobject_textured_fix25", 25
#: The same locator with a second wrist camera (``evaluate --stereo``).
ANYOBJECT_STEREO, ANYOBJECT_STEREO_DISPARITY = "anyobject_stereo", 0.075
#: Table V rows: (label, file under results/, entry of a comma-list run or None).
TABLE_V = (
    ("dynamics (oracle (u, v))", "anyobject/oracle/objects.h5", "cube"),
    ("dynamics (colour threshold, as the paper)", "zoo/tablev_threshold.h5", None),
    ("**ResNet64 with retina** (zoo `resnet64_retina`, vision locator)",
     "anyobject/cube_only/objects.h5", "cube"),
    ("ResNet128 with retina (zoo `resnet128_retina`, vision locator)",
     "zoo/tablev_resnet128_retina.h5", None),
    ("ResNet64 on downscaled images (zoo `resnet64_downscale`, vision locator)",
     "zoo/tablev_resnet64_downscale.h5", None),
    ("ResNet64-coord-spatial-offset with retina, any object (zoo `resnet64_retina_anyobject`, "
     f"{ANYOBJECT_FIXATIONS} fixations)", f"anyobject/{ANYOBJECT_ZOO}/objects.h5", "cube"),
)
#: Fig. 4 rows: (label, evaluation file under results/zoo/).
VISION = (
    ("**ResNet64, retina** (zoo `resnet64_retina`)", "vision_resnet64_retina.h5"),
    ("ResNet128, retina (zoo `resnet128_retina`)", "vision_resnet128_retina.h5"),
    ("ResNet64, downscaled to the same pixel budget (zoo `resnet64_downscale`)",
     "vision_resnet64_downscale.h5"),
    ("ResNet64-coord-spatial-offset, retina, any object (zoo `resnet64_retina_anyobject`)",
     "vision_resnet64_retina_anyobject.h5"),
)


def read(path: Path) -> tuple[dict, dict, str] | None:
    """(metrics, config, id) of an evaluation artifact, or None where it was not run."""
    found = read_evaluation(path)
    return None if found is None else (found["metrics"], found["config"], found["id"])


def table_v() -> list[str]:
    lines = ["| state vector (100 episodes x 5 steps, the same seeds) | episode reward | centred "
             "| moves | final error | evaluation |", "| --- | --- | --- | --- | --- | --- |"]
    paper = json.loads(source(RESULTS / "paper.json").read_text())
    for row in paper["table_v"]:
        lines.append(f"| paper: {row['state']} | {row['mean_reward']:.3f} ± "
                     f"{row['std_reward']:.3f} | | | | `results/paper.json` |")
    for label, name, group in TABLE_V:
        found = read(RESULTS / name)
        m = None if found is None else entry(found[0], group)
        if m is None:
            lines.append(f"| {label} | (not run: `{name}`) | | | | |")
            continue
        whole = found[0]
        px = m.get("final_error_px_mean", whole["final_error_px_mean"])
        moves = m.get("mean_moves_needed", whole["mean_moves_needed"])
        lines.append(
            f"| {label} | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} | "
            f"{m['success_rate']:.0%} | {moves:.2f} | {px:.1f} px "
            f"({whole['image_width']}x{whole['image_height']}) | `{found[2]}` |")
    return lines


def vision_table() -> list[str]:
    lines = ["| vision model | its training file (rows, 20% held out) | test images | test MSE "
             "| mean abs (u, v) error | mean / median error (px of 320x200) | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, name in VISION:
        found = read(RESULTS / "zoo" / name)
        if found is None:
            lines.append(f"| {label} | | (not run: `zoo/{name}`) | | | | |")
            continue
        m = found[0]
        lines.append(f"| {label} | {m['split_rows']:,} | {m['n']:,} | {m['mse']:.4f} "
                     f"| {m['mae']:.4f} | {m['mean_error_px']:.1f} / "
                     f"{m['median_error_px']:.1f} | `{found[2]}` |")
    return lines


def eccentricity_table() -> list[str]:
    """Mean Euclidean (u, v) error by the target's distance |(u, v)| from the image centre."""
    rows, head = [], None
    for label, name in VISION:
        found = read_evaluation(RESULTS / "zoo" / name, eccentricity=True)
        if found is None:
            continue
        ecc = found["eccentricity"]
        edges, count = ecc["edges"], ecc["count"]
        bins = zip(edges[:-1], edges[1:], count, strict=True)
        head = head or [f"{lo:g}-{hi:g} ({n})" for lo, hi, n in bins]
        rows.append(f"| {label} | " + " | ".join(
            "-" if n == 0 else f"{e:.3f}" for e, n in zip(ecc["mean_error_uv"], count, strict=True))
                    + " |")
    if not rows:
        return []
    return ["| mean (u, v) error by the target's \\|(u, v)\\| (images) | " + " | ".join(head)
            + " |", "|" + " --- |" * (len(head) + 1), *rows]


def markdown() -> str:
    return "\n".join(["", made_by(EXPERIMENT), "", "Table V:", "", *table_v(), "",
                      "Fig. 4's measure, every zoo locator on one fresh test set:", "",
                      *vision_table(), "", *eccentricity_table(), ""])


BLOCKS = (Block("core tables", markdown),)
