"""The report of the benchmarks: ``retinakit bench ... --json`` records in results/bench/
(made by ``make bench-record``), each with the machine's state when it started."""

from __future__ import annotations

import json
import statistics

from retinakit.benchmarks.agent import loop_rates_text
from retinakit.report.blocks import RESULTS, Block


def minutes_per_100k(row: dict) -> float:
    """Minutes per 100k environment steps of a ``bench agent`` row's training loop."""
    return 100_000 / row["train_steps_per_s"] / 60


#: What a `make paper` ResNet trains on by default (Makefile: N=100000 with 20% held out,
#: EPOCHS=50): the bench vision rows say how long that takes at their rate.
PAPER_TRAIN_IMAGES, PAPER_EPOCHS = 80_000, 50


def bench_record(name: str) -> dict | None:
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
    env = bench_record("env")
    if env:
        for r in env["rows"]:
            lines.append(f"| env | {r['name']} ({r['detail']}) | {r['rate']:,.1f} {r['unit']}/s "
                         f"| {_state(env)} |")
    retina = bench_record("retina")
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
        vision = bench_record(name)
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
        agent = bench_record(name)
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
                         f"{r['train_steps_per_s']:,.1f} steps/s, {minutes_per_100k(r):,.1f} min "
                         f"per 100k | {_state(agent)} |")
    ray = bench_record("ray")
    if ray:
        for r in ray["rows"]:
            figure = (f"{r['steady']:.2f}x steady, {r['total']:.2f}x with start-up"
                      if r["backend"] == "ratio" else
                      f"{r['steady']:,.1f} img/s steady, {r['total']:,.1f} with start-up")
            lines.append(f"| ray | {r['name']} ({r['detail']}) | {figure} | {_state(ray)} |")
    artifacts = bench_record("artifacts")
    if artifacts:
        for r in artifacts["rows"]:
            lines.append(f"| artifacts | {r['compression']}, {artifacts['options']['width']}x"
                         f"{artifacts['options']['height']} ({artifacts['source']}): write / "
                         f"read, ratio | {r['write_images_per_s']:,.1f} / "
                         f"{r['read_images_per_s']:,.1f} img/s, {r['ratio']:.1f} "
                         f"| {_state(artifacts)} |")
    cli = bench_record("cli")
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


def markdown() -> str:
    return "\n".join(["", "*Made by `make bench-record` (`retinakit bench ... --json`); this "
                      "block is written by `retinakit report`.*", "", *bench_rows(), ""])


BLOCKS = (Block("bench tables", markdown),)
