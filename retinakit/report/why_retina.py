"""The report of ``experiments/why_retina.yaml`` (issue #60): where the retina beats a plain
downscale and a centre crop at the same pixel budget, on the task variants of
:mod:`retinakit.sim.tasks`.

Every number comes from a shipped file in results/why_retina/: each task's vision evaluations
(``vision_<front end>.h5``: predictions, targets and each row's ``objects``, from which the
error by eccentricity and by cube size are drawn) and Table V evaluations
(``tablev_<front end>.h5``, with ``objects_xyz`` and ``final_ee_xy``: whether the agent ended
over the target or over a look-alike), the same at the locator's other seeds
(``vision_<front end>_seed<s>.h5``, ``tablev_<front end>_seed<s>.h5``), and ``costs.json``,
the cost per frame of each front end measured by ``python -m retinakit.report.why_retina
costs`` (with the machine's load).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.report.blocks import FIGURES, ROOT, Block, made_by, read_evaluation, source

EXPERIMENT = "why_retina.yaml"
RESULTS = ROOT / "results" / "why_retina"
FIGURE = FIGURES / "why_retina.png"
EXAMPLES_FIGURE = FIGURES / "why_retina_frontends.png"
COSTS = RESULTS / "costs.json"
#: One frame of each task as the camera and each front end gave it (``examples``).
EXAMPLES = RESULTS / "examples.h5"
#: The tasks (retinakit.sim.tasks) and the front ends, in the tables' order.
TASKS = ("small", "lookalike", "clutter")
FRONT_ENDS = (("retina", "retina (cortical image)"), ("downscale", "plain downscale"),
              ("crop", "centre crop (full resolution)"))
#: The locator's seeds (train-vision's seed: the held-out episodes and the batches' order; every
#: seed starts from the same zoo locator). Seed 0's files are the plain stages' own
#: (``vision_retina.h5``), the others' the ``*_seed`` stages' (``vision_retina_seed1.h5``).
SEEDS = (0, 1, 2)
#: A locator within this fraction of the error of answering the image centre has not learned
#: where the target is (the verdict says so rather than rank it).
LEARNED = 0.8
#: Bins of the target's distance |(u, v)| from the image centre, and of the small cube's side.
ECCENTRICITY_EDGES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5)
SIZE_EDGES_CM = (1.2, 1.6, 2.0, 2.5, 3.0)


def seed_file(task: str, stage: str, kind: str, seed: int = 0) -> Path:
    """The shipped file of ``stage`` ("vision" or "tablev") for one task, front end and
    locator seed."""
    return RESULTS / task / f"{stage}_{kind}{'' if seed == 0 else f'_seed{seed}'}.h5"


def seed_metrics(task: str, stage: str, kind: str) -> dict[int, dict]:
    """Each locator seed's evaluation metrics that were run, by seed."""
    found = {s: read_evaluation(seed_file(task, stage, kind, s)) for s in SEEDS}
    return {s: f["metrics"] for s, f in found.items() if f is not None}


def _centre_error(task: str, kind: str, seed: int) -> float:
    """The mean error of answering the image centre on one seed's held-out episodes."""
    targets = _h5(seed_file(task, "vision", kind, seed), "targets")["targets"]
    return float(np.linalg.norm(targets, axis=1).mean())


def spread(values: list[float]) -> str:
    """Mean ± standard deviation over seeds (numpy's, ddof 0, as the Fig. 8 seeds' table)."""
    return f"{np.mean(values):.4f} ± {np.std(values):.4f}"


def _h5(path: Path, *names: str) -> dict[str, np.ndarray] | None:
    """Datasets of a shipped (or run's) file, or None where it was not made."""
    import h5py

    path = source(path)
    if not path.exists():
        return None
    with h5py.File(path, "r") as fh:
        return {n: fh[n][()] for n in names if n in fh}


def vision_rows(task: str, kind: str) -> dict[str, np.ndarray] | None:
    """A locator's held-out predictions, targets and objects."""
    return _h5(RESULTS / task / f"vision_{kind}.h5", "predictions", "targets", "objects")


def errors(rows: dict[str, np.ndarray]) -> np.ndarray:
    """Euclidean (u, v) error of each held-out image."""
    return np.linalg.norm(rows["predictions"] - rows["targets"], axis=1)


def binned(values: np.ndarray, error: np.ndarray, edges) -> tuple[np.ndarray, np.ndarray]:
    """Mean error and count of the rows whose ``values`` fall in each bin."""
    which = np.digitize(values, edges[1:-1])
    count = np.bincount(which, minlength=len(edges) - 1)
    total = np.bincount(which, weights=error, minlength=len(edges) - 1)
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan), count


def cube_sides_cm(objects: np.ndarray) -> np.ndarray:
    """The cube's side (cm) of each row, from labels/object ("cube 0.0150"; the 5 cm cube)."""
    out = []
    for name in objects:
        parts = (name.decode() if isinstance(name, bytes) else str(name)).split()
        out.append(float(parts[1]) * 100 if len(parts) == 2 and parts[0] == "cube" else 5.0)
    return np.asarray(out)


def on_target(task: str, kind: str) -> float | None:
    """Share of Table V episodes whose final view centre is nearer the target than any
    look-alike (None: one object, or not run)."""
    found = _h5(RESULTS / task / f"tablev_{kind}.h5", "objects_xyz", "final_ee_xy")
    if not found or found["objects_xyz"].ndim != 3 or found["objects_xyz"].shape[1] < 2:
        return None
    d = np.linalg.norm(found["objects_xyz"][:, :, :2] - found["final_ee_xy"][:, None], axis=2)
    return float(np.mean(np.argmin(d, axis=1) == 0))


def vision_table() -> list[str]:
    lines = ["| task | front end (42x76 pixels each), locator seed 0 | held-out images "
             "| mean error (u, v) "
             "| mean error (px) | answering the image centre instead | within 0.2 of the centre "
             "(images) | beyond 0.5 (images) | training | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for task in TASKS:
        for kind, label in FRONT_ENDS:
            found = read_evaluation(RESULTS / task / f"vision_{kind}.h5")
            rows = vision_rows(task, kind)
            if found is None or rows is None:
                lines.append(f"| {task} | {label} | (not run) | | | | | | | |")
                continue
            m, err = found["metrics"], errors(rows)
            # a locator that has learned nothing of where the target is answers (0, 0)
            centre = float(np.linalg.norm(rows["targets"], axis=1).mean())
            ecc = np.linalg.norm(rows["targets"], axis=1)
            near, far = err[ecc <= 0.2], err[ecc > 0.5]
            cell = (lambda e: f"{e.mean():.4f} ({len(e)})" if len(e) else "")  # noqa: E731
            lines.append(
                f"| {task} | {label} | {m['n']:,} | {m['mean_error_uv']:.4f} "
                f"| {m['mean_error_px']:.1f} | {centre:.4f} | {cell(near)} | {cell(far)} "
                f"| {m['epochs_done']} epochs (best {m['best_epoch']}), "
                f"{m['training_seconds'] / 60:.0f} min | `{found['id']}` |")
    return lines


def seeds_table() -> list[str]:
    """Every task and front end at each locator seed: its error on its held-out episodes and
    its Table V, with the mean ± std over the seeds run."""
    head = " | ".join(f"seed {s}" for s in SEEDS)
    lines = [f"| task | front end | locator error (u, v): {head} | mean ± std over seeds "
             "| answering the image centre instead (mean over seeds) "
             f"| Table V reward (centred): {head} | reward, mean ± std over seeds "
             "| centred, mean over seeds |",
             "| --- | --- | " + " | ".join("---" for _ in SEEDS) + " | --- | --- | "
             + " | ".join("---" for _ in SEEDS) + " | --- | --- |"]
    kinds = [*FRONT_ENDS]
    kinds.insert(1, ("retina_looks", "retina, 9 looks per frame (its locator: the row above)"))
    for task in TASKS:
        for kind, label in kinds:
            # the 9 looks are the retina's own network: their locator error is its row's
            vision = {} if kind == "retina_looks" else seed_metrics(task, "vision", kind)
            tv = seed_metrics(task, "tablev", kind)
            if not vision and not tv:
                continue
            err = " | ".join(f"{vision[s]['mean_error_uv']:.4f}" if s in vision else ""
                             for s in SEEDS)
            rew = " | ".join(f"{tv[s]['mean_reward']:.3f} ({tv[s]['success_rate']:.0%})"
                             if s in tv else "-" for s in SEEDS)
            many = "(one seed)"
            err_over = (spread([m["mean_error_uv"] for m in vision.values()])
                        if len(vision) > 1 else many if vision else "")
            centre_cell = (f"{np.mean([_centre_error(task, kind, s) for s in vision]):.4f}"
                           if vision else "")
            rewards = [m["mean_reward"] for m in tv.values()]
            rew_over = (f"{np.mean(rewards):.3f} ± {np.std(rewards):.3f}" if len(tv) > 1
                        else many)
            centred = (f"{np.mean([m['success_rate'] for m in tv.values()]):.0%}"
                       if len(tv) > 1 else many)
            lines.append(f"| {task} | {label} | {err} | {err_over} | {centre_cell} | {rew} "
                         f"| {rew_over} | {centred} |")
    return lines


def tablev_rows() -> list[tuple[str, str, str, dict | None]]:
    """(task, kind, label, evaluation or None) of every Table V row, the retina's looks
    after its single look."""
    rows = []
    for task in TASKS:
        for kind, label in FRONT_ENDS:
            rows.append((task, kind, label, read_evaluation(RESULTS / task / f"tablev_{kind}.h5")))
            if kind == "retina":
                looks = read_evaluation(RESULTS / task / "tablev_retina_looks.h5")
                if looks is not None:
                    c = looks["config"]
                    rows.append((task, "retina_looks",
                                 f"retina, {c['fixations']} looks per frame "
                                 f"(`--fixations {c['fixations']} --saccade {c['saccade']:g}`)",
                                 looks))
    return rows


def tablev() -> list[str]:
    lines = ["| task | the zoo's dynamics agent steered by ResNet64 (locator seed 0) on | episodes "
             "| episode reward "
             "| centred | final error | ended over the target, not a look-alike | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for task, kind, label, found in tablev_rows():
        if found is None:
            lines.append(f"| {task} | {label} | (not run) | | | | | |")
            continue
        m = found["metrics"]
        right = on_target(task, kind)
        lines.append(
            f"| {task} | {label} | {m['episodes']} | {m['mean_reward']:.3f} ± "
            f"{m['std_reward']:.3f} | {m['success_rate']:.0%} | {m['final_error_px_mean']:.1f} px "
            f"| {'' if right is None else f'{right:.0%}'} | `{found['id']}` |")
    return lines


def read_costs() -> dict[str, Any] | None:
    path = source(COSTS)
    return json.loads(path.read_text()) if path.exists() else None


def costs_table() -> list[str]:
    costs = read_costs()
    if costs is None:
        return ["(cost per frame not measured: `python -m retinakit.report.why_retina costs`)"]
    lines = ["| front end | the frame to the network's input (ms) | + ResNet64 forward (ms) "
             "| per frame in all (ms) |", "| --- | --- | --- | --- |"]
    for row in costs["front_ends"]:
        lines.append(f"| {row['label']} | {row['front_end_ms']:.2f} | {row['network_ms']:.2f} "
                     f"| {row['front_end_ms'] + row['network_ms']:.2f} |")
    m = costs["machine"]
    lines += ["", f"*Median of {costs['repeats']} frames of {costs['frame']}, one thread, on "
              f"{m['cpu']} ({m['cores']} cores, load average {m['load']:.1f} while measured: "
              "other training runs shared the machine).*"]
    return lines


def _seeds_said(values: dict[str, dict[int, float]], kind: str) -> str:
    n = len(values[kind])
    return "seed 0" if n == 1 else f"mean of {n} seeds"


def _apart(a: dict[int, float], b: dict[int, float], lower: bool = True) -> str:
    """How front end ``a``'s values over the locator's seeds stand against ``b``'s (``lower``:
    lower is better): every seed apart (the ranges do not overlap), or, the ranges overlapping,
    how many seeds it is ahead at, seed by seed (at one seed every front end is judged on the
    same held-out episodes and the same Table V episodes); "" where either has one seed."""
    if len(a) < 2 or len(b) < 2:
        return ""
    if max(a.values()) < min(b.values()) or max(b.values()) < min(a.values()):
        return "every seed apart"
    both = sorted(set(a) & set(b))
    ahead = sum((a[s] < b[s]) == lower for s in both)
    if ahead == len(both):
        return (f"the ranges over seeds overlap, but it is ahead at each of the {len(both)} "
                "seeds, judged at each on the same episodes")
    return f"within the seeds' spread: the ranges overlap, ahead at {ahead} of {len(both)} seeds"


def verdict() -> list[str]:
    """Per task: the front end with the lowest locator error and the one with the best
    Table V reward, each a mean over the locator's seeds run, and whether the margin is larger
    than the seeds' spread (from the same files as the tables)."""
    lines = []
    labels = dict(FRONT_ENDS)
    for task in TASKS:
        errs = {k: {s: m["mean_error_uv"] for s, m in seed_metrics(task, "vision", k).items()}
                for k, _ in FRONT_ENDS}
        errs = {k: v for k, v in errs.items() if v}
        if not errs:
            continue
        mean = {k: float(np.mean(list(v.values()))) for k, v in errs.items()}
        best = min(mean, key=mean.get)
        # answering the image centre, on the same seeds' held-out episodes (each seed its own)
        centre = float(np.mean([_centre_error(task, best, s) for s in errs[best]]))
        if mean[best] > LEARNED * centre:
            lines.append(f"- **{task}**: no front end learned it at this budget: the best "
                         f"locator's error ({mean[best]:.4f}, the {labels[best]}, "
                         f"{_seeds_said(errs, best)}) is more than {LEARNED:.0%} of answering "
                         f"the image centre ({centre:.4f}), so neither the locators nor Table V "
                         "rank the front ends here.")
            continue
        text = (f"- **{task}**: the best locator is the {labels[best]} ({mean[best]:.4f}, "
                f"{_seeds_said(errs, best)}; {mean[best] / centre:.2f} of answering the image "
                "centre)")
        others = [k for k in mean if k != best]
        if others:
            second = min(others, key=mean.get)
            apart = _apart(errs[best], errs[second])
            text += (f", {mean[second] / mean[best]:.2f}x better than the {labels[second]} "
                     f"({mean[second]:.4f}{'; ' + apart if apart else ''})")
        rewards = {k: {s: m["mean_reward"] for s, m in seed_metrics(task, "tablev", k).items()}
                   for k, _ in FRONT_ENDS}
        rewards = {k: v for k, v in rewards.items() if v}
        if rewards:
            plain = {k: float(np.mean(list(v.values()))) for k, v in rewards.items()}
            top = max(plain, key=plain.get)
            text += (f"; Table V is best with the {labels[top]} ({plain[top]:.3f}, "
                     f"{_seeds_said(rewards, top)})")
            rest = [k for k in plain if k != top]
            if rest:
                runner = max(rest, key=plain.get)
                apart = _apart(rewards[top], rewards[runner], lower=False)
                text += (f", ahead of the {labels[runner]} ({plain[runner]:.3f}"
                         f"{'; ' + apart if apart else ''})")
            looks = {s: m["mean_reward"]
                     for s, m in seed_metrics(task, "tablev", "retina_looks").items()}
            single = {s: v for s, v in rewards.get("retina", {}).items() if s in looks}
            if single:
                text += (f"; the retina's 9 looks {np.mean(list(looks.values())):.3f} against "
                         f"its single look's {np.mean(list(single.values())):.3f} "
                         f"({_seeds_said({'r': looks}, 'r')}")
                apart = _apart(looks, single, lower=False)
                if apart:
                    text += f"; {apart}"
                else:  # one seed: the difference's standard error over its episodes
                    one = [seed_metrics(task, "tablev", k)[0] for k in ("retina_looks", "retina")]
                    se = np.hypot(*(m["std_reward"] / np.sqrt(m["episodes"]) for m in one))
                    text += f"; the difference's standard error over the episodes: {se:.3f}"
                text += ")"
        lines.append(text + ".")
    return lines


def empty_share() -> float | None:
    """Share of the retina's cortical pixels that no node covers (black in every example
    frame: the corners around the two half-fields), from :data:`EXAMPLES`."""
    import h5py

    path = source(EXAMPLES)
    if not path.exists():
        return None
    with h5py.File(path, "r") as fh:
        black = [np.all(fh[t]["retina"][()] == 0, axis=-1) for t in TASKS if t in fh]
    return float(np.mean(np.logical_and.reduce(black))) if black else None


def markdown() -> str:
    drawn = any(vision_rows(t, k) is not None for t in TASKS for k, _ in FRONT_ENDS)
    picture = ([f"![error by eccentricity and cube size]({FIGURE.relative_to(ROOT)})", ""]
               if drawn else [])
    if source(EXAMPLES).exists():
        picture += [f"![one frame of each task through each front end]"
                    f"({EXAMPLES_FIGURE.relative_to(ROOT)})", ""]
    empty = empty_share()
    budget = ([f"Of the cortical image's 42x76 pixels, {empty:.0%} are black in every example "
               "frame (the corners around the two half-fields no node covers): the downscale and "
               "the crop spend every pixel on the scene.", ""] if empty is not None else [])
    return "\n".join([made_by(EXPERIMENT), "", *vision_table(), "", *picture, *tablev(), "",
                      *seeds_table(), "", *costs_table(), "", *budget, *verdict()])


def figure() -> list[str]:
    """One panel per task: the locator's mean (u, v) error against the target's distance from
    the image centre, one line per front end; a last panel: the small task's error against the
    cube's side. Returns the panels drawn (none: nothing evaluated yet)."""
    found = {(t, k): vision_rows(t, k) for t in TASKS for k, _ in FRONT_ENDS}
    if not any(v is not None for v in found.values()):
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"retina": "tab:blue", "downscale": "tab:orange", "crop": "tab:green"}
    fig, axes = plt.subplots(1, len(TASKS) + 1, figsize=(16, 4.2), layout="constrained")
    centres = (np.asarray(ECCENTRICITY_EDGES[:-1]) + ECCENTRICITY_EDGES[1:]) / 2
    drawn = []
    for ax, task in zip(axes, TASKS, strict=False):
        for kind, label in FRONT_ENDS:
            rows = found[task, kind]
            if rows is None:
                continue
            mean, _ = binned(np.linalg.norm(rows["targets"], axis=1), errors(rows),
                             ECCENTRICITY_EDGES)
            ax.plot(centres, mean, marker="o", color=colours[kind], label=label)
        ax.set_title(f"{task}: error vs eccentricity", fontsize=10)
        ax.set_xlabel("target's distance |(u, v)| from the image centre")
        ax.set_ylim(bottom=0)
        drawn.append(task)
    axes[0].set_ylabel("mean Euclidean (u, v) error, held-out episodes")
    size_ax = axes[-1]
    size_centres = (np.asarray(SIZE_EDGES_CM[:-1]) + SIZE_EDGES_CM[1:]) / 2
    for kind, label in FRONT_ENDS:
        rows = found["small", kind]
        if rows is None or "objects" not in rows:
            continue
        mean, _ = binned(cube_sides_cm(rows["objects"]), errors(rows), SIZE_EDGES_CM)
        size_ax.plot(size_centres, mean, marker="o", color=colours[kind], label=label)
    size_ax.set_title("small: error vs the cube's side", fontsize=10)
    size_ax.set_xlabel("cube side (cm; 1 cm is ~2.8 px at 320x200)")
    size_ax.set_ylim(bottom=0)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=9)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=100)
    plt.close(fig)
    print(f"wrote {FIGURE}")
    return drawn


def examples_figure() -> list[str]:
    """Rows: the tasks; columns: the camera frame and what each front end makes of it (the
    42x76 inputs shown at the frame's height). Returns the tasks drawn."""
    import h5py

    path = source(EXAMPLES)
    if not path.exists():
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(path, "r") as fh:
        tasks = [t for t in TASKS if t in fh]
        images = {(t, k): fh[t][k][()] for t in tasks for k in ("camera", *dict(FRONT_ENDS))}
    fig, axes = plt.subplots(len(tasks), 4, figsize=(14, 2.4 * len(tasks)), squeeze=False,
                             layout="constrained")
    for row, task in zip(axes, tasks, strict=True):
        for ax, (kind, label) in zip(row, (("camera", "camera 320x200"), *FRONT_ENDS),
                                     strict=True):
            ax.imshow(images[task, kind], interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{task}: {label}", fontsize=9)
    EXAMPLES_FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(EXAMPLES_FIGURE, dpi=90)
    plt.close(fig)
    print(f"wrote {EXAMPLES_FIGURE}")
    return tasks


def figures() -> list[str]:
    """Both figures of the section."""
    return [*figure(), *examples_figure()]


BLOCKS = (Block("why retina tables", markdown, figures),)


def write_examples(run: str | Path) -> Path:
    """One frame of each task (its first with the target within 0.3 of the centre) as the
    camera and each front end gave it, from the run's data, into :data:`EXAMPLES`."""
    import h5py

    run = Path(run)
    EXAMPLES.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(EXAMPLES, "w") as out:
        for task in TASKS:
            if not (run / task / "images.h5").exists():
                continue
            group = out.create_group(task)
            with h5py.File(run / task / "images.h5", "r") as fh:
                uv = fh["labels/target_uv"][:200]
                row = int(np.argmax(np.linalg.norm(uv, axis=1) < 0.3))
                group.create_dataset("camera", data=fh["images"][row], compression="gzip")
            for kind, _ in FRONT_ENDS:
                with h5py.File(run / task / f"{kind}.h5", "r") as fh:
                    group.create_dataset(kind, data=fh["cortical"][row], compression="gzip")
            group.attrs["row"] = row
    return EXAMPLES


# ---------------------------------------------------------------- measuring the cost per frame
def measure_costs(run: str | Path, repeats: int = 200) -> dict[str, Any]:
    """Time each front end on the run's own frames (the lookalike task's first images) and the
    ResNet64 forward on one input, one thread; the machine and its load beside them."""
    import os
    import platform
    import time

    import h5py
    import torch

    from retinakit.data.convert import plain_frames
    from retinakit.retina.retina import Retina
    from retinakit.threads import set_threads
    from retinakit.vision import load

    set_threads(1)
    run = Path(run)
    with h5py.File(run / "lookalike" / "images.h5", "r") as fh:
        frames = fh["images"][:min(repeats, fh["images"].shape[0])]
    retina = Retina.load(run / "retina.h5").with_cortical_scale(0.35)
    model = load(run / "lookalike" / "net_retina.h5")
    size = tuple(int(s) for s in retina.cortical_shape[::-1])
    looks = np.repeat(frames[:1], 9, axis=0)

    def median_ms(fn, items) -> float:
        times = []
        for item in items:
            start = time.perf_counter()
            fn(item)
            times.append(time.perf_counter() - start)
        return float(np.median(times) * 1000)

    one = [f[None] for f in frames]
    cortical = retina.to_cortical(frames[:1], dtype=np.uint8)
    with torch.no_grad():
        network = median_ms(lambda x: model.predict_cortical(x), [cortical] * len(one))
        network9 = median_ms(lambda x: model.predict_cortical(x, batch_size=9),
                             [np.repeat(cortical, 9, axis=0)] * (len(one) // 4))
    rows = [
        {"kind": "retina", "label": "retina (8k nodes, native path)",
         "front_end_ms": median_ms(lambda x: retina.to_cortical(x, dtype=np.uint8), one),
         "network_ms": network},
        {"kind": "retina_looks",
         "label": "retina, 9 looks (9 frames through the retina, one batch)",
         "front_end_ms": median_ms(lambda x: retina.to_cortical(x, dtype=np.uint8),
                                   [looks] * (len(one) // 4)),
         "network_ms": network9},
        {"kind": "downscale", "label": "plain downscale (cv2.INTER_AREA)",
         "front_end_ms": median_ms(lambda x: plain_frames(x, "downscale", size), one),
         "network_ms": network},
        {"kind": "crop", "label": "centre crop",
         "front_end_ms": median_ms(lambda x: plain_frames(x, "crop", size), one),
         "network_ms": network},
    ]
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"frame": f"{frames.shape[2]}x{frames.shape[1]}", "input": f"{size[0]}x{size[1]}",
            "repeats": len(one), "front_ends": rows,
            "machine": {"cpu": cpu, "cores": os.cpu_count(), "load": os.getloadavg()[0]}}


def main(argv: list[str]) -> None:
    """``python -m retinakit.report.why_retina costs|examples [RUN]``: measure the cost per
    frame into results/why_retina/costs.json, or keep one frame of each task through each front
    end in results/why_retina/examples.h5 (RUN: the experiment's out_dir, default
    runs/why_retina)."""
    if not argv or argv[0] not in ("costs", "examples"):
        raise SystemExit("usage: python -m retinakit.report.why_retina costs|examples "
                         "[runs/why_retina]")
    run = argv[1] if len(argv) > 1 else "runs/why_retina"
    if argv[0] == "examples":
        print(f"wrote {write_examples(run)}")
        return
    costs = measure_costs(run)
    COSTS.parent.mkdir(parents=True, exist_ok=True)
    COSTS.write_text(json.dumps(costs, indent=1) + "\n")
    print(f"wrote {COSTS}")


if __name__ == "__main__":
    main(sys.argv[1:])
