"""The report of ``experiments/fig8.yaml``: DDPG on ResNet features, its table and figure.

The experiment trains the agents (4 MB each, not shipped); :func:`extract` writes each one's
training record (the learning curves, per-seed wall times and update counts) into
results/fig8/training_NAME.json (shipped), beside the Table V evaluations
results/fig8/tablev_NAME.h5. Every number printed comes from those files.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from retinakit.report import fig8_seeds
from retinakit.report.blocks import (
    FIGURES,
    ROOT,
    Block,
    made_by,
    plot_validation_loss,
    read_evaluation,
    source,
)

EXPERIMENT = "fig8.yaml"
RESULTS = ROOT / "results" / "fig8"
FIGURE = FIGURES / "fig8_curves.png"
#: The ResNet128 trainings drawn side by side: batch norm's lag at lr 0.01, and --precise-bn.
TRAINING_FIGURE = FIGURES / "fig8_resnet128_training.png"
#: (run name, label) of the states beyond the paper's three (those: :mod:`.fig8_seeds`, on
#: every seed), each one run once (its primary seed's Table V).
RUNS = (
    ("features_uv_resnet64_retina", "ResNet64 features + its (u, v) + (x, y)"),
    ("features_resnet64_retina_anyobject",
     "any-object ResNet64-coord features + (x, y) (zoo `resnet64_retina_anyobject`)"),
    ("features_resnet128_fp32",
     "ResNet128 features + (x, y), the zoo's earlier ResNet128 (without `--precise-bn`)"),
    ("features_std_resnet128_retina",
     "the same features standardised (`--standardise-features`) + (x, y)"),
)
#: The runs measured against the issue's features targets (the earlier ResNet128's).
TARGET_RUNS = ("features_resnet128_fp32", "features_std_resnet128_retina")


def training_record(agent_path: Path) -> dict:
    """The training record of one agent artifact (curve, seeds, wall times), as shipped."""
    import h5py

    with h5py.File(agent_path, "r") as fh:
        seeds = {name: {k: float(v) for k, v in fh["agents"][name].attrs.items()}
                 for name in fh["agents"]}
        record = {
            "agent": agent_path.name, "id": str(fh.attrs["id"]), "state": str(fh.attrs["state"]),
            "config": json.loads(fh.attrs["config"]), "seeds": seeds,
            "curve": {k: fh["curve"][k][()].tolist() for k in ("steps", "rewards", "mean", "std")},
        }
        has_diagnostics = "diagnostics" in fh
    if has_diagnostics:
        record["diagnostics"] = {name: _diagnostics_of(agent_path, name) for name in seeds}
    return record


def _diagnostics_of(agent_path: Path, seed_name: str) -> dict:
    """One seed's training diagnostics as JSON lists (5 significant digits, None for NaN)."""
    import math

    from retinakit.agent.artifact import read_diagnostics
    from retinakit.agent.diagnostics import COLUMNS

    table = read_diagnostics(agent_path, int(seed_name.removeprefix("seed_")))
    out: dict = {"steps": [int(x) for x in table["steps"]], "best_step": table["best_step"]}
    for column in COLUMNS:
        out[column] = [None if not math.isfinite(x) else float(f"{x:.5g}")
                       for x in table[column]]
    return out


def extract(agent_path: Path, out_dir: Path = RESULTS) -> Path:
    """Write the training record of one agent artifact as ``out_dir/training_STEM.json``."""
    out = out_dir / f"training_{agent_path.stem}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(training_record(agent_path), indent=1) + "\n")
    print(f"wrote {out}")
    return out


def read_training(record: Path) -> dict | None:
    """The training record shipped as ``record`` (``DIR/training_STEM.json``), or, where the
    run being reported trained that agent (``DIR/STEM.h5`` under its out_dir: the agents are
    not shipped), the record of the run's own agent."""
    agent = source(record.parent / (record.stem.removeprefix("training_") + ".h5"))
    if agent.exists():
        return training_record(agent)
    path = source(record)
    return json.loads(path.read_text()) if path.exists() else None


def training(name: str) -> dict | None:
    return read_training(RESULTS / f"training_{name}.json")


def table() -> list[str]:
    lines = ["| more states (Table V of the primary seed, 100 episodes x 5 steps) | seeds | steps "
             "| episode reward | centred | final error | last curve point, mean ± std over seeds "
             "| wall time per seed | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, label in RUNS:
        run, ev = training(name), read_evaluation(RESULTS / f"tablev_{name}.h5")
        if run is None or ev is None:
            continue
        m, seeds = ev["metrics"], run["seeds"]
        walls = ", ".join(f"{s['wall_s'] / 60:.1f}" for s in seeds.values())
        steps = int(max(s["steps"] for s in seeds.values()))
        last = f"{run['curve']['mean'][-1]:.3f}"
        last += f" ± {run['curve']['std'][-1]:.3f}" if len(seeds) > 1 else " (one seed)"
        lines.append(
            f"| {label} | {len(seeds)} | {steps:,} | {m['mean_reward']:.3f} ± "
            f"{m['std_reward']:.3f} | {m['success_rate']:.0%} | {m['final_error_px_mean']:.1f} px "
            f"| {last} | {walls} min "
            f"| `{ev['id']}` |")
    return lines


def targets() -> list[str]:
    """The earlier ResNet128's runs against issue #58's targets: the low state's reference is
    its mean over seeds (:mod:`.fig8_seeds`), the same kind of agent."""
    low = fig8_seeds.state_run("dynamics")
    lines = ["| the earlier ResNet128's runs: target (issue #58) | wanted | measured | met |",
             "| --- | --- | --- | --- |"]
    for name, label in RUNS:
        if name not in TARGET_RUNS:
            continue
        for prefix, kind in (("tablev_", "final"), ("tablev_best_", "best")):
            ev = read_evaluation(RESULTS / f"{prefix}{name}.h5")
            over = None if low is None else fig8_seeds.over_seeds(low["tablev"][kind])
            if ev is None or over is None:
                continue
            row = label if kind == "final" else (
                f"{label}: its best snapshot ({ev['metrics']['snapshot_step']:,} steps)")
            lines.append(_target_row(row, ev["metrics"], float(over[0].mean())))
    return lines if len(lines) > 2 else []


def _target_row(label: str, m: dict, low_reward: float) -> str:
    """One row of the targets table: Table V metrics ``m`` against the low state's mean reward."""
    reward, centred, of_low = (fig8_seeds.TARGET_REWARD, fig8_seeds.TARGET_CENTRED,
                               fig8_seeds.TARGET_OF_LOW)
    gap = (low_reward - m["mean_reward"]) / abs(low_reward)
    ok = m["mean_reward"] >= reward and m["success_rate"] >= centred and gap <= of_low
    return (f"| {label} | >= {reward}, >= {centred:.0%} centred, within {of_low:.0%} of the low "
            f"state | {m['mean_reward']:.3f}, {m['success_rate']:.0%}, {gap:+.0%} against "
            f"{low_reward:.3f} | {'yes' if ok else '**no**'} |")


def best_snapshots() -> list[str]:
    """Table V of the primary seed's best snapshot (its agent at its best curve point, kept by
    train-agent; `evaluate --snapshot best`) for each run that has one evaluated."""
    rows = []
    for name, label in RUNS:
        ev = read_evaluation(RESULTS / f"tablev_best_{name}.h5")
        if ev is None:
            continue
        m = ev["metrics"]
        rows.append(f"| {label} | {m['snapshot_step']:,} | {m['mean_reward']:.3f} ± "
                    f"{m['std_reward']:.3f} | {m['success_rate']:.0%} | "
                    f"{m['final_error_px_mean']:.1f} px | `{ev['id']}` |")
    if not rows:
        return []
    return ["| state: the primary seed's best snapshot (its agent at its best curve point) "
            "| its step | episode reward | centred | final error | evaluation |",
            "| --- | --- | --- | --- | --- | --- |", *rows, ""]


#: The ResNets whose features the agents take: (label, Fig. 4's test evaluation, Table V
#: evaluation with the network as the dynamics agent's locator, its group there or None).
NETWORKS = (
    ("ResNet64 (zoo `resnet64_retina`)", "zoo/vision_resnet64_retina.h5",
     "anyobject/cube_only/objects.h5", "cube"),
    ("ResNet128 (zoo `resnet128_retina`): the ResNet64's data, fp32, batch norm's statistics "
     "re-estimated from 100 training batches before each validation (`--precise-bn 100`)",
     "zoo/vision_resnet128_retina.h5",
     "zoo/tablev_resnet128_retina.h5", None),
    ("ResNet128 on the same data, fp32, without `--precise-bn`, 20 epochs (the zoo's earlier "
     "`resnet128_retina`)", "resnet128/fp32_vision_test.h5", "resnet128/fp32_tablev.h5", None),
)


#: The network behind each features run: its Fig. 4 test evaluation in :data:`NETWORKS`.
NETWORK_OF = {
    "features_resnet128_fp32": "resnet128/fp32_vision_test.h5",
    "features_std_resnet128_retina": "resnet128/fp32_vision_test.h5",
}
#: The findings ignore the curves' first points (exploration before the first updates).
SETTLED_FROM = 10_000


def locator_metrics(test: str) -> dict | None:
    """Table V metrics of the network of :data:`NETWORKS` whose test evaluation is ``test``,
    run as the dynamics agent's locator."""
    for _, test_path, tablev, group in NETWORKS:
        if test_path != test:
            continue
        loop = read_evaluation(RESULTS.parent / tablev)
        if loop is None:
            return None
        m = loop["metrics"]
        return next(r for r in m["by_group"] if r["object"] == group) if group else m
    return None


def findings() -> list[str]:
    """What the prose reads off the curves, per run: the range, mean and median of its seeds'
    curves once settled (the median is not moved by a seed's collapse), each seed's best and
    last point, and its Table V beside its network's own as the dynamics agent's locator."""
    lines = []
    for name, label in RUNS:
        run, ev = training(name), read_evaluation(RESULTS / f"tablev_{name}.h5")
        if run is None or ev is None:
            continue
        steps = run["curve"]["steps"]
        settled = [i for i, step in enumerate(steps) if step >= SETTLED_FROM]
        points = [seed[i] for seed in run["curve"]["rewards"] for i in settled]
        mean, median = sum(points) / len(points), statistics.median(points)
        per_seed = []
        for seed_name, rewards in zip(run["seeds"], run["curve"]["rewards"], strict=True):
            best = max(settled, key=lambda i: rewards[i])
            per_seed.append(f"{seed_name.replace('_', ' ')} best {rewards[best]:.3f} at "
                            f"{steps[best] // 1000}k, last {rewards[-1]:.3f}")
        m = ev["metrics"]
        line = (f"- {label}: from {SETTLED_FROM:,} steps on, its seeds' points lie between "
                f"{min(points):.3f} and {max(points):.3f} (mean {mean:.3f}, median {median:.3f}); "
                f"{'; '.join(per_seed)}. Table V: {m['mean_reward']:.3f} ± {m['std_reward']:.3f}, "
                f"{m['success_rate']:.0%} centred")
        network = locator_metrics(NETWORK_OF[name]) if name in NETWORK_OF else None
        if network is not None:
            line += (f"; its ResNet as the dynamics agent's locator: "
                     f"{network['mean_reward']:.3f} ± {network['std_reward']:.3f}, "
                     f"{network['success_rate']:.0%} centred")
        lines.append(line + ".")
    head = ["Read off the curves (each seed's noiseless evaluations during training):", ""]
    return [*head, *lines, ""] if lines else []


def networks() -> list[str]:
    """The feature extractors themselves: their error on Fig. 4's test set and as locators."""
    lines = ["| network behind the features | its training file (rows) | best epoch | test MSE "
             "(Fig. 4's test set) | mean abs (u, v) error | as the dynamics agent's locator "
             "(Table V) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for label, test, tablev, group in NETWORKS:
        ev, loop = read_evaluation(RESULTS.parent / test), read_evaluation(RESULTS.parent / tablev)
        if ev is None or loop is None:
            continue
        m, lm = ev["metrics"], loop["metrics"]
        if group is not None:
            lm = next(r for r in lm["by_group"] if r["object"] == group)
        # evaluations made since train-vision recorded it also say how many epochs ran
        best = (f"{m['best_epoch']} of {m['epochs_done']}" if m.get("epochs_done")
                else str(m["best_epoch"]))
        lines.append(f"| {label} | {m['split_rows']:,} | {best} | {m['mse']:.5f} | "
                     f"{m['mae']:.4f} | "
                     f"{lm['mean_reward']:.3f} ± {lm['std_reward']:.3f}, "
                     f"{lm['success_rate']:.0%} centred |")
    return lines


#: A probe's measurement on the zoo's earlier ResNet128 (the networks table's reason for a run
#: with ``--precise-bn``; its script is in the git history: scripts/batchnorm_lag.py).
BATCHNORM_LAG = ROOT / "results" / "batchnorm_lag" / "resnet128_lr0.01.json"


def batchnorm_lag() -> list[str]:
    """Held-out MSE of the zoo's earlier ResNet128 trained on at lr 0.01: with batch norm's running
    averages (what validation used), re-estimated statistics and each batch's own."""
    path = source(BATCHNORM_LAG)
    if not path.exists():
        return []
    found = json.loads(path.read_text())
    c = found["config"]
    lines = [f"| the zoo's earlier ResNet128 after N more batches at lr {c['lr']:g} | train loss | "
             f"held-out MSE ({c['held_out']:,} images): batch norm's running averages | "
             f"re-estimated from {c['reestimate']} training batches | each batch's own "
             "statistics |", "| --- | --- | --- | --- | --- |"]
    for row in found["rows"]:
        train = "" if row["train_loss"] is None else f"{row['train_loss']:.5f}"
        lines.append(f"| {row['batches']} | {train} | {row['running_averages']:.5f} | "
                     f"{row['reestimated']:.5f} | {row['batch_statistics']:.5f} |")
    return [*lines, ""]


#: (label, the Fig. 4 evaluation under results/ that carries the model's training history) of
#: the ResNet128 runs on the zoo ResNet64's data, drawn in :data:`TRAINING_FIGURE`.
TRAINING_CURVES = (
    ("zoo `resnet128_retina`: `--precise-bn 100`", "zoo/vision_resnet128_retina.h5"),
    ("earlier zoo ResNet128: batch norm's running averages", "resnet128/fp32_vision_test.h5"),
)


def training_histories() -> list[tuple[str, dict]]:
    """(label, training history) of each :data:`TRAINING_CURVES` run whose evaluation has it."""
    found = []
    for label, path in TRAINING_CURVES:
        ev = read_evaluation(RESULTS.parent / path, history=True)
        if ev is not None and ev.get("history", {}).get("epoch"):
            found.append((label, ev["history"]))
    return found


def markdown() -> str:
    # figure() draws it from the same files
    drawn = fig8_seeds.curves() or any(training(name) for name, _ in RUNS)
    picture = [f"![Fig. 8]({FIGURE.relative_to(ROOT)})", ""] if drawn else []
    if training_histories():  # training_figure() draws it from the same files
        picture += [f"![ResNet128 training]({TRAINING_FIGURE.relative_to(ROOT)})", ""]
    return "\n".join(["", made_by(EXPERIMENT), "", *fig8_seeds.markdown(), *table(), "",
                      *best_snapshots(), *targets(), "", *networks(), "", *findings(),
                      *batchnorm_lag(), *picture])


def training_figure() -> None:
    """The ResNet128 runs' losses by epoch: validation (a dot at each learning-rate drop) and,
    thin, training. With batch norm's running averages the validation loss jumps at lr 0.01
    while the training loss falls; with --precise-bn it follows the training loss."""
    found = training_histories()
    if not found:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    for (label, history), style in zip(found, ("-", "--", ":"), strict=False):
        label = label.replace("`", "")
        line = plot_validation_loss(ax, history, linestyle=style, label=f"{label}: validation")
        ax.plot(history["epoch"], history["train_loss"], linestyle=style, linewidth=0.8,
                alpha=0.6, color=line.get_color(), label=f"{label}: training")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE")
    ax.set_title("ResNet128 on the cube data, fp32 (dots: the first epoch at each lower "
                 "learning rate)", fontsize=10)
    ax.legend(fontsize=7)
    TRAINING_FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(TRAINING_FIGURE, dpi=110)
    plt.close(fig)
    print(f"wrote {TRAINING_FIGURE}")


def figure() -> None:
    """Fig. 8: mean noiseless episode reward against steps, ± std over seeds, per state; and
    :func:`training_figure`."""
    training_figure()
    fig8_seeds.figure()
    paper = fig8_seeds.curves()
    if not paper and not any(training(name) for name, _ in RUNS):
        return  # nothing trained yet
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    drawn = [(label, steps, rewards.mean(axis=0), rewards.std(axis=0), len(rewards))
             for label, steps, rewards in paper]
    for name, label in RUNS:
        run = training(name)
        if run is not None:
            drawn.append((label, np.asarray(run["curve"]["steps"]),
                          np.asarray(run["curve"]["mean"]), np.asarray(run["curve"]["std"]),
                          len(run["seeds"])))
    for label, steps, mean, std, n in drawn:
        seeds = f"{n} seeds" if n > 1 else "one seed"
        (line,) = ax.plot(steps, mean, label=f"{label.replace('`', '')} ({seeds})")
        if n > 1:
            ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("training steps")
    ax.set_ylabel("mean noiseless episode reward")
    ax.set_title("Fig. 8: DDPG on the low state and on ResNet features (± std over seeds)")
    ax.legend(fontsize=7)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)
    print(f"wrote {FIGURE}")


BLOCKS = (Block("fig8 tables", markdown, figure),)
