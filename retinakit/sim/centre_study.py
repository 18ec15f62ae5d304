"""Where is "the centre" of an awkward object? Each label convention of retinakit.sim.centre
(box, silhouette, hull, inscribed, core) measured on the top-down silhouettes of awkward shapes:
the procedural families (ell, tee, arm: trainable; handle, ushape: test only) and pybullet_data
models (the mug: a body with a handle, test only; the duck, the teddy, the bunny and the held-out
random_urdfs), each drawn DRAWS times at a random yaw, as the scene places them.

For each convention and family: how often its point lies on the silhouette, its margin (distance
to the silhouette's edge over the largest inscribed radius R: 1 at the thickest point, 0 on the
edge, below 0 off the object; median and smallest), its distance to the largest inscribed
circle's centre (over R) and how far it lies from the box centre (cm). Writes the JSON and the
figure of one member of each family with every convention's point:

    python -m retinakit.sim.centre_study --out results/anyobject/centre_conventions.json \
        --figure docs/concepts/object-centre.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from retinakit.sim._bullet import p
from retinakit.sim.centre import LABEL_CENTRES, mask_centres, silhouette_of

ROOT = Path(__file__).resolve().parents[2]
from retinakit.sim.objects import (  # noqa: E402
    COMPOUND_FAMILIES,
    ObjectDraw,
    draw_compound,
    draw_from_set,
    resolve_file,
)

#: pybullet_data models measured (members scaled into the sets' 2-15 cm, as the sets do).
MODELS = {"mug": "objects/mug.urdf", "duck": "duck_vhacd.urdf", "teddy": "teddy_vhacd.urdf",
          "bunny": "bunny.obj"}
#: Rolls that stand the y-up models upright (objects.UPRIGHT).
ROLLS = {"duck": np.pi / 2, "teddy": np.pi / 2}
MARKERS = {"box": ("s", "tab:red"), "silhouette": ("o", "tab:orange"), "hull": ("^", "tab:green"),
           "inscribed": ("D", "tab:purple"), "core": ("*", "tab:blue")}


def family_draw(family: str, rng: np.random.Generator) -> ObjectDraw:
    if family in COMPOUND_FAMILIES:
        return draw_compound(family, rng)
    if family == "random-test":
        return draw_from_set("random-test", rng)
    path = MODELS[family]
    kind = "mesh" if path.endswith(".obj") else "urdf"
    return ObjectDraw(family, kind, str(resolve_file(path)), fit_to_set=True,
                      roll=ROLLS.get(family, 0.0))


def measure(draw: ObjectDraw, yaw: float) -> dict:
    """Every convention's point (world x, y offsets from the box centre) and its measures."""
    silhouette, box = silhouette_of(draw, p.getQuaternionFromEuler([draw.roll, 0.0, yaw]))
    centres = mask_centres(silhouette.mask)
    radius = max(silhouette.edge_distance(silhouette.world(centres["inscribed"])),
                 silhouette.pixel)
    points = {"box": box, **{k: silhouette.world(v) for k, v in centres.items()}}
    out = {}
    for name in LABEL_CENTRES:
        xy = points[name]
        out[name] = {"on": silhouette.contains(xy),
                     "margin": silhouette.edge_distance(xy) / radius,
                     "to_inscribed": float(np.linalg.norm(xy - points["inscribed"])) / radius,
                     "from_box_cm": float(np.linalg.norm(xy - box)) * 100}
    return {"measures": out, "silhouette": silhouette, "points": points}


def summary(rows: list[dict]) -> dict:
    table = {}
    for name in LABEL_CENTRES:
        m = [r["measures"][name] for r in rows]
        margin = np.array([x["margin"] for x in m])
        table[name] = {
            "on_silhouette": float(np.mean([x["on"] for x in m])),
            "margin_median": float(np.median(margin)), "margin_min": float(margin.min()),
            "to_inscribed_median": float(np.median([x["to_inscribed"] for x in m])),
            "from_box_cm_median": float(np.median([x["from_box_cm"] for x in m])),
            "from_box_cm_max": float(np.max([x["from_box_cm"] for x in m]))}
    return table


def figure(examples: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(examples)
    cols = 5
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3.1 * rows))
    for ax, (family, ex) in zip(axes.flat, examples.items(), strict=False):
        sil = ex["silhouette"]
        ax.imshow(sil.mask, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest")
        n_r, n_c = sil.mask.shape
        for name in LABEL_CENTRES:
            x, y = ex["points"][name]
            # back to (row, col) for the plot (pixel coordinates: the mask's own)
            r = n_r / 2 - (x - sil.origin[0]) / sil.pixel - 0.5
            c = n_c / 2 - (y - sil.origin[1]) / sil.pixel + 0.5
            marker, colour = MARKERS[name]
            ax.plot(c - 0.5, r - 0.5, marker, color=colour, markersize=9 if name != "core" else 13,
                    markeredgecolor="k", label=name)
        ax.set_title(family)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(LABEL_CENTRES), frameon=False)
    fig.suptitle("Top-down silhouettes (the wrist camera's view: up is world +x) and each "
                 "label convention's point")
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--draws", type=int, default=40)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    families = [*COMPOUND_FAMILIES, *MODELS, "random-test"]
    results, examples = {}, {}
    for family in families:
        rng = np.random.default_rng(58)
        rows = []
        for i in range(args.draws):
            draw = family_draw(family, rng)
            row = measure(draw, float(rng.uniform(-np.pi, np.pi)) if i else 0.0)
            rows.append(row)
            if i == 0:
                examples[family] = row
        results[family] = summary(rows)
        best = results[family]
        print(family, {k: (f"{v['on_silhouette']:.0%}", round(v["margin_median"], 2),
                           round(v["margin_min"], 2)) for k, v in best.items()})
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"draws": args.draws, "families": results}, indent=1))
    if args.figure:
        figure(examples, args.figure)


if __name__ == "__main__":
    main()
