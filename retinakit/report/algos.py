"""The report of issue #57's comparison: ``train-agent --algo td3|sac`` beside DDPG's.

It reads results/algos/: one agent per algorithm and seed (``ALGO_seedS.h5``) and its Table V
evaluations (``tablev_ALGO_seedS.h5``: the final agent, ``tablev_best_ALGO_seedS.h5``: its best
snapshot), and prints, for every run, its Table V, its curve's last and best points and the
range of its points from 10k steps on, then the same for DDPG's dynamics run of
``experiments/fig8.yaml`` (results/fig8: three seeds, Table V of seed 0), and draws the curves
(mean ± std over the seeds) into docs/results/algos_curves.png. Until results/algos/ holds a
run, its RESULTS.md block is empty.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from retinakit.report.blocks import FIGURES, ROOT, Block, read_evaluation

RUNS = ROOT / "results" / "algos"
DDPG = ROOT / "results" / "fig8"
FIGURE = FIGURES / "algos_curves.png"
SETTLED_FROM = 10_000


def _curve(path: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    import h5py

    with h5py.File(path, "r") as fh:
        steps, rewards = fh["curve/steps"][()], fh["curve/rewards"][()]
        walls = {name: float(group.attrs["wall_s"]) for name, group in fh["agents"].items()}
    return steps, rewards, walls


def _tablev(path: Path) -> str:
    ev = read_evaluation(path)
    if ev is None:
        return "(not evaluated)"
    m = ev["metrics"]
    return (f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}, {m['success_rate']:.0%} "
            f"(`{ev['id']}`)")


def _row(label: str, steps: np.ndarray, rewards: np.ndarray, final: str, best: str,
         wall: str) -> str:
    points = rewards[:, steps >= SETTLED_FROM]
    spread = (f"{points.min():.3f} .. {points.max():.3f} (median {np.median(points):.3f})"
              if points.size else f"- (shorter than {SETTLED_FROM:,} steps)")
    return (f"| {label} | {final} | {best} | {rewards[:, -1].mean():.3f} | "
            f"{rewards.max(axis=1).mean():.3f} | {spread} | {wall} |")


def agent_files(runs: Path | None = None) -> list[Path]:
    """The agents of the comparison (``ALGO_seedS.h5``, in :data:`RUNS` unless ``runs``),
    evaluations aside."""
    runs = RUNS if runs is None else runs
    return sorted(p for p in runs.glob("*_seed*.h5") if not p.name.startswith("tablev"))


def curves(runs: Path | None = None) -> tuple[list[str], dict[str, list[np.ndarray]],
                                              dict[str, np.ndarray]]:
    """The table's rows, and each algorithm's per-seed curves and their steps."""
    runs = RUNS if runs is None else runs
    lines = ["| run | Table V, final agent (100 episodes x 5 steps) | Table V, best snapshot "
             "| last curve point | best curve point | points from 10k on | wall time |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    by_algo: dict[str, list[np.ndarray]] = {}
    steps_of: dict[str, np.ndarray] = {}
    for path in agent_files(runs):
        name = path.stem
        algo = name.split("_seed")[0]
        steps, rewards, walls = _curve(path)
        by_algo.setdefault(algo, []).append(rewards[0])
        steps_of[algo] = steps
        wall = ", ".join(f"{w / 60:.1f} min" for w in walls.values())
        lines.append(_row(name, steps, rewards, _tablev(runs / f"tablev_{name}.h5"),
                          _tablev(runs / f"tablev_best_{name}.h5"), wall))
    record = DDPG / "training_dynamics.json"
    if record.exists():
        run = json.loads(record.read_text())
        steps = np.asarray(run["curve"]["steps"])
        rewards = np.asarray(run["curve"]["rewards"])
        for index, seed in enumerate(run["seeds"]):
            final = _tablev(DDPG / "tablev_dynamics.h5") if index == 0 else "(not evaluated)"
            wall = f"{run['seeds'][seed]['wall_s'] / 60:.1f} min"
            lines.append(_row(f"ddpg {seed.replace('_', '')} (results/fig8)", steps,
                              rewards[index:index + 1], final, "", wall))
        by_algo["ddpg (results/fig8)"] = list(rewards)
        steps_of["ddpg (results/fig8)"] = steps
    return lines, by_algo, steps_of


def markdown() -> str:
    """The section (heading included), or nothing while results/algos/ holds no run."""
    if not agent_files():
        return ""
    lines, _, _ = curves()
    return "\n".join([
        "## TD3, SAC and DDPG on the low state", "",
        "`train-agent --algo td3|sac|ddpg` on the dynamics state (u, v, x, y), the same seeds and "
        "protocol as the Fig. 8 experiment's DDPG run; each agent evaluated by Table V's "
        "protocol, final and best snapshot.", "",
        "*Made by `train-agent --algo` runs copied into `results/algos/` (issue #57); this block "
        "is written by `retinakit report`.*", "",
        *lines, "", f"![DDPG, TD3, SAC]({os.path.relpath(FIGURE, ROOT)})"])


def figure() -> None:
    """The curves, mean ± std over each algorithm's seeds."""
    if not agent_files():
        return
    _, by_algo, steps_of = curves()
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
