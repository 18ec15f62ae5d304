"""The report of issue #57's comparison: ``train-agent --algo ddpg|td3|sac`` on the low state.

It reads results/algos/ (made by experiments/algos.yaml): each run's training record
(``training_ALGO_seedS.json``: config, curve, wall time; written from the agent by
:func:`retinakit.report.fig8.extract`, the 11 MB agents themselves are not shipped) and its
Table V evaluations (``tablev_ALGO_seedS.h5``: the final agent, ``tablev_best_ALGO_seedS.h5``:
its best noiseless-evaluation snapshot), and prints, for every run, its Table V, its curve's last
and best points and the range of its points from 10k steps on; then each algorithm's Table V over
its seeds against DDPG's spread; and draws the curves (mean ± std over the seeds) into
docs/results/algos_curves.png. Until results/algos/ holds a run, its RESULTS.md block is empty.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from retinakit.report.blocks import FIGURES, ROOT, Block, read_evaluation, source_glob
from retinakit.report.fig8_seeds import over_seeds

RUNS = ROOT / "results" / "algos"
EXPERIMENT = "algos.yaml"
FIGURE = FIGURES / "algos_curves.png"
SETTLED_FROM = 10_000
#: The algorithm the others are measured against (the paper's, train-agent's default).
REFERENCE = "ddpg"


def _record(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """A training record's curve steps, its one seed's rewards (1 x points) and wall time (s)
    (the run's own agent where the run being reported trained it)."""
    from retinakit.report.fig8 import read_training

    run = read_training(path)
    (seed,) = run["seeds"].values()
    return (np.asarray(run["curve"]["steps"]), np.asarray(run["curve"]["rewards"]),
            float(seed["wall_s"]))


def _tablev(path: Path) -> tuple[str, dict | None]:
    ev = read_evaluation(path)
    if ev is None:
        return "(not evaluated)", None
    m = ev["metrics"]
    return (f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}, {m['success_rate']:.0%} "
            f"(`{ev['id']}`)"), m


def _row(label: str, steps: np.ndarray, rewards: np.ndarray, final: str, best: str,
         wall: str) -> str:
    points = rewards[:, steps >= SETTLED_FROM]
    spread = (f"{points.min():.3f} .. {points.max():.3f} (median {np.median(points):.3f})"
              if points.size else f"- (shorter than {SETTLED_FROM:,} steps)")
    return (f"| {label} | {final} | {best} | {rewards[:, -1].mean():.3f} | "
            f"{rewards.max(axis=1).mean():.3f} | {spread} | {wall} |")


def record_files(runs: Path | None = None) -> list[Path]:
    """The training records of the comparison (``training_ALGO_seedS.json`` in :data:`RUNS`
    unless ``runs``)."""
    runs = RUNS if runs is None else runs
    agents = {f"training_{p.stem}.json" for p in source_glob(runs, "*_seed*.h5")
              if not p.name.startswith("tablev")}
    records = {p.name for p in source_glob(runs, "training_*_seed*.json")}
    return [runs / name for name in sorted(agents | records)]


def _name(record: Path) -> str:
    return record.stem.removeprefix("training_")


def curves(runs: Path | None = None) -> tuple[list[str], dict[str, list[np.ndarray]],
                                              dict[str, np.ndarray], dict[str, dict]]:
    """The per-run table's rows; each algorithm's per-seed curves and their steps; and each
    algorithm's Table V metrics per seed (``{"final": [...], "best": [...]}``)."""
    runs = RUNS if runs is None else runs
    lines = ["| run | Table V, final agent (100 episodes x 5 steps) | Table V, best snapshot "
             "| last curve point | best curve point | points from 10k on | wall time |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    by_algo: dict[str, list[np.ndarray]] = {}
    steps_of: dict[str, np.ndarray] = {}
    tablev: dict[str, dict] = {}
    for path in record_files(runs):
        name = _name(path)
        algo = name.split("_seed")[0]
        steps, rewards, wall = _record(path)
        by_algo.setdefault(algo, []).append(rewards[0])
        steps_of[algo] = steps
        final, final_m = _tablev(runs / f"tablev_{name}.h5")
        best, best_m = _tablev(runs / f"tablev_best_{name}.h5")
        got = tablev.setdefault(algo, {"final": [], "best": []})
        if final_m is not None:
            got["final"].append(final_m)
        if best_m is not None:
            got["best"].append(best_m)
        lines.append(_row(name, steps, rewards, final, best, f"{wall / 60:.1f} min"))
    return lines, by_algo, steps_of, tablev


def verdict(tablev: dict[str, dict]) -> list[str]:
    """Each algorithm's Table V over its seeds (mean ± std of the seeds' rewards, their
    centred rates) against the reference's: "within DDPG's spread or better" when its mean
    reward is at least DDPG's mean minus DDPG's standard deviation over seeds."""
    ref = tablev.get(REFERENCE, {})
    lines = ["| algorithm | agent | seeds | Table V reward, mean ± std over seeds | centred "
             "(each seed) | against DDPG's spread |", "| --- | --- | --- | --- | --- | --- |"]
    for algo in sorted(tablev, key=lambda a: (a != REFERENCE, a)):
        for which in ("final", "best"):
            metrics = tablev[algo][which]
            if not metrics:
                continue
            rewards, centred = over_seeds(metrics)
            text = f"{rewards.mean():.3f} ± {rewards.std():.3f}"
            rates = ", ".join(f"{c:.0%}" for c in centred)
            if algo == REFERENCE or not ref.get(which):
                against = "(the reference)" if algo == REFERENCE else "-"
            else:
                ref_rewards, _ = over_seeds(ref[which])
                floor = ref_rewards.mean() - ref_rewards.std()
                against = (f"{'within or better' if rewards.mean() >= floor else 'worse'} "
                           f"(DDPG {ref_rewards.mean():.3f} ± {ref_rewards.std():.3f}; "
                           f"{rewards.mean() - ref_rewards.mean():+.3f})")
            lines.append(f"| {algo} | {which} | {len(metrics)} | {text} | {rates} | {against} |")
    return lines


def markdown() -> str:
    """The section (heading included), or nothing while results/algos/ holds no run."""
    if not record_files():
        return ""
    lines, by_algo, steps_of, tablev = curves()
    return "\n".join([
        "## TD3, SAC and DDPG on the low state", "",
        "`train-agent --algo ddpg|td3|sac` on the dynamics state (u, v, x, y), 100k steps, seeds "
        "0, 1, 2, the Fig. 8 protocol (a curve point of 20 noiseless episodes every 5k steps); "
        "each run's final agent and its best snapshot evaluated by Table V's protocol (100 "
        "episodes x 5 steps, the same episodes for every row). `retinakit run "
        "experiments/algos.yaml` reruns it.", "",
        *verdict(tablev), "", *_observations(tablev, by_algo, steps_of), "", *lines, "",
        "Wall times are of one thread beside other jobs on this 2-core machine (they say what a "
        "run cost, not how fast each algorithm is: `retinakit bench agent --algo` times that).",
        "", f"![DDPG, TD3, SAC]({os.path.relpath(FIGURE, ROOT)})"])


def _observations(tablev: dict[str, dict], by_algo: dict[str, list[np.ndarray]],
                  steps_of: dict[str, np.ndarray]) -> list[str]:
    """What the tables show, in sentences whose numbers come from the same files."""
    if REFERENCE not in tablev or not tablev[REFERENCE]["final"]:
        return []
    out = []
    centred = [m["success_rate"] for got in tablev.values() for m in got["final"] + got["best"]]
    out.append(f"- Every agent centres: {min(centred):.0%} of episodes or more, final agents "
               "and best snapshots alike; the algorithms differ in how close they end (the "
               "reward), not in whether they centre.")
    ref = over_seeds(tablev[REFERENCE]["final"])[0].mean()
    for algo in sorted(by_algo, key=lambda a: (a != REFERENCE, a)):
        mean = np.asarray(by_algo[algo]).mean(axis=0)
        peak = int(np.argmax(mean))
        out.append(f"- {algo.upper()}'s mean curve peaks at {mean[peak]:.3f} "
                   f"({int(steps_of[algo][peak]):,} steps) and ends at {mean[-1]:.3f}: "
                   f"{mean[peak] - mean[-1]:.3f} lost late in training.")
    for algo in sorted(a for a in tablev if a != REFERENCE):
        final = over_seeds(tablev[algo]["final"])[0] if tablev[algo]["final"] else None
        best = over_seeds(tablev[algo]["best"])[0] if tablev[algo]["best"] else None
        if final is None or best is None:
            continue
        late = np.asarray(by_algo[algo])[:, steps_of[algo] >= 50_000]
        out.append(
            f"- {algo.upper()}: final agents {final.mean():.3f} against DDPG's {ref:.3f} "
            f"(seeds {', '.join(f'{r:.3f}' for r in final)}); its best snapshots "
            f"{best.mean():.3f}. From 50k steps on its curve points range "
            f"{late.min():.3f} .. {late.max():.3f} (DDPG "
            f"{np.asarray(by_algo[REFERENCE])[:, steps_of[REFERENCE] >= 50_000].min():.3f} .. "
            f"{np.asarray(by_algo[REFERENCE])[:, steps_of[REFERENCE] >= 50_000].max():.3f}).")
    return out


def figure() -> None:
    """The curves, mean ± std over each algorithm's seeds."""
    if not record_files():
        return
    _, by_algo, steps_of, _ = curves()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    for algo, seeds in sorted(by_algo.items()):
        data, steps = np.asarray(seeds), steps_of[algo]
        mean, std = data.mean(axis=0), data.std(axis=0)
        ax.plot(steps, mean, lw=1.5, label=f"{algo} ({len(seeds)} seed(s))")
        ax.fill_between(steps, mean - std, mean + std, alpha=0.2, lw=0)
    ax.set_xlabel("Timesteps")
    ax.set_ylabel("Mean episode reward (20 noiseless episodes)")
    ax.set_ylim(-1.0, 0.0)
    ax.set_title("dynamics state (oracle (u, v)): DDPG, TD3, SAC")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE)
    plt.close(fig)
    print(f"wrote {FIGURE}")


BLOCKS = (Block("algos tables", markdown, figure),)
