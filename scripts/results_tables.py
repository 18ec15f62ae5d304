"""Print (or write into RESULTS.md) the Table V, Fig. 4 and benchmark tables from shipped files.

Every number comes from a file the repository ships: evaluation artifacts in results/zoo/ (made
by scripts/results_zoo.sh from the zoo's models) and results/anyobject/ (the oracle and
cube-only rows of its Table V comparison, the same protocol and seeds), the paper's Table V in
results/paper.json, and `retinakit bench ... --json` records in results/bench/ (made by
`make bench-record`). None is typed in.

    .venv/bin/python scripts/results_tables.py             # print the markdown
    .venv/bin/python scripts/results_tables.py --write     # replace the blocks in RESULTS.md
    .venv/bin/python scripts/results_tables.py --check     # exit 1 if RESULTS.md differs
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

from results_block import main, read_evaluation, round1_part, saccade_px

from retinakit.benchmarks.agent import loop_rates_text

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
BEGIN, END = "<!-- core tables: begin -->", "<!-- core tables: end -->"
BENCH_BEGIN, BENCH_END = "<!-- bench tables: begin -->", "<!-- bench tables: end -->"
GLANCE_BEGIN, GLANCE_END = "<!-- glance: begin -->", "<!-- glance: end -->"

#: The results/anyobject/ folder of the zoo's resnet64_retina_anyobject as its card says to use
#: it (25 fixations per frame, round 8), and that count.
ANYOBJECT_ZOO, ANYOBJECT_FIXATIONS = "anyobject_textured_fix25", 25
#: The same locator with a second wrist camera (``evaluate --stereo``).
ANYOBJECT_STEREO, ANYOBJECT_STEREO_DISPARITY = "anyobject_stereo", 0.075
#: Table V rows: (label, file under results/, entry of a comma-list run or None).
TABLE_V = (
    ("dynamics (oracle (u, v))", "anyobject/oracle/objects.h5", "cube"),
    ("dynamics (colour threshold, as the paper)", "zoo/tablev_threshold.h5", None),
    ("**ResNet64 with retina** (zoo `resnet64_retina`, vision locator)",
     "anyobject/cube_only/objects.h5", "cube"),
    ("ResNet128 with retina (zoo `resnet128_retina`, vision locator)",
     "zoo/tablev_resnet128_retina.h5", None),
    ("ResNet64 on downscaled images (zoo `resnet64_downscale`, vision locator)",
     "zoo/tablev_resnet64_downscale.h5", None),
    ("ResNet64-coord-spatial-offset with retina, any object (zoo `resnet64_retina_anyobject`, "
     f"{ANYOBJECT_FIXATIONS} fixations)", f"anyobject/{ANYOBJECT_ZOO}/objects.h5", "cube"),
)
#: Fig. 4 rows: (label, evaluation file under results/zoo/).
VISION = (
    ("**ResNet64, retina** (zoo `resnet64_retina`)", "vision_resnet64_retina.h5"),
    ("ResNet128, retina (zoo `resnet128_retina`)", "vision_resnet128_retina.h5"),
    ("ResNet64, downscaled to the same pixel budget (zoo `resnet64_downscale`)",
     "vision_resnet64_downscale.h5"),
    ("ResNet64-coord-spatial-offset, retina, any object (zoo `resnet64_retina_anyobject`)",
     "vision_resnet64_retina_anyobject.h5"),
)


def read(path: Path) -> tuple[dict, dict, str] | None:
    """(metrics, config, id) of an evaluation artifact, or None where it was not run."""
    found = read_evaluation(path)
    return None if found is None else (found["metrics"], found["config"], found["id"])


def entry(metrics: dict, group: str | None) -> dict | None:
    """The metrics of one entry of a comma-list evaluation (``group``), or all of them."""
    if group is None:
        return metrics
    for row in metrics.get("by_group", []):
        if row["object"] == group:
            return row
    return metrics if metrics.get("object") == group else None


def table_v() -> list[str]:
    lines = ["| state vector (100 episodes x 5 steps, the same seeds) | episode reward | centred "
             "| moves | final error | evaluation |", "| --- | --- | --- | --- | --- | --- |"]
    paper = json.loads((RESULTS / "paper.json").read_text())
    for row in paper["table_v"]:
        lines.append(f"| paper: {row['state']} | {row['mean_reward']:.3f} ± "
                     f"{row['std_reward']:.3f} | | | | `results/paper.json` |")
    for label, name, group in TABLE_V:
        found = read(RESULTS / name)
        m = None if found is None else entry(found[0], group)
        if m is None:
            lines.append(f"| {label} | (not run: `{name}`) | | | | |")
            continue
        whole = found[0]
        px = m.get("final_error_px_mean", whole["final_error_px_mean"])
        moves = m.get("mean_moves_needed", whole["mean_moves_needed"])
        lines.append(
            f"| {label} | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} | "
            f"{m['success_rate']:.0%} | {moves:.2f} | {px:.1f} px "
            f"({whole['image_width']}x{whole['image_height']}) | `{found[2]}` |")
    return lines


def vision_table() -> list[str]:
    lines = ["| vision model | its training file (rows, 20% held out) | test images | test MSE "
             "| mean abs (u, v) error | mean / median error (px of 320x200) | evaluation |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, name in VISION:
        found = read(RESULTS / "zoo" / name)
        if found is None:
            lines.append(f"| {label} | | (not run: `zoo/{name}`) | | | | |")
            continue
        m = found[0]
        lines.append(f"| {label} | {m['split_rows']:,} | {m['n']:,} | {m['mse']:.4f} "
                     f"| {m['mae']:.4f} | {m['mean_error_px']:.1f} / "
                     f"{m['median_error_px']:.1f} | `{found[2]}` |")
    return lines


def eccentricity_table() -> list[str]:
    """Mean Euclidean (u, v) error by the target's distance |(u, v)| from the image centre."""
    rows, head = [], None
    for label, name in VISION:
        found = read_evaluation(RESULTS / "zoo" / name, eccentricity=True)
        if found is None:
            continue
        ecc = found["eccentricity"]
        edges, count = ecc["edges"], ecc["count"]
        bins = zip(edges[:-1], edges[1:], count, strict=True)
        head = head or [f"{lo:g}-{hi:g} ({n})" for lo, hi, n in bins]
        rows.append(f"| {label} | " + " | ".join(
            "-" if n == 0 else f"{e:.3f}" for e, n in zip(ecc["mean_error_uv"], count, strict=True))
                    + " |")
    if not rows:
        return []
    return ["| mean (u, v) error by the target's \\|(u, v)\\| (images) | " + " | ".join(head)
            + " |", "|" + " --- |" * (len(head) + 1), *rows]


def markdown() -> str:
    return "\n".join([BEGIN, "", "Table V:", "", *table_v(), "",
                      "Fig. 4's measure, every zoo locator on one fresh test set:", "",
                      *vision_table(), "", *eccentricity_table(), "", END])


# ------------------------------------------------------------------------------ benchmarks

def _minutes_per_100k(row: dict) -> float:
    """Minutes per 100k environment steps of a ``bench agent`` row's training loop."""
    return 100_000 / row["train_steps_per_s"] / 60


#: What a `make paper` ResNet trains on by default (Makefile: N=100000 with 20% held out,
#: EPOCHS=50): the bench vision rows say how long that takes at their rate.
PAPER_TRAIN_IMAGES, PAPER_EPOCHS = 80_000, 50


def _bench(name: str) -> dict | None:
    path = RESULTS / "bench" / f"{name}.json"
    if not path.exists():
        return None
    return {**json.loads(path.read_text()), "file": path.name}


def _state(record: dict) -> str:
    machine = record["machine"]
    load = machine.get("load_average") or ["?"]
    bf16 = {True: ", bf16 units", False: ", no bf16 units"}.get(machine.get("cpu_bf16_units"), "")
    cpu = f" {machine['cpu']}" if machine.get("cpu") else ""
    # records from before retinakit/allocator.py have no such key: glibc's malloc as it comes
    malloc = "" if machine.get("keeps_freed_memory") else ", glibc's default malloc"
    return (f"`{record['file']}`, {record['created_utc'][:10]}, {machine['cpu_count']} "
            f"CPUs{cpu}{bf16}{malloc}, load {load[0]}")


def _paper_training_days(images_per_s: float) -> float:
    """Days a `make paper` ResNet training takes at a training rate (images/s)."""
    return PAPER_TRAIN_IMAGES * PAPER_EPOCHS / images_per_s / 86_400


def bench_rows() -> list[str]:
    lines: list[str] = []
    env = _bench("env")
    if env:
        for r in env["rows"]:
            lines.append(f"| env | {r['name']} ({r['detail']}) | {r['rate']:,.1f} {r['unit']}/s "
                         f"| {_state(env)} |")
    retina = _bench("retina")
    if retina:
        hc, wc = retina["cortical_shape"]
        what = (f"{retina['nodes']:,} nodes, RGB {retina['image_width']}x"
                f"{retina['image_height']} -> {wc}x{hc}")
        lines.append(f"| retina | build ({what}) | {retina['build_s']:.2f} s | {_state(retina)} |")
        for r in retina["rows"]:
            threads = f"{r['threads']} thread(s)" if r["threads"] else r["device"]
            path = f", {r['path']}" if r.get("path") else ""
            lines.append(f"| retina | image -> cortical{path}, {threads}, batch {r['batch']} "
                         f"| {r['to_cortical_ms']:.2f} ms/frame | {_state(retina)} |")
        lines.append(f"| retina | sampling speed-up over the per-node reference loop "
                     f"| {retina['speedup']:,.0f}x | {_state(retina)} |")
    # one record per cortical size: vision.json (the zoo's), vision_<camera>_x<scale>.json
    for name in sorted(p.stem for p in (RESULTS / "bench").glob("vision*.json")):
        vision = _bench(name)
        shape = f"{vision['options']['height']}x{vision['options']['width']}"
        for r in vision["rows"]:
            days = _paper_training_days(r["train_images_per_s"])
            lines.append(f"| vision | {r['architecture']} {r['precision']} on {r['device']}, "
                         f"{shape}: training / inference | {r['train_images_per_s']:,.1f} / "
                         f"{r['infer_images_per_s']:,.1f} img/s; {PAPER_TRAIN_IMAGES:,} images x "
                         f"{PAPER_EPOCHS} epochs: {days:,.1f} days | {_state(vision)} |")
    # agent.json (every state, one environment), agent_envs<N>.json (features, N environments),
    # and earlier records kept beside them (agent_<cpu>_<date>.json: this VM's CPU changes)
    for name in sorted(p.stem for p in (RESULTS / "bench").glob("agent*.json")):
        agent = _bench(name)
        threads = agent["options"].get("threads", 1)  # older records: one thread
        on_threads = f"{threads} torch thread{'s' * (threads > 1)}"
        for r in agent["rows"]:
            stock = r["update_rates"]["sb3"]
            rates = ", ".join(f"{mode} {rate:,.0f}/s ({rate / stock:.2f}x)"
                              for mode, rate in r["update_rates"].items())
            lines.append(f"| agent | DDPG updates, {r['name']} (same run), {on_threads} | "
                         f"{rates} | {_state(agent)} |")
            envs = agent["options"].get("envs", 1)
            if r.get("loop_rates_by_threads"):  # records made with --compare-threads
                lines.append(f"| agent | DDPG training loop by torch threads, {r['name']}, "
                             f"{envs} env(s) (same run, alternating rounds) | "
                             f"{loop_rates_text(r['loop_rates_by_threads'])} | {_state(agent)} |")
            lines.append(f"| agent | DDPG training, {r['name']}, {envs} env(s), {on_threads} | "
                         f"{r['train_steps_per_s']:,.1f} steps/s, {_minutes_per_100k(r):,.1f} min "
                         f"per 100k | {_state(agent)} |")
    ray = _bench("ray")
    if ray:
        for r in ray["rows"]:
            figure = (f"{r['steady']:.2f}x steady, {r['total']:.2f}x with start-up"
                      if r["backend"] == "ratio" else
                      f"{r['steady']:,.1f} img/s steady, {r['total']:,.1f} with start-up")
            lines.append(f"| ray | {r['name']} ({r['detail']}) | {figure} | {_state(ray)} |")
    artifacts = _bench("artifacts")
    if artifacts:
        for r in artifacts["rows"]:
            lines.append(f"| artifacts | {r['compression']}, {artifacts['options']['width']}x"
                         f"{artifacts['options']['height']} ({artifacts['source']}): write / "
                         f"read, ratio | {r['write_images_per_s']:,.1f} / "
                         f"{r['read_images_per_s']:,.1f} img/s, {r['ratio']:.1f} "
                         f"| {_state(artifacts)} |")
    cli = _bench("cli")
    if cli:
        rows, repeats = cli["rows"], cli["options"]["repeats"]
        for r in rows:
            if r["baseline_seconds"] is not None:
                lines.append(
                    f"| cli | `{r['command']}` start-up: lazy imports / the eager ones of before "
                    f"#55 (same run, median of {repeats}) | {r['seconds']:.2f} / "
                    f"{r['baseline_seconds']:.2f} s ({r['baseline_seconds'] / r['seconds']:.1f}x "
                    f"faster) | {_state(cli)} |")
        typical = statistics.median(r["seconds"] for r in rows)
        lines.append(f"| cli | start-up of each of the {len(rows)} `--help`s: median / slowest "
                     f"(`{cli['slowest']}`) | {typical:.2f} / {cli['slowest_s']:.2f} s "
                     f"| {_state(cli)} |")
    head = ["| stage | measure | figure | record (machine state when it started) |",
            "| --- | --- | --- | --- |"]
    return head + lines if lines else ["(no bench records in results/bench/ yet)"]


def bench_markdown() -> str:
    return "\n".join([BENCH_BEGIN, "", *bench_rows(), "", BENCH_END])


# ------------------------------------------------------------------------------ README glance

def _reward(m: dict | None) -> str:
    return "(not run)" if m is None else f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}"


def _run(name: str, group: str | None = None) -> dict | None:
    found = read(RESULTS / name)
    return None if found is None else entry(found[0], group)


def _round2(first_retina: dict, first_downscale: dict) -> str:
    """The glance's clause on the 1280x800 networks' round 2, once run: the retina's (the zoo's)
    and, once it has finished, the downscale's, each by its error on the same held-out images as
    round 1's (its merge's first input) and by Table V."""
    clauses = []
    for kind, first_of_kind, label in (
            ("cortical", first_retina, "the retina's network fine-tuned with {more:,} more "
                                       "guided images (the zoo's `resnet64_retina50k`)"),
            ("downscale", first_downscale, "the downscale's, fine-tuned the same way")):
        v = _run(f"paper_camera/1280x800/vision_{kind}_more.h5")
        t = _run(f"paper_camera/1280x800/tablev_{kind}_more.h5")
        same = v and round1_part(v, first_of_kind)
        if not (same and t):
            break
        clauses.append(f"; {label.format(more=v['split_rows'] - first_of_kind['split_rows'])}: "
                       f"{same['mae']:.4f} ({same['mean_error_px']:.1f} px) on the same held-out "
                       f"images, {_reward(t)}, {t['success_rate']:.0%}{_looks(kind)}")
    return "".join(clauses)


def _looks(kind: str) -> str:
    """The clause on a 1280x800 round-2 network looking from a grid of fixations, once run."""
    found = read(RESULTS / f"paper_camera/1280x800/tablev_{kind}_more_looks.h5")
    if found is None:
        return ""
    m, c, _ = found
    return (f" (looking from {c['fixations']} fixations {saccade_px(c, m)} px apart, `--fixations "
            f"{c['fixations']} --saccade {c['saccade']:g}`: {_reward(m)}, {m['success_rate']:.0%})")


def _paper_camera_pair(camera: str) -> list[tuple[dict, dict]] | None:
    """The (vision evaluation, Table V) of a camera's retina and downscale networks (round 1),
    or None until both are run."""
    pair = [(_run(f"paper_camera/{camera}/vision_{kind}.h5"),
             _run(f"paper_camera/{camera}/tablev_{kind}.h5")) for kind in ("cortical", "downscale")]
    return pair if all(v and t for v, t in pair) else None


def _at_320x200() -> str:
    """The glance's clause on the same pair at 320x200 (the 8k retina, the same episodes),
    once both are run."""
    pair = _paper_camera_pair("320x200")
    if pair is None:
        return ""
    (cv, ct), (dv, dt) = pair
    return (f"; the same pair at 320x200 (8k retina, cortex {cv['cortical_height']}x"
            f"{cv['cortical_width']}, the same episodes): the retina off by {cv['mae']:.4f}, "
            f"{_reward(ct)}, {ct['success_rate']:.0%}; the downscale by {dv['mae']:.4f}, "
            f"{_reward(dt)}, {dt['success_rate']:.0%}")


def glance() -> str:
    """The README's "Results at a glance", from the same files as RESULTS.md's tables."""
    paper = {r["state"]: r for r in json.loads((RESULTS / "paper.json").read_text())["table_v"]}
    oracle = _run("anyobject/oracle/objects.h5", "cube")
    threshold = _run("zoo/tablev_threshold.h5")
    cube = _run("anyobject/cube_only/objects.h5", "cube")
    vision = _run("zoo/vision_resnet64_retina.h5")
    lines = [
        GLANCE_BEGIN,
        f"- **DDPG on the low state, Table V protocol** (100 episodes x 5 steps): "
        f"{_reward(oracle)} with the oracle, {_reward(threshold)} with the paper's colour "
        f"threshold (paper: {_reward(paper['dynamics'])}).",
        f"- **Vision at a reduced scale** (320x200 camera, 8k retina, cortex 42x76): the zoo's "
        f"ResNet64 is off by {vision['mae']:.3f} in (u, v) ({vision['mean_error_px']:.1f} px) "
        f"on average on {vision['n']:,} images of new episodes; the agent steered by it scores "
        f"**{_reward(cube)}**, {cube['success_rate']:.0%} centred (paper: "
        f"{_reward(paper['ResNet64 with retina'])}).",
    ]
    paper_camera = _paper_camera_pair("1280x800")
    if paper_camera is not None:
        (cv, ct), (dv, dt) = paper_camera
        lines.append(
            f"- **The paper's camera** (1280x800, 50k retina, cortex "
            f"{cv['cortical_height']}x{cv['cortical_width']}, {cv['split_rows']:,} images): "
            f"ResNet64 on the cortical images is off by {cv['mae']:.4f} in (u, v) "
            f"({cv['mean_error_px']:.1f} px) on held-out episodes and steers the agent to "
            f"{_reward(ct)}, {ct['success_rate']:.0%} centred; on a plain downscale of the same "
            f"frames to the same pixel budget {dv['mae']:.4f} ({dv['mean_error_px']:.1f} px), "
            f"{_reward(dt)}, {dt['success_rate']:.0%}{_round2(cv, dv)}{_at_320x200()} (the paper's "
            "larger cortex wants a GPU: RESULTS.md, the paper's camera).")
    low = _run("fig8/tablev_dynamics.h5")
    fig8 = []
    for label, name in (("ResNet64 features + (x, y)", "resnet64_retina"),
                        ("`--precise-bn` ResNet128 features + (x, y)", "resnet128_retina"),
                        ("the earlier ResNet128's (the zoo's agent)", "resnet128_fp32")):
        m = _run(f"fig8/tablev_features_{name}.h5")
        if m is not None:
            fig8.append(f"{label} {_reward(m)}, {m['success_rate']:.0%} centred")
    if low and fig8:
        lines.append("- **DDPG on ResNet features** (Fig. 8, 100k steps, Table V of the primary "
                     "seed's final agent): " + "; ".join(fig8) + f" (the low state, same seeds: "
                     f"{_reward(low)}, {low['success_rate']:.0%}; the curves, and why the "
                     "ResNet128 rows differ: RESULTS.md, Fig. 8).")
    unseen = [("unseen `random_urdfs`", "random-test"), ("the duck", "duck"),
              ("the teddy", "teddy")]
    cells = []
    for label, group in unseen:
        a = _run(f"anyobject/{ANYOBJECT_ZOO}/objects.h5", group)
        c = _run("anyobject/cube_only/objects.h5", group)
        if a and c:
            cells.append(f"{label} {a['success_rate']:.0%} (cube-only: {c['success_rate']:.0%})")
    tables = _run(f"anyobject/{ANYOBJECT_ZOO}/tables.h5", "random-test")
    stereo_tables = _run(f"anyobject/{ANYOBJECT_STEREO}/tables.h5", "random-test")
    stereo_objects = _run(f"anyobject/{ANYOBJECT_STEREO}/objects.h5", "random-test")
    stereo = "" if stereo_tables is None or stereo_objects is None else (
        f"; with a second wrist camera beside the first (`--stereo "
        f"{ANYOBJECT_STEREO_DISPARITY:g}`), {stereo_tables['success_rate']:.0%} on those "
        f"textures and {stereo_objects['success_rate']:.0%} for unseen `random_urdfs` on the "
        f"default table")
    if cells:
        lines.append("- **Any object** (zoo `resnet64_retina_anyobject`, trained by domain "
                     f"randomisation, {ANYOBJECT_FIXATIONS} fixations per frame): episodes centred "
                     "on objects it never saw, default table: "
                     + ", ".join(cells)
                     + ("" if tables is None else f"; on table textures it never saw "
                        f"{tables['success_rate']:.0%}") + stereo + ".")
    track = read(RESULTS / "tracking" / "cube_only_5cm.h5")
    if track:
        t = track[0]
        lines.append(f"- **Tracking**: a cube circling at {t['speed_m_s'] * 100:g} cm/s, the loop "
                     f"held at {t['rate_hz']:g} Hz with the zoo's ResNet64: "
                     f"{t['error_px_mean']:.1f} px mean error, {t['in_fovea']:.0%} of steps in "
                     f"the fovea (the paper's loop ran at ~{t['paper_rate_hz']:g} Hz).")
    retina = _bench("retina")
    if retina:
        rows = [r for r in retina["rows"] if r["device"] == "cpu" and r["threads"] == 1
                and r["batch"] == 8]
        if rows:
            lines.append(f"- **The retina**: {retina['nodes']:,} nodes, RGB "
                         f"{retina['image_width']}x{retina['image_height']} -> cortical image in "
                         f"{rows[-1]['to_cortical_ms']:.1f} ms per frame on one CPU thread "
                         f"(batch 8).")
    agent = _bench("agent")
    if agent:
        rates = [f"{_minutes_per_100k(r):.1f} min per 100k steps on {r['name']}"
                 for r in agent["rows"]]
        envs = agent["options"].get("envs", 1)
        lines.append(f"- **DDPG training loop** (`bench agent`, {envs} environment"
                     f"{'s' * (envs > 1)}, evaluations and checkpoints aside): "
                     f"{', '.join(rates)}.")
    lines.append(GLANCE_END)
    return "\n".join(lines)


if __name__ == "__main__":
    main(sys.argv[1:], markdown, BEGIN, END)
    main(sys.argv[1:], bench_markdown, BENCH_BEGIN, BENCH_END)
    main(sys.argv[1:], glance, GLANCE_BEGIN, GLANCE_END, results=ROOT / "README.md")
