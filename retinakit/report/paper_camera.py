"""The report of ``experiments/paper_camera.yaml``: the paper's 1280x800 camera through the 50k
retina against a plain downscale to the same pixel budget (and the same pair at 320x200).

Every number comes from an evaluation artifact in results/paper_camera/; none is typed in.
"""

from __future__ import annotations

from retinakit.report.blocks import (
    FIGURES,
    ROOT,
    Block,
    made_by,
    plot_validation_loss,
    read_evaluation,
    round1_part,
    saccade_px,
    source_glob,
)

EXPERIMENT = "paper_camera.yaml"
RESULTS = ROOT / "results" / "paper_camera"
FIGURE = FIGURES / "paper_camera_comparison.png"
CAMERAS = (("1280x800", "1280x800, 50k retina"), ("320x200", "320x200, 8k retina"))
#: The networks of each camera (the script's kinds): the pair, then round 2, each fine-tuned
#: with more guided images (`kind` + "_more").
INPUTS = (("cortical", "retina"), ("downscale", "plain downscale, same pixel budget"),
          ("cortical_more", "retina, then fine-tuned with more guided images"),
          ("downscale_more", "plain downscale, then fine-tuned with more guided images"))
PAIRS = [(cam, kind) for cam, _ in CAMERAS for kind, _ in INPUTS]  # evaluations()'s order
#: The issue's target for the 50k-retina locator's Table V row.
TARGET_REWARD, TARGET_CENTRED = -0.18, 0.98


def near_centre(ecc: dict, radius: float = 0.2) -> tuple[float, float, int]:
    """Mean Euclidean error (uv, px) and count of the targets within ``radius`` of the centre
    (the eccentricity bins up to it)."""
    n = err_uv = err_px = 0.0
    for hi, count, uv, px in zip(ecc["edges"][1:], ecc["count"], ecc["mean_error_uv"],
                                 ecc["mean_error_px"], strict=True):
        if hi <= radius + 1e-9 and count:
            n += count
            err_uv += uv * count
            err_px += px * count
    return (err_uv / n, err_px / n, int(n)) if n else (float("nan"), float("nan"), 0)


def on_round1_images(cam: str, kind: str, m: dict) -> str:
    """The cell of a network's error on its camera's round-1 held-out images, the one set every
    network there was tested on: a round-1 network's whole evaluation, a round-2 network's part
    of its held-out set from round 1's data (empty where that cannot be matched)."""
    if not kind.endswith("_more"):
        return f"{m['mae']:.4f} / {m['mean_error_px']:.1f}"
    first = read_evaluation(RESULTS / cam / f"vision_{kind.removesuffix('_more')}.h5")
    part = first and round1_part(m, first["metrics"])
    return f"{part['mae']:.4f} / {part['mean_error_px']:.1f}" if part else ""


def training(m: dict) -> str:
    """How the network's training ended: its epochs, its best one, whether it converged, and
    its wall time."""
    ended = {"converged": "converged", "epochs": "**not converged** (epoch limit)"}
    n = m.get("epochs_done")
    text = f"{n} epoch{'s' * (n != 1)} (best {m['best_epoch']})" if n is not None else ""
    hours = f"{m['training_seconds'] / 3600:.1f} h" if m.get("training_seconds") else ""
    return ", ".join(t for t in (text, ended.get(m.get("stop_reason", ""), ""), hours) if t)


def vision_table() -> list[str]:
    lines = ["| camera | input | images (held out) | mean abs (u, v) error | mean error (px) "
             "| within 0.2 of the centre: error (u, v) / px (images) "
             "| on round 1's held-out images: (u, v) / px | training | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for (cam, kind), (cam_label, label, found) in zip(PAIRS, evaluations(), strict=True):
        if found is None:
            lines.append(f"| {cam_label} | {label} | (not run) | | | | | | |")
            continue
        m = found["metrics"]
        uv, px, n = near_centre(found["eccentricity"])
        if "cortical_width" in m:  # the network's input size
            label += f" ({m['cortical_width']}x{m['cortical_height']})"
        lines.append(
            f"| {cam_label} | {label} | {m['split_rows']:,} ({m['n']:,}) | {m['mae']:.4f} "
            f"| {m['mean_error_px']:.1f} | {uv:.4f} / {px:.1f} ({n}) "
            f"| {on_round1_images(cam, kind, m)} | {training(m)} "
            f"| `{found['id']}` |")
    return lines


#: A locator looking at each frame from several fixations (`evaluate --fixations`): Table V on
#: episodes of their own seeds (not Table V's) with each camera's retina network (the one in
#: FIXATIONS_NETWORK), in `CAMERA/fixations/`: every grid tried, and the one chosen there against
#: the single look on a second sample of new episodes; the chosen grid on Table V's own episodes
#: in `tablev_{kind}_looks.h5`, for the retina's network and the downscale's.
FIXATIONS_NETWORK = {"1280x800": "the zoo's `resnet64_retina50k` (round 2)",
                     "320x200": "the retina's network (round 1)"}


def looks_label(label: str, looks: dict) -> str:
    """A Table V row's label for a network looking from a grid of fixations."""
    c = looks["config"]
    return (f"{label}, {c['fixations']} looks per frame {saccade_px(c, looks['metrics'])} px "
            f"apart (`--fixations {c['fixations']} --saccade {c['saccade']:g}`)")


def tablev() -> list[str]:
    lines = ["| camera | the zoo's dynamics agent steered by ResNet64 on | episode reward "
             "| centred | final error | target | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    rows = []
    for cam, cam_label in CAMERAS:
        for kind, label in INPUTS:
            rows.append((cam, cam_label, kind, label,
                         read_evaluation(RESULTS / cam / f"tablev_{kind}.h5")))
            looks = read_evaluation(RESULTS / cam / f"tablev_{kind}_looks.h5")
            if looks is not None:  # the same network, several looks per frame
                rows.append((cam, cam_label, kind, looks_label(label, looks), looks))
    for cam, cam_label, kind, label, found in rows:
        target = (f">= {TARGET_REWARD}, >= {TARGET_CENTRED:.0%}"
                  if cam == "1280x800" and kind.startswith("cortical") else "")
        if found is None:
            lines.append(f"| {cam_label} | {label} | (not run) | | | {target} | |")
            continue
        m = found["metrics"]
        if target:
            met = m["mean_reward"] >= TARGET_REWARD and m["success_rate"] >= TARGET_CENTRED
            target += ": met" if met else ": **not met**"
        lines.append(
            f"| {cam_label} | {label} | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} | "
            f"{m['success_rate']:.0%} | {m['final_error_px_mean']:.1f} px | {target} "
            f"| `{found['id']}` |")
    return lines


def fixations_table() -> list[str]:
    """One row per evaluation in each camera's fixations folder (by seeds, then fewest
    fixations), or no table at all."""
    lines = []
    for cam, cam_label in CAMERAS:
        found = [e for e in map(read_evaluation,
                                source_glob(RESULTS / cam / "fixations", "tablev_*.h5")) if e]
        found.sort(key=lambda e: (e["config"]["seed"], e["config"]["fixations"],
                                  e["config"]["saccade"]))
        for e in found:
            c, m = e["config"], e["metrics"]
            looks = c["fixations"]
            spacing = ("" if looks == 1 else
                       f"{saccade_px(c, m)} px ({c['saccade']:g} of the height)")
            seeds = f"{c['seed']:,} to {c['seed'] + c['episodes'] - 1:,}"
            lines.append(
                f"| {cam_label}: {FIXATIONS_NETWORK[cam]} | "
                f"{'1 (the centre only)' if looks == 1 else looks} | {spacing} "
                f"| {c['episodes']} ({seeds}) | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} "
                f"| {m['success_rate']:.0%} | {m['final_error_px_mean']:.1f} px "
                f"| {m['locator_error_uv_after_moves']:.3f} | `{e['id']}` |")
    if not lines:
        return []
    return ["", "| camera: the retina's network steering the zoo's agent | looks per frame "
            "| their spacing | episodes (seeds) | episode reward | centred | final error "
            "| locator error \\|u\\|+\\|v\\| after the moves | evaluation |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |", *lines]


def evaluations() -> list[tuple[str, str, dict | None]]:
    """(camera label, input label, its vision evaluation or None: not run) of each network."""
    return [(cam_label, label,
             read_evaluation(RESULTS / cam / f"vision_{kind}.h5", eccentricity=True,
                             history=True))
            for cam, cam_label in CAMERAS for kind, label in INPUTS]


def markdown() -> str:
    drawn = any(e for *_, e in evaluations())  # figure() draws it from the same files
    alt = "error by eccentricity and learning curves"
    picture = [f"![{alt}]({FIGURE.relative_to(ROOT)})", ""] if drawn else []
    return "\n".join([made_by(EXPERIMENT), "", *vision_table(), "", *picture, *tablev(),
                      *fixations_table()])


def figure() -> list[str]:
    """Left: mean (u, v) error against the target's distance from the image centre; right:
    each network's validation loss by epoch, a dot where its learning rate dropped (so "both
    converged" can be seen), a fine-tuned network's epochs after its first round's. Retina solid,
    plain downscale of the same frames dashed, one colour per camera and round. Returns the
    legend's labels (none: nothing evaluated yet, no figure)."""
    everything = [(pair, cam, label, e)
                  for pair, (cam, label, e) in zip(PAIRS, evaluations(), strict=True)]
    found = [row for row in everything if row[-1]]
    if not found:
        return []  # nothing evaluated yet
    first_round_epochs = {pair: len((e.get("history") or {}).get("epoch", []))
                          for pair, *_, e in found}

    def after_first_round(cam: str, kind: str, history: dict) -> dict:
        """A fine-tuned network's history with its epochs going on from its first round's."""
        if not kind.endswith("_more"):
            return history
        offset = first_round_epochs.get((cam, kind.removesuffix("_more")), 0)
        return {**history, "epoch": [e + offset for e in history["epoch"]]}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    colours = {("1280x800", False): "tab:blue", ("1280x800", True): "tab:green",
               ("320x200", False): "tab:orange", ("320x200", True): "tab:red"}

    def style_of(cam: str, kind: str, label: str) -> dict:
        """A network's line: its camera's and round's colour, solid for the retina."""
        return {"color": colours[cam, kind.endswith("_more")],
                "linestyle": "-" if kind.startswith("cortical") else "--", "label": label}

    fig, (ecc_ax, loss_ax) = plt.subplots(1, 2, figsize=(12, 5.2), layout="constrained")
    for (cam, kind), cam_label, label, evaluation in found:
        style = style_of(cam, kind, f"{cam_label}: {label}")
        ecc = evaluation["eccentricity"]
        edges, count = np.asarray(ecc["edges"]), np.asarray(ecc["count"])
        centres = (edges[:-1] + edges[1:]) / 2
        error = np.where(count > 0, np.asarray(ecc["mean_error_uv"], float), np.nan)
        ecc_ax.plot(centres, error, marker="o", **style)
        history = evaluation.get("history")
        if history and history.get("epoch"):
            plot_validation_loss(loss_ax, after_first_round(cam, kind, history), **style)
    ecc_ax.axvline(0.2, color="grey", linewidth=0.8, linestyle=":")
    ecc_ax.set_xlabel("target's distance |(u, v)| from the image centre")
    ecc_ax.set_ylabel("mean Euclidean (u, v) error, held-out episodes")
    ecc_ax.set_title("ResNet64 on the retina's cortical images and on a plain downscale",
                     fontsize=10)
    ecc_ax.set_ylim(bottom=0)
    handles, labels = ecc_ax.get_legend_handles_labels()
    # below both (up to eight networks); long handles, so that a dashed line reads as dashed
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8, handlelength=4)
    loss_ax.set_yscale("log")
    loss_ax.set_xlabel("epoch")
    loss_ax.set_ylabel("validation MSE")
    loss_ax.set_title("training (dots: the first epoch at each lower learning rate)", fontsize=10)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    plt.close(fig)
    print(f"wrote {FIGURE}")
    return labels


BLOCKS = (Block("paper camera tables", markdown, figure),)
