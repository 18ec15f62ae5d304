"""Print (or write into RESULTS.md) the "paper's camera" tables from the shipped files.

Every number comes from an evaluation artifact in results/paper_camera/ (made by
scripts/results_paper_camera.sh); none is typed in.

    .venv/bin/python scripts/results_paper_camera_tables.py [--write | --check]
"""

from __future__ import annotations

import sys
from pathlib import Path

from results_block import main, read_evaluation

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "paper_camera"
BEGIN, END = "<!-- paper camera tables: begin -->", "<!-- paper camera tables: end -->"
CAMERAS = (("1280x800", "1280x800, 50k retina"), ("320x200", "320x200, 8k retina"))
INPUTS = (("cortical", "retina"), ("downscale", "plain downscale, same pixel budget"))
#: The issue's target for the 50k-retina locator's Table V row.
TARGET_REWARD, TARGET_CENTRED = -0.18, 0.98


def near_centre(ecc: dict, radius: float = 0.2) -> tuple[float, float, int]:
    """Mean Euclidean error (uv, px) and count of the targets within ``radius`` of the centre
    (the eccentricity bins up to it)."""
    n = err_uv = err_px = 0.0
    for hi, count, uv, px in zip(ecc["edges"][1:], ecc["count"], ecc["mean_error_uv"],
                                 ecc["mean_error_px"], strict=True):
        if hi <= radius + 1e-9 and count:
            n += count
            err_uv += uv * count
            err_px += px * count
    return (err_uv / n, err_px / n, int(n)) if n else (float("nan"), float("nan"), 0)


def vision_table() -> list[str]:
    lines = ["| camera | input | images (held out) | mean abs (u, v) error | mean error (px) "
             "| within 0.2 of the centre: error (u, v) / px (images) | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for cam, cam_label in CAMERAS:
        for kind, label in INPUTS:
            found = read_evaluation(RESULTS / cam / f"vision_{kind}.h5", eccentricity=True)
            if found is None:
                lines.append(f"| {cam_label} | {label} | (not run) | | | | |")
                continue
            m = found["metrics"]
            uv, px, n = near_centre(found["eccentricity"])
            lines.append(
                f"| {cam_label} | {label} | {m['split_rows']:,} ({m['n']:,}) | {m['mae']:.4f} "
                f"| {m['mean_error_px']:.1f} | {uv:.4f} / {px:.1f} ({n}) | `{found['id']}` |")
    return lines


def tablev() -> list[str]:
    lines = ["| camera | the zoo's dynamics agent steered by ResNet64 on | episode reward "
             "| centred | final error | target | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for cam, cam_label in CAMERAS:
        for kind, label in INPUTS:
            found = read_evaluation(RESULTS / cam / f"tablev_{kind}.h5")
            target = (f">= {TARGET_REWARD}, >= {TARGET_CENTRED:.0%}"
                      if (cam, kind) == ("1280x800", "cortical") else "")
            if found is None:
                lines.append(f"| {cam_label} | {label} | (not run) | | | {target} | |")
                continue
            m = found["metrics"]
            if target:
                met = m["mean_reward"] >= TARGET_REWARD and m["success_rate"] >= TARGET_CENTRED
                target += ": met" if met else ": **not met**"
            lines.append(
                f"| {cam_label} | {label} | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} | "
                f"{m['success_rate']:.0%} | {m['final_error_px_mean']:.1f} px | {target} "
                f"| `{found['id']}` |")
    return lines


def markdown() -> str:
    return "\n".join([BEGIN, "", *vision_table(), "", *tablev(), "", END])


if __name__ == "__main__":
    main(sys.argv[1:], markdown, BEGIN, END)
