"""The report of ``experiments/any_object.yaml``: the domain-randomised locator and its
generalisation benchmark (unseen shapes, tables, colours; two objects in view; image tests).

Every number comes from an artifact in results/anyobject/; none is typed in. The locators of
the earlier rounds (``LOCATORS``) are the steps that led to the zoo's model; their evaluations
are shipped as they were made.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from retinakit.report.blocks import FIGURES, ROOT, Block, evaluation_metrics, made_by, source

EXPERIMENT = "any_object.yaml"
RESULTS = ROOT / "results" / "anyobject"
FIGURE = FIGURES / "anyobject_centred.png"
#: The locators of the comparison: the two baselines, then the zoo's any-object model as its
#: card says to use it (the earlier rounds that led to it are in the git history of RESULTS.md).
LOCATORS = (
    ("oracle", "oracle (exact)"),
    ("cube_only", "cube-only ResNet64 (zoo `resnet64_retina`)"),
    ("anyobject_textured", "zoo `resnet64_retina_anyobject`, 9 fixations per frame"),
    ("anyobject_textured_fix25", "zoo `resnet64_retina_anyobject`, 25 fixations per frame "
                                 "(`--fixations 25`)"),
    ("anyobject_stereo", "zoo `resnet64_retina_anyobject`, 25 fixations, a second camera "
                         "(`--stereo 0.075`)"),
)
#: Locators that are another locator's network used differently (the image tests, made from
#: cortical images with one fixation, are that network's).
SAME_NETWORK = {"anyobject_textured_fix25": "anyobject_textured",
                "anyobject_stereo": "anyobject_textured"}
#: (label, file, group) rows of the Table V comparison; group: entry of a comma-list run.
ROWS = (
    ("blue cube (the paper's; cube-only: trained)", "objects.h5", "cube"),
    ("primitives (trained shapes)", "objects.h5", "primitives"),
    ("random-train (trained shapes)", "objects.h5", "random-train"),
    ("**random-test (unseen shapes)**", "objects.h5", "random-test"),
    ("**duck (unseen)**", "objects.h5", "duck"),
    ("**teddy (unseen)**", "objects.h5", "teddy"),
    ("blue cube, unseen tables", "tables.h5", "cube"),
    ("**random-test, unseen tables**", "tables.h5", "random-test"),
    ("red cube", "cube_red.h5", None),
    ("green cube", "cube_green.h5", None),
    ("yellow cube", "cube_yellow.h5", None),
    ("white cube", "cube_white.h5", None),
    ("black cube", "cube_black.h5", None),
)
VISION_SETS = (
    ("its held-out split (randomised, random + guided)", "heldout"),
    ("random-test objects, default table", "test_random_test"),
    ("random-test objects, random colours and light, unseen tables", "test_random_test_tables"),
    ("blue cube, default table", "test_cube"),
    ("duck and teddy, default table", "test_mesh_objects"),
)


def read(path: Path) -> tuple[dict, str]:
    with h5py.File(source(path), "r") as fh:
        return json.loads(fh.attrs["metrics"]), str(fh.attrs["id"])


group_metrics = evaluation_metrics


def cell(m: dict | None) -> str:
    if m is None:
        return "-"
    return f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}, {m['success_rate']:.0%}"


def tablev() -> list[str]:
    # the locators with closed-loop evaluations (a network tested on images only has none)
    shown = [(name, label) for name, label in LOCATORS if source(RESULTS / name).is_dir()]
    lines = ["| target (100 episodes x 5 steps, same seeds) | "
             + " | ".join(label for _, label in shown) + " |",
             "| --- |" + " --- |" * len(shown)]
    for label, file, group in ROWS:
        cells = [cell(group_metrics(RESULTS / name / file, group)) for name, _ in shown]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def tables_by_texture() -> list[str]:
    """The unseen-tables rows split by table top, for the locators whose evaluation records
    each episode's table (the episodes are the same for every locator)."""
    short = dict(TARGET_LOCATORS)
    found = []
    for name, label in LOCATORS[1:]:
        label = short.get(name, label)
        rows = {}
        for group in ("cube", "random-test"):
            m = group_metrics(RESULTS / name / "tables.h5", group)
            if m and "by_table" in m:
                rows[group] = {r["table"]: r for r in m["by_table"]}
        if rows:
            found.append((label, rows))
    if not found:
        return []
    textures = sorted({t for _, rows in found for g in rows.values() for t in g})
    lines = ["| unseen table top (episodes of 100) | "
             + " | ".join(f"{label}: {group}" for label, rows in found for group in rows) + " |",
             "| --- |" + " --- |" * sum(len(rows) for _, rows in found)]
    for texture in textures:
        cells = []
        for _, rows in found:
            for group in rows.values():
                r = group.get(texture)
                cells.append("-" if r is None else
                             f"{r['success_rate']:.0%} ({r['episodes']}), {r['mean_reward']:.3f}")
        lines.append(f"| {texture} | " + " | ".join(cells) + " |")
    return lines


def two_objects() -> list[str]:
    lines = ["| two objects in view (the second red) | locator | view centre to target | "
             "to second | to midpoint | nearest: target / second / midpoint |",
             "| --- | --- | --- | --- | --- | --- |"]
    for file, label in (("two_cubes.h5", "blue cube + red cube"),
                        ("two_objects.h5", "two random-test objects")):
        for name, locator in LOCATORS[1:]:
            path = RESULTS / name / file
            if not source(path).exists():
                continue
            m, _ = read(path)
            t = m["two_objects"]
            lines.append(
                f"| {label} ({t['objects_apart_cm_mean']:.0f} cm apart) | {locator} | "
                f"{t['distance_to_target_cm_mean']:.1f} cm | {t['distance_to_second_cm_mean']:.1f}"
                f" cm | {t['distance_to_midpoint_cm_mean']:.1f} cm | {t['nearest_target']:.0%} / "
                f"{t['nearest_second']:.0%} / {t['nearest_midpoint']:.0%} |")
    return lines


def vision() -> list[str]:
    lines = ["| test images (never trained on) | model | images | mean abs (u, v) error | "
             "mean error (px of 320x200) | evaluation |", "| --- | --- | --- | --- | --- | --- |"]
    for label, stem in VISION_SETS:
        for name, locator in LOCATORS[1:]:
            path = RESULTS / "vision" / f"{name}_{stem}.h5"
            if not source(path).exists():
                continue
            m, ident = read(path)
            lines.append(f"| {label} | {locator} | {m['n']} | {m['mae']:.4f} | "
                         f"{m['mean_error_px']:.2f} | `{ident}` |")
    return lines


#: The training histories of the zoo model's chain of trainings (each from the one before), in
#: their order: the weights are left out, the config and the loss by epoch kept.
HISTORIES = (
    ("**ResNet64-coord** (CoordConv: the pixel's column and row as two more input channels), "
     "from scratch, lr 0.01", "resnet64_coord_scratch"),
    ("fine-tuned on 20,000 more guided images, lr 0.001", "resnet64_coord_finetuned"),
    ("fine-tuned on 65,000 more with generated tables (`--table procedural`), lr 0.01",
     "resnet64_coord_procedural"),
    ("... then 2 epochs at lr 0.001", "resnet64_coord_procedural_ft"),
    ("**ResNet64-coord-spatial** (soft-argmax head) from those convolutions, same images, "
     "lr 0.01", "resnet64_coord_spatial"),
    ("... then 2 epochs at lr 0.001", "resnet64_coord_spatial_ft"),
    ("... then offset votes (**ResNet64-coord-spatial-offset**), lr 0.002",
     "resnet64_coord_spatial_offset"),
    ("... then 40,000 more on a generated texture every episode (`--table textured`), lr 0.002: "
     "the zoo's `resnet64_retina_anyobject`", "resnet64_coord_spatial_offset_textured"),
)


def histories() -> list[str]:
    lines = ["| run (randomised images) | images (validation) | validation MSE by epoch | "
             "predicting the mean | best | stopped |", "| --- | --- | --- | --- | --- | --- |"]
    for label, name in HISTORIES:
        path = RESULTS / "histories" / f"{name}.h5"
        if not source(path).exists():
            continue
        with h5py.File(source(path), "r") as fh:
            val = fh["history/val_loss"][:]
            lr = fh["history/lr"][:]
            stopped = bool(fh.attrs.get("stopped", False))
            baseline = float(fh.attrs["mean_predictor_mse"])
            n_train, n_test = int(fh.attrs["n_train"]), int(fh.attrs["n_test"])
        shown = " ".join(f"{v:.4f}" for v in val[:12]) + (" ..." if len(val) > 12 else "")
        drops = [i + 1 for i in range(1, len(lr)) if lr[i] < lr[i - 1]]
        best = f"{val.min():.5f} (epoch {int(val.argmin()) + 1}" + (
            f"; lr ÷ 10 after epochs {', '.join(str(d - 1) for d in drops)})" if drops else ")")
        lines.append(f"| {label} | {n_train + n_test:,} ({n_test:,}) | {shown} | {baseline:.3f} | "
                     f"{best} | {'after ' + str(len(val)) + ' epochs' if stopped else 'no'} |")
    return lines


#: The locators measured against the issue's targets: (results folder, label).
TARGET_LOCATORS = (
    ("cube_only", "cube-only ResNet64"),
    ("anyobject_textured", "zoo model, 9 fixations"),
    ("anyobject_textured_fix25", "zoo model, 25 fixations per frame"),
    ("anyobject_stereo", "zoo model, 25 fixations, stereo"),
)


def targets() -> list[str]:
    """The issue's targets against what each any-object locator measured (100 x 5 protocol)."""
    present = [(name, label) for name, label in TARGET_LOCATORS
               if source(RESULTS / name / "objects.h5").exists()] or list(TARGET_LOCATORS[:1])
    lines = ["| target (any-object locator) | wanted | " + " | ".join(
        f"{label}: measured, met" for _, label in present) + " |",
        "| --- | --- |" + " --- |" * len(present)]

    def verdict(measured: str | None, ok: bool | None) -> str:
        return f"{measured or '(not run)'}, {'-' if ok is None else ('yes' if ok else '**no**')}"

    def row(label: str, wanted: str, cells: list[str]) -> None:
        lines.append(f"| {label} | {wanted} | " + " | ".join(cells) + " |")

    for group in ("random-test", "duck", "teddy"):
        cells = []
        for name, _ in present:
            m = group_metrics(RESULTS / name / "objects.h5", group)
            cells.append(verdict(cell(m) if m else None, None if m is None else
                                 m["success_rate"] >= 0.9 and m["mean_reward"] >= -0.25))
        row(f"unseen: {group}, default table", ">= 90% centred, reward >= -0.25", cells)
    cells = []
    for name, _ in present:
        m = group_metrics(RESULTS / name / "objects.h5", "cube")
        cells.append(verdict(cell(m) if m else None, None if m is None else
                             m["mean_reward"] >= -0.18))
    row("the paper's blue cube", "reward >= -0.18", cells)
    for group in ("random-test", "cube"):
        cells = []
        for name, _ in present:
            m = group_metrics(RESULTS / name / "tables.h5", group)
            cells.append(verdict(cell(m) if m else None, None if m is None else
                                 m["success_rate"] >= 0.8))
        row(f"unseen tables: {group}", ">= 80% centred", cells)
    cells = []
    for name, _ in present:
        path = RESULTS / "vision" / f"{SAME_NETWORK.get(name, name)}_test_random_test.h5"
        m = read(path)[0] if source(path).exists() else None
        cells.append(verdict(None if m is None else f"{m['mae']:.4f} ({m['n']} images)",
                             None if m is None else m["mae"] <= 0.03))
    row("held-out random-test images: mean abs (u, v) error", "<= 0.03", cells)
    return lines


def stereo_probe() -> list[str]:
    """How the stereo locator's settings were chosen (a probe of the stereo evaluation, its
    script in the git history: scripts/anyobject_stereo_probe.py), on trained shapes and
    training tables."""
    path = RESULTS / "stereo_probe.json"
    if not source(path).exists():
        return []
    probe = json.loads(source(path).read_text())
    ways = list(next(iter(probe["tables"].values()))["first"])
    lines = [f"| random-train, {probe['episodes']} frames of each kind, {probe['fixations']} "
             "fixations | " + " | ".join(ways) + " |", "| --- |" + " --- |" * len(ways)]
    for table, kinds in probe["tables"].items():
        first, centred = kinds["first"], kinds["centred"]
        lines.append(f"| {table} table, first frames: mean abs du + dv, share within 0.1 | "
                     + " | ".join(f"{first[w]['mean_abs_uv_sum']:.3f}, "
                                  f"{first[w]['within_0.1']:.0%}" for w in ways) + " |")
        lines.append(f"| {table} table, camera over the object: share centred (abs du, dv "
                     "< 0.05) | " + " | ".join(f"{centred[w]['within_tolerance']:.0%}"
                                               for w in ways) + " |")
    return lines


def markdown() -> str:
    by_texture = tables_by_texture()
    probe = stereo_probe()
    return "\n".join([made_by(EXPERIMENT), "", *targets(), "", *histories(), "", *tablev(), "",
                      *(by_texture + [""] if by_texture else []), *(probe + [""] if probe else []),
                      *two_objects(), "", *vision()])


def figure_locators() -> list[tuple[str, str]]:
    """The locators the figure draws: the table's, those with closed-loop evaluations."""
    return [(name, label) for name, label in LOCATORS if source(RESULTS / name).is_dir()]


def figure() -> None:
    """Bar chart of the Table V comparison: episodes centred and mean reward by row and locator."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    labels = [label.replace("**", "") for label, _, _ in ROWS]
    fig, axes = plt.subplots(1, 2, figsize=(12, 7), sharey=True, layout="constrained")
    y = np.arange(len(ROWS))
    drawn = figure_locators()
    height = 0.8 / len(drawn)
    for k, (name, locator) in enumerate(drawn):
        found = [group_metrics(RESULTS / name / file, group) for _, file, group in ROWS]
        centred = [np.nan if m is None else 100 * m["success_rate"] for m in found]
        reward = [np.nan if m is None else m["mean_reward"] for m in found]
        spread = [0 if m is None else m["std_reward"] for m in found]
        offset = y + (k - (len(drawn) - 1) / 2) * height
        axes[0].barh(offset, centred, height, label=locator.replace("`", ""))
        axes[1].barh(offset, reward, height, xerr=spread, error_kw={"lw": 0.6})
    axes[0].set_xlabel("episodes centred (%)")
    axes[0].set_xlim(0, 100)
    axes[0].axvline(90, color="grey", lw=0.6, ls="--")
    axes[1].set_xlabel("mean episode reward ± std (dashed: paper, -0.200)")
    axes[1].axvline(-0.2, color="grey", lw=0.6, ls="--")
    axes[0].set_yticks(y, labels)
    axes[0].invert_yaxis()
    fig.legend(loc="outside lower center", fontsize=8, ncol=2)
    fig.suptitle("Any object: the zoo's dynamics agent steered by each locator "
                 "(100 episodes x 5 steps per row, same seeds)")
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)
    print(f"wrote {FIGURE}")


from retinakit.report import centre_probe  # noqa: E402 - the section's second block

BLOCKS = (Block("anyobject tables", markdown, figure), *centre_probe.BLOCKS)
