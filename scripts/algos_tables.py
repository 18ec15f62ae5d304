"""Table V and learning curves of `train-agent --algo td3|sac` beside DDPG's (issue #57).

scripts/results_algos.sh trains one agent per algorithm and seed into R (default
runs/results/algos: NAME = ALGO_seedS, NAME.h5, tablev_NAME.h5, tablev_best_NAME.h5). This
prints, for every finished run, its Table V (final agent and best snapshot), its curve's last
point and best point and the range of its points from 10k steps on, then the same for DDPG's
shipped dynamics run (results/fig8: three seeds, Table V of seed 0), and draws the curves
(mean ± std over the seeds finished) into R/algos_curves.png.

    .venv/bin/python scripts/algos_tables.py [R]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from results_block import read_evaluation

ROOT = Path(__file__).resolve().parents[1]
DDPG = ROOT / "results" / "fig8"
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
    settled = steps >= SETTLED_FROM
    points = rewards[:, settled]
    return (f"| {label} | {final} | {best} | {rewards[:, -1].mean():.3f} | "
            f"{rewards.max(axis=1).mean():.3f} | {points.min():.3f} .. {points.max():.3f} "
            f"(median {np.median(points):.3f}) | {wall} |")


def main(runs: Path) -> None:
    lines = ["| run | Table V, final agent (100 episodes x 5 steps) | Table V, best snapshot "
             "| last curve point | best curve point | points from 10k on | wall time |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    curves: dict[str, list[np.ndarray]] = {}
    steps_of: dict[str, np.ndarray] = {}
    for path in sorted(runs.glob("*_seed*.h5")):
        if path.name.startswith("tablev"):
            continue
        name = path.stem
        algo = name.split("_seed")[0]
        steps, rewards, walls = _curve(path)
        curves.setdefault(algo, []).append(rewards[0])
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
        curves["ddpg (results/fig8)"] = list(rewards)
        steps_of["ddpg (results/fig8)"] = steps
    print("\n".join(lines))
    if curves:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
        for algo, seeds in sorted(curves.items()):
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
        out = runs / "algos_curves.png"
        fig.savefig(out)
        print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs" / "results" / "algos")
