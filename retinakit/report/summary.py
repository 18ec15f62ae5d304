"""The one summary table that opens RESULTS.md and stands in README.md: each claim, the paper's
figure, retinakit's, and the experiment file that regenerates it.

Every retinakit cell is read from the same shipped files as the experiment's own section (the
report modules' readers); the paper's numbers come from results/paper.json.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np

from retinakit.report import (
    algos,
    any_object,
    fig8,
    fig8_seeds,
    paper_camera,
    table5,
    tracking,
    why_retina,
)
from retinakit.report.blocks import RESULTS, Block, evaluation_metrics, read_evaluation, source


def _paper(state: str) -> dict:
    rows = json.loads(source(RESULTS / "paper.json").read_text())["table_v"]
    return next(r for r in rows if r["state"] == state)


def _run(name: str, group: str | None = None) -> dict | None:
    return evaluation_metrics(RESULTS / name, group)


def _episodes(m: dict | None) -> str:
    """An agent evaluation's cell: reward and share of episodes centred."""
    if m is None:
        return "(not run)"
    return f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}, {m['success_rate']:.0%} centred"


def _paper_reward(state: str) -> str:
    row = _paper(state)
    return f"{row['mean_reward']:.3f} ± {row['std_reward']:.3f}"


def _link(experiment: str) -> str:
    return f"[`{experiment}`](experiments/{experiment})"


def _table5_dynamics() -> tuple[str, str, str, str]:
    oracle = _run("anyobject/oracle/objects.h5", "cube")
    threshold = _run("zoo/tablev_threshold.h5")
    return ("DDPG on the low state (u, v, x, y) centres the cube (Table V, 100 episodes x 5 "
            "steps)", _paper_reward("dynamics"),
            f"{_episodes(oracle)} (oracle); {_episodes(threshold)} (the paper's colour "
            "threshold)", table5.EXPERIMENT)


def _table5_vision() -> tuple[str, str, str, str]:
    cube = _run("anyobject/cube_only/objects.h5", "cube")
    vision = _run("zoo/vision_resnet64_retina.h5")
    error = "" if vision is None else (f"; off by {vision['mean_error_px']:.1f} px on "
                                       f"{vision['n']:,} new images")
    return ("A ResNet64 on cortical images steers the agent as well (Table V; here a 320x200 "
            "camera and an 8k retina)", _paper_reward("ResNet64 with retina"),
            f"{_episodes(cube)} (zoo `resnet64_retina`){error}", table5.EXPERIMENT)


def _paper_camera() -> tuple[str, str, str, str]:
    cells = []
    for kind, label in (("cortical", "retina (zoo `resnet64_retina50k`)"),
                        ("downscale", "plain downscale, same pixel budget")):
        m = _run(f"{paper_camera.RESULTS.name}/1280x800/tablev_{kind}_more.h5")
        cells.append(f"{label}: {_episodes(m)}")
    return ("At the paper's camera (1280x800, 50k retina): the retina against a plain downscale "
            "of the same frames (Table V)",
            f"{_paper_reward('ResNet64 with retina')} (the retina; no downscale row)",
            "; ".join(cells), paper_camera.EXPERIMENT)


def _why_retina() -> tuple[str, str, str, str]:
    cells = []
    for task in why_retina.TASKS:
        parts = []
        seeds = 1
        for kind, _ in why_retina.FRONT_ENDS:
            found = list(why_retina.seed_metrics(task, "tablev", kind).values())
            if found:  # the mean over the locator's seeds run (seed 0 alone where only it)
                seeds = len(found)
                parts.append(f"{kind} {np.mean([m['mean_reward'] for m in found]):.3f} "
                             f"({np.mean([m['success_rate'] for m in found]):.0%})")
        if parts:
            over = f" (mean of {seeds} locator seeds)" if seeds > 1 else ""
            cells.append(f"{task}{over}: " + ", ".join(parts))
    return ("Where the retina beats a plain downscale and a centre crop at the same pixel budget "
            "(small cubes, look-alikes, clutter; 320x200, 8k retina; Table V reward, centred)",
            "motivated, not measured",
            "; ".join(cells) if cells else "(not run)", why_retina.EXPERIMENT)


def _fig8() -> tuple[str, str, str, str]:
    cells = []
    for name, label in (("features_resnet64_retina", "ResNet64 features"),
                        ("features_resnet128_retina", "ResNet128 features"),
                        ("dynamics", "the low state, the same seeds")):
        if fig8_seeds.state_run(name) is not None:
            cells.append(f"{label}: {fig8_seeds.summary_cell(name, 'best')}")
        elif (earlier := _run(f"fig8/tablev_{name}.h5")) is not None:  # one seed, final agent
            cells.append(f"{label} (seed 0's final agent): {_episodes(earlier)}")
    return ("DDPG learns from ResNet features + (x, y) (Fig. 8, 100k steps; Table V of each "
            "seed's best snapshot)", "all three states learn; the low state slightly ahead",
            "; ".join(cells), fig8.EXPERIMENT)


def _any_object() -> tuple[str, str, str, str]:
    cells = []
    for label, group in (("unseen `random_urdfs`", "random-test"), ("duck", "duck"),
                         ("teddy", "teddy")):
        a = _run(f"anyobject/{table5.ANYOBJECT_ZOO}/objects.h5", group)
        c = _run("anyobject/cube_only/objects.h5", group)
        if a and c:
            cells.append(f"{label} {a['success_rate']:.0%} (cube-only {c['success_rate']:.0%})")
    return ("A locator trained by domain randomisation centres objects it never saw (the "
            "paper's section V)", "proposed, not measured",
            ("episodes centred: " + ", ".join(cells)) if cells else "(not run)",
            any_object.EXPERIMENT)


def _tracking() -> tuple[str, str, str, str]:
    found = read_evaluation(tracking.RESULTS / "cube_only_5cm.h5")
    if found is None:
        return ("The loop tracks a moving cube", "", "(not run)", tracking.EXPERIMENT)
    t = found["metrics"]
    return (f"The loop tracks a cube circling at {t['speed_m_s'] * 100:g} cm/s",
            f"a loop of ~{t['paper_rate_hz']:g} Hz",
            f"{t['rate_hz']:g} Hz with the zoo's ResNet64: {t['error_px_mean']:.1f} px mean "
            f"error, {t['in_fovea']:.0%} of steps in the fovea", tracking.EXPERIMENT)


def _algorithms() -> tuple[str, str, str, str]:
    what = "TD3 and SAC (SB3's own) on the paper's networks, against DDPG (low state, 3 seeds)"
    if not algos.record_files():
        return what, "DDPG only", "(not run)", algos.EXPERIMENT
    _, _, _, tablev = algos.curves()
    cells = []
    for algo in ("ddpg", "td3", "sac"):
        metrics = tablev.get(algo, {}).get("final", [])
        if metrics:
            rewards = [m["mean_reward"] for m in metrics]
            centred = min(m["success_rate"] for m in metrics)
            rate = "100%" if centred == 1.0 else f"≥ {centred:.0%}"
            cells.append(f"{algo.upper()} {sum(rewards) / len(rewards):.3f} ({rate} centred)")
    return (what, "DDPG only", "Table V reward, final agents, mean over seeds: "
            + ", ".join(cells), algos.EXPERIMENT)


#: The claims, in the order of RESULTS.md's sections.
CLAIMS: tuple[Callable[[], tuple[str, str, str, str]], ...] = (
    _table5_dynamics, _table5_vision, _fig8, _paper_camera, _why_retina, _any_object, _tracking,
    _algorithms)


def markdown() -> str:
    lines = ["| claim | paper | retinakit | experiment |", "| --- | --- | --- | --- |"]
    for claim in CLAIMS:
        what, paper, ours, experiment = claim()
        lines.append(f"| {what} | {paper} | {ours} | {_link(experiment)} |")
    return "\n".join(lines)


BLOCKS = (Block("summary", markdown), Block("glance", markdown, target="README.md"))
