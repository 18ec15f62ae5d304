"""Part of the report of ``experiments/any_object.yaml``: where "the centre of an object" is.

Every number comes from results/anyobject/centre_probe.json, a probe of the any-object
experiment's evaluations (its script is in the git history: scripts/anyobject_centre_probe.py);
none is typed in.
"""

from __future__ import annotations

import json
from pathlib import Path

from retinakit.report.blocks import ROOT, Block, made_by, source
from retinakit.sim.config import HandEyeConfig

EXPERIMENT = "any_object.yaml"
PROBE = ROOT / "results" / "anyobject" / "centre_probe.json"
#: The agent's "centred": |u| and |v| below this, quoted in the header.
CENTRED_TOLERANCE = HandEyeConfig().centred_tolerance


def centroid_gap(probe: dict) -> list[str]:
    """Per object set: how far the silhouette's centroid lies from the bounding-box centre."""
    width, height = probe["camera"]
    lines = [f"| objects (view centred on the recorded centre, {width}x{height}) | episodes | "
             "silhouette centroid from it: median | 90th percentile | largest | episodes where "
             f"that gap alone is outside the centred tolerance ({CENTRED_TOLERANCE}) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, s in probe["sets"].items():
        # px over the half-width and half-height: the gap in (u, v) units on each axis
        median = (f"{s['median_px']:.1f} px ({s['median_px'] / (width / 2):.3f} of the "
                  f"half-width, {s['median_px'] / (height / 2):.3f} of the half-height)")
        lines.append(f"| {name} | {s['episodes']} | {median} | {s['p90_px']:.1f} px | "
                     f"{s['max_px']:.1f} px | {s['share_beyond_tolerance']:.0%} |")
    return lines


def locator_near_centre(probe: dict) -> list[str]:
    """The zoo any-object locator's own error on images with the target near the centre."""
    near = probe["near_centre_locator_error"]
    lines = [f"| objects (the zoo's `resnet64_retina_anyobject`, one look, its image "
             f"evaluation) | mean abs u error, target within {near['near']} of the centre in u "
             "(images) | mean abs v error, within it in v (images) | images within it on both "
             f"axes | of those, off by the centred tolerance or more |",
             "| --- | --- | --- | --- | --- |"]
    for name, e in near["evaluations"].items():
        lines.append(f"| {name} (`{Path(e['artifact']).name}`) | {e['mae_u']:.3f} "
                     f"({e['images_u']}) | {e['mae_v']:.3f} ({e['images_v']}) | "
                     f"{e['images_near_both']} | {e['share_near_both_off_by_tolerance']:.1%} |")
    return lines


def markdown() -> str:
    path = source(PROBE)
    if not path.exists():
        return ""
    probe = json.loads(path.read_text())
    return "\n".join([made_by(EXPERIMENT, "the probe `results/anyobject/centre_probe.json`"), "",
                      *centroid_gap(probe), "", *locator_near_centre(probe)])


BLOCKS = (Block("centre probe tables", markdown),)
