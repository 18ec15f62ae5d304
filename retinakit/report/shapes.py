"""The per-family table of the awkward-shapes benchmark (experiments/shapes.yaml):
each evaluation artifact's by_family rows (several artifacts of one model are pooled: their
groups differ), one column per model, the worst family and the mean over families below.

    python -m retinakit.report.shapes "core=runs/shapes/eval_core_a.h5,\
runs/shapes/eval_core_b.h5" "zoo (box)=runs/shapes/eval_zoo_box.h5"
"""

from __future__ import annotations

import argparse
import json

import h5py
import numpy as np


def families(paths: list[str]) -> dict[str, dict]:
    """Family -> {episodes, success, reward} pooled over the artifacts' by_family rows."""
    out: dict[str, dict] = {}
    for path in paths:
        with h5py.File(path, "r") as fh:
            metrics = json.loads(fh.attrs["metrics"])
        for row in metrics["by_family"]:
            mine = out.setdefault(row["family"], {"episodes": 0, "centred": 0.0, "reward": 0.0})
            mine["episodes"] += row["episodes"]
            mine["centred"] += row["success_rate"] * row["episodes"]
            mine["reward"] += row["mean_reward"] * row["episodes"]
    for row in out.values():
        row["centred"] /= row["episodes"]
        row["reward"] /= row["episodes"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("models", nargs="+", help="NAME=EVAL.h5[,EVAL.h5...]")
    args = parser.parse_args()
    models = {m.split("=", 1)[0]: families(m.split("=", 1)[1].split(",")) for m in args.models}
    names = list(dict.fromkeys(f for rows in models.values() for f in rows))
    print("| family | " + " | ".join(models) + " |")
    print("| --- |" + " --- |" * len(models))
    for family in names:
        cells = [f"{rows[family]['centred']:.0%} ({rows[family]['episodes']}), "
                 f"{rows[family]['reward']:.3f}" if family in rows else "-"
                 for rows in models.values()]
        print(f"| {family} | " + " | ".join(cells) + " |")
    worst = [min(rows.items(), key=lambda kv: (kv[1]["centred"], kv[1]["reward"]))
             for rows in models.values()]
    print("| **worst family** | " + " | ".join(f"{k}: {v['centred']:.0%}" for k, v in worst)
          + " |")
    means = [np.mean([r["centred"] for r in rows.values()]) for rows in models.values()]
    print("| **mean over families** | " + " | ".join(f"{m:.1%}" for m in means) + " |")


if __name__ == "__main__":
    main()
