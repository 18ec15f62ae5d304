"""Fig. 8 on every seed (issue #58): the paper's three states, the same seeds 0, 1, 2 for each,
Table V of every seed's final agent and of its best snapshot, the targets, and what the
training diagnostics show around each late collapse.

The low state's seeds are experiments/algos.yaml's DDPG runs (the same configuration as
fig8.yaml's features runs, one seed per run: results/algos/); the features states' are
fig8.yaml's (results/fig8/training_NAME.json, one record of three seeds, with the diagnostics
rows train-agent keeps; tablev[_best]_NAME_seedS.h5). Every number printed comes from those
files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retinakit.report.blocks import FIGURES, ROOT, read_evaluation

SEEDS = (0, 1, 2)
FIG8 = ROOT / "results" / "fig8"
ALGOS = ROOT / "results" / "algos"
#: The picture of the largest late drop's diagnostics.
COLLAPSE_FIGURE = FIGURES / "fig8_collapse.png"
#: (name, label) of the paper's three states, in its Fig. 8 legend's order.
STATES = (
    ("dynamics", "low state (u, v, x, y)"),
    ("features_resnet64_retina", "ResNet64 features + (x, y) (zoo `resnet64_retina`)"),
    ("features_resnet128_retina",
     "ResNet128 features + (x, y) (zoo `resnet128_retina`, `--precise-bn`)"),
)
#: The agents Table V is run on: each seed's at the end of training, and its best snapshot
#: (its best noiseless evaluation during training: SB3 EvalCallback's best_model).
KINDS = (("final", "final agent"), ("best", "best snapshot"))
#: Issue #58's targets: every features agent at least this reward and centred rate, and the
#: mean over seeds within this fraction of the low state's (the same seeds, the same kind).
TARGET_REWARD, TARGET_CENTRED, TARGET_OF_LOW = -0.20, 0.95, 0.25
#: A seed's curve "collapses" late when its last point lies this far below its best point
#: (reward per episode; the curves' points are means of 20 noiseless episodes).
COLLAPSE_DROP = 0.25
#: The curves' first points are exploration before the first updates: not a best point.
SETTLED_FROM = 10_000
#: Diagnostics compared between a collapsing seed's best point and its end.
SHOWN = (("q_mean", "Q(s, a)", ".3f"), ("critic_loss", "critic loss", ".4f"),
         ("action_abs_mean", "|mu(s)|", ".3f"),
         ("action_clamp_fraction", "actions at the clamp", ".1%"),
         ("critic_grad_norm_max", "critic gradient norm (max)", ".3g"),
         ("actor_grad_norm_max", "actor gradient norm (max)", ".3g"),
         ("obs_clip_fraction", "state components at the normaliser's clip", ".2%"),
         ("features_std", "features' spread across states", ".3f"))


def _evaluation_path(name: str, kind: str, seed: int) -> Path:
    prefix = "tablev_best_" if kind == "best" else "tablev_"
    if name == "dynamics":
        return ALGOS / f"{prefix}ddpg_seed{seed}.h5"
    return FIG8 / f"{prefix}{name}_seed{seed}.h5"


def state_run(name: str) -> dict | None:
    """One state on :data:`SEEDS`: ``steps``, ``rewards`` (seeds x curve points), ``walls`` (s),
    ``diagnostics`` (per seed, or None) and ``tablev`` (kind -> per-seed metrics or None);
    None until every seed was trained."""
    from retinakit.report.fig8 import read_training

    if name == "dynamics":
        records = [read_training(ALGOS / f"training_ddpg_seed{s}.json") for s in SEEDS]
        if any(r is None for r in records):
            return None
        seeds = [(f"seed_{s}", r) for s, r in zip(SEEDS, records, strict=True)]
        rewards = [r["curve"]["rewards"][0] for r in records]
    else:
        record = read_training(FIG8 / f"training_{name}.json")
        if record is None or [f"seed_{s}" for s in SEEDS] != list(record["seeds"]):
            return None
        seeds = [(key, record) for key in record["seeds"]]
        rewards = record["curve"]["rewards"]
    steps = seeds[0][1]["curve"]["steps"]
    tablev = {}
    for kind, _ in KINDS:
        found = [read_evaluation(_evaluation_path(name, kind, s)) for s in SEEDS]
        tablev[kind] = [None if ev is None else {**ev["metrics"], "id": ev["id"]} for ev in found]
    if not any(m for metrics in tablev.values() for m in metrics):
        return None  # a record from before the per-seed evaluations (fig8.RUNS reports it)
    return {
        "steps": np.asarray(steps), "rewards": np.asarray(rewards, dtype=np.float64),
        "walls": [r["seeds"][key]["wall_s"] for key, r in seeds],
        "diagnostics": [(r.get("diagnostics") or {}).get(key) for key, r in seeds],
        "tablev": tablev,
    }


def _cell(m: dict | None) -> str:
    return "-" if m is None else f"{m['mean_reward']:.3f}, {m['success_rate']:.0%}"


def over_seeds(metrics: list[dict | None]) -> tuple[np.ndarray, np.ndarray] | None:
    """The Table V rewards and centred rates of a list of seeds' metrics (None where one is
    missing)."""
    if any(m is None for m in metrics):
        return None
    return (np.array([m["mean_reward"] for m in metrics]),
            np.array([m["success_rate"] for m in metrics]))


def table() -> list[str]:
    """Table V of every seed and kind, and the mean ± std over seeds."""
    head = " | ".join(f"seed {s}" for s in SEEDS)
    lines = [f"| state | agent (Table V, 100 episodes x 5 steps: reward, centred) | {head} | "
             "reward, mean ± std over seeds | centred, mean over seeds | wall time per seed |",
             "| --- | --- | " + " | ".join("---" for _ in SEEDS) + " | --- | --- | --- |"]
    for name, label in STATES:
        run = state_run(name)
        if run is None:
            lines.append(f"| {label} | (not run on seeds {', '.join(map(str, SEEDS))}) | "
                         + " | ".join("" for _ in SEEDS) + " | | | |")
            continue
        walls = ", ".join(f"{w / 60:.0f}" for w in run["walls"]) + " min"
        for kind, kind_label in KINDS:
            metrics = run["tablev"][kind]
            cells = " | ".join(_cell(m) for m in metrics)
            over = over_seeds(metrics)
            mean = ("-" if over is None else
                    f"{over[0].mean():.3f} ± {over[0].std():.3f} | {over[1].mean():.0%}")
            if over is None:
                mean += " | -"
            if kind == "best" and all(m is not None for m in metrics):
                kind_label += " (at " + ", ".join(f"{m['snapshot_step'] // 1000}k"
                                                  for m in metrics) + ")"
            lines.append(f"| {label} | {kind_label} | {cells} | {mean} | "
                         f"{walls if kind == 'final' else ''} |")
    return lines


def targets() -> list[str]:
    """Issue #58's targets, per features state and kind of agent."""
    low = state_run("dynamics")
    lines = [f"| target (issue #58), {len(SEEDS)} seeds | agent | every seed >= {TARGET_REWARD} "
             f"and >= {TARGET_CENTRED:.0%} centred (worst seed) | mean over seeds within "
             f"{TARGET_OF_LOW:.0%} of the low state's | met |", "| --- | --- | --- | --- | --- |"]
    for name, label in STATES[1:]:
        run = state_run(name)
        for kind, kind_label in KINDS:
            over = None if run is None else over_seeds(run["tablev"][kind])
            low_over = None if low is None else over_seeds(low["tablev"][kind])
            if over is None or low_over is None:
                lines.append(f"| {label} | {kind_label} | (not measured) | | |")
                continue
            rewards, centred = over
            each = bool((rewards >= TARGET_REWARD).all() and (centred >= TARGET_CENTRED).all())
            worst = int(np.argmin(rewards - 10 * (centred < TARGET_CENTRED)))
            low_mean = low_over[0].mean()
            gap = (low_mean - rewards.mean()) / abs(low_mean)
            ok = each and gap <= TARGET_OF_LOW
            lines.append(f"| {label} | {kind_label} | {'yes' if each else 'no'} (seed "
                         f"{SEEDS[worst]}: {rewards[worst]:.3f}, {centred[worst]:.0%}) | "
                         f"{rewards.mean():.3f} against {low_mean:.3f}: {gap:+.0%} | "
                         f"{'yes' if ok else '**no**'} |")
    return lines


def collapses() -> list[dict]:
    """Every seed (of every state) whose curve's last point lies :data:`COLLAPSE_DROP` or more
    below its best settled point: state, seed, best and last points and their steps."""
    found = []
    for name, label in STATES:
        run = state_run(name)
        if run is None:
            continue
        settled = run["steps"] >= SETTLED_FROM
        for i, seed in enumerate(SEEDS):
            rewards = run["rewards"][i]
            best = int(np.flatnonzero(settled)[np.argmax(rewards[settled])])
            drop = rewards[best] - rewards[-1]
            found.append({"name": name, "label": label, "seed": seed, "index": i,
                          "best_step": int(run["steps"][best]), "best": float(rewards[best]),
                          "last": float(rewards[-1]), "drop": float(drop),
                          "collapsed": bool(drop >= COLLAPSE_DROP),
                          "diagnostics": run["diagnostics"][i]})
    return found


def _at(diagnostics: dict, column: str, step: int) -> float | None:
    """A diagnostics column's value in the row at or just before ``step``."""
    steps = np.asarray(diagnostics["steps"])
    rows = np.flatnonzero(steps <= step)
    if not rows.size:
        return None
    value = diagnostics[column][int(rows[-1])]
    return None if value is None else float(value)


def findings() -> list[str]:
    """Per seed: its best and last curve points; for each late collapse, the diagnostics at its
    best point against the end of training."""
    seeds = collapses()
    if not seeds:
        return []
    lines = ["Every seed's curve (noiseless evaluations, 20 episodes each), from "
             f"{SETTLED_FROM:,} steps on: its best point and its last one; a drop of "
             f"{COLLAPSE_DROP} or more is counted as a late collapse.", ""]
    for name, label in STATES:
        mine = [c for c in seeds if c["name"] == name]
        if not mine:
            continue
        parts = [f"seed {c['seed']} best {c['best']:.3f} at {c['best_step'] // 1000}k, last "
                 f"{c['last']:.3f}{' (**collapse**)' if c['collapsed'] else ''}" for c in mine]
        lines.append(f"- {label}: {'; '.join(parts)}.")
    lines.append("")
    fallen = [c for c in seeds if c["collapsed"] and c["diagnostics"]]
    if not any(c["collapsed"] for c in seeds):
        lines += [f"No seed of these runs collapsed late (no drop of {COLLAPSE_DROP} or more "
                  "from its best point to its last).", ""]
    elif not fallen:
        lines += ["(The runs that collapsed were trained by a retinakit that kept no "
                  "diagnostics.)", ""]
    for c in fallen:
        end = c["diagnostics"]["steps"][-1]
        cells = []
        for column, what, fmt in SHOWN:
            a, b = _at(c["diagnostics"], column, c["best_step"]), _at(c["diagnostics"], column, end)
            if a is None or b is None:
                continue
            cells.append(f"{what} {a:{fmt}} -> {b:{fmt}}")
        lines += [f"- {c['label']}, seed {c['seed']}, at its best point ({c['best_step']:,} "
                  f"steps) and at the end ({end:,}): {'; '.join(cells)}.", ""]
    return lines


def figure() -> None:
    """The learning curve and diagnostics of the seed with the largest late drop (all of its
    run), into :data:`COLLAPSE_FIGURE`."""
    seeds = [c for c in collapses() if c["diagnostics"]]
    if not seeds:
        return
    from retinakit.agent.diagnostics import plot_diagnostics_table

    worst = max(seeds, key=lambda c: c["drop"])
    run = state_run(worst["name"])
    table = {**worst["diagnostics"], "curve_steps": run["steps"],
             "curve_rewards": run["rewards"][worst["index"]]}
    title = f"{worst['label'].replace('`', '')}, seed {worst['seed']}"
    plot_diagnostics_table(table, COLLAPSE_FIGURE, title=title)
    print(f"wrote {COLLAPSE_FIGURE}")


def picture() -> list[str]:
    if not any(c["diagnostics"] for c in collapses()):
        return []
    worst = max((c for c in collapses() if c["diagnostics"]), key=lambda c: c["drop"])
    return [f"The largest drop, {worst['label']} seed {worst['seed']} ({worst['best']:.3f} at "
            f"{worst['best_step'] // 1000}k to {worst['last']:.3f}), with its diagnostics "
            "(`retinakit inspect AGENT --diagnostics d.png` draws any agent's):", "",
            f"![Fig. 8 diagnostics]({COLLAPSE_FIGURE.relative_to(ROOT)})", ""]


def curves() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(label, steps, seeds x points) of each state run on every seed, for Fig. 8."""
    found = []
    for name, label in STATES:
        run = state_run(name)
        if run is not None:
            found.append((label, run["steps"], run["rewards"]))
    return found


def markdown() -> list[str]:
    return [*table(), "", *targets(), "", *findings(), *picture()]


def summary_cell(name: str, kind: str) -> str:
    """Table V of a state over :data:`SEEDS` (one ``kind`` of agent) in a few words."""
    run = state_run(name)
    over = None if run is None else over_seeds(run["tablev"][kind])
    if over is None:
        return "(not run on every seed)"
    return (f"{over[0].mean():.3f} ± {over[0].std():.3f} over {len(SEEDS)} seeds, "
            f"{over[1].mean():.0%} centred")
