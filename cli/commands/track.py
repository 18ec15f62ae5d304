"""``retinakit track``: follow a moving object in closed loop; ``retinakit bench loop``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.output_options import force_option, on_existing
from retinakit_cli.scene_options import (
    fixations_option,
    object_option,
    saccade_option,
    stereo_option,
)
from retinakit_cli.stage_options import (
    LOCATOR_PANEL,
    OUTPUT_PANEL,
    RUNTIME_PANEL,
    SCENE_PANEL,
    config_option,
    field_option,
    file_mapping,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

_C = "retinakit.agent.tracking:TrackConfig"
LOOP_PANEL = "The loop and the target"


def _latency_table(title: str, latency: dict) -> Table:
    table = Table(title=title, title_justify="left")
    for col in ("stage", "mean ms", "p95 ms"):
        table.add_column(col, justify="right")
    for stage, row in latency.items():
        table.add_row(stage, f"{row['mean']:.2f}", f"{row['p95']:.2f}")
    return table


@handle_errors
def track_command(
    ctx: typer.Context,
    agent: Path = typer.Argument(None, help="A dynamics agent artifact.", show_default=False),
    locator: str = field_option(_C, "locator", "--locator", show_default=False,
                                help="oracle, threshold or vision (default: as trained)."),
    vision: Path = field_option(_C, "vision", "--vision",
                                help="The vision_model for --locator vision."),
    motion: str = field_option(_C, "motion", "--motion",
                               help="How the target moves: static, linear (bouncing in the "
                                    "spawn region), circle or random-walk."),
    speed: float = field_option(_C, "speed", "--speed", help="The target's speed, m/s."),
    steps: int = field_option(_C, "steps", "--steps", help="Control steps per episode."),
    out: Path = typer.Option(None, "--out", "-o", help="Write the evaluation artifact here."),
    like: Path = like_option("camera size and vision locator"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    episodes: int = field_option(_C, "episodes", "--episodes", rich_help_panel=LOOP_PANEL,
                                 help="Episodes (episode i uses seed + i)."),
    object_: str = object_option(None),
    rate: float = field_option(_C, "rate", "--rate", rich_help_panel=LOOP_PANEL,
                               show_default=False, help="Hold the loop at HZ steps per second "
                               "(default: as fast as it can)."),
    dt: float = field_option(_C, "dt", "--dt", rich_help_panel=LOOP_PANEL, show_default=False,
                             help="World time between two steps, s (default: 1 / --rate, or "
                             "0.04 s, the 25 Hz target's period)."),
    radius: float = field_option(_C, "radius", "--radius", rich_help_panel=LOOP_PANEL,
                                 help="Radius of the circle path, m."),
    seed: int = field_option(_C, "seed", "--seed", rich_help_panel=LOOP_PANEL,
                             help="Episode i uses seed + i."),
    acquire_steps: int = field_option(_C, "acquire_steps", "--acquire-steps",
                                      rich_help_panel=LOOP_PANEL,
                                      help="First steps (the first centring) left out of the "
                                           "tracking metrics."),
    width: int = field_option(_C, "width", "--width", rich_help_panel=SCENE_PANEL,
                              help="Camera width (default: the vision model's, else the "
                                   "agent's)."),
    height: int = field_option(_C, "height", "--height", rich_help_panel=SCENE_PANEL,
                               help="Camera height."),
    fixations: int = fixations_option(_C),
    saccade: float = saccade_option(_C),
    stereo: float = stereo_option(_C),
    precision: str = field_option(_C, "precision", "--precision", rich_help_panel=LOCATOR_PANEL,
                                  show_default=False, help="The vision model's numerics, fp32 "
                                  "or bf16 (default: those it was trained in)."),
    threads: int = field_option(_C, "threads", "--threads", rich_help_panel=RUNTIME_PANEL,
                                help="CPU threads for torch."),
    video: Path = field_option(_C, "video", "--video", rich_help_panel=OUTPUT_PANEL,
                               help="A browser-playable .mp4 (H.264) of the first episodes: the "
                               "camera view with the target and fixation marked, the cortical "
                               "and back-projected images, and the error over time."),
    video_episodes: int = field_option(_C, "video_episodes", "--video-episodes",
                                       rich_help_panel=OUTPUT_PANEL,
                                       help="Episodes the --video shows."),
    force: bool = force_option(),
) -> None:
    """Track a moving object: a dynamics agent centres the camera on a target that moves
    between steps.

    Example: `retinakit track model_cards/ddpg_dynamics/ddpg_dynamics.h5 --motion circle`
    \f
    Per-step traces, tracking error, time in the fovea, loop rate and the latency of each stage
    (render, retina, network, policy, IK). --like MODEL tracks with that vision model as the
    locator (--locator vision --vision MODEL) at its camera size.
    """
    from retinakit.agent.tracking import TrackConfig, track, write_tracking

    if agent is None and config is not None:  # the file names it (agent:)
        named = file_mapping(config).get("agent")
        agent = None if not named else Path(str(named))
    flags = dict(
        agent=None if agent is None else str(agent), locator=locator,
        vision=None if vision is None else str(vision), motion=motion, speed=speed,
        steps=steps, episodes=episodes, object=object_, rate=rate, dt=dt, radius=radius,
        seed=seed, width=width, height=height, precision=precision or "", threads=threads,
        acquire_steps=acquire_steps, video=None if video is None else str(video),
        video_episodes=video_episodes, fixations=fixations, saccade=saccade, stereo=stereo,
    )
    taken = like_layer(like)
    if locator not in (None, "vision"):
        taken = {k: v for k, v in taken.items() if k not in ("locator", "vision")}
    cfg, out = resolve_config(ctx, TrackConfig, "track", flags, config_file=config, like=taken,
                              out=out, params={"object": "object_"})
    if print_config:
        print_stage("track", cfg, out)
        return
    from retinakit.artifacts import guard_output

    mode = on_existing(force=force)
    if out is not None:
        guard_output(out, mode)  # before the episodes: a refusal costs nothing
    result = track(cfg)
    m = result.metrics
    table = Table(title=f"{agent} tracking a {m['object']} ({m['motion']}, "
                  f"{m['speed_m_s'] * 100:g} cm/s, dt {m['dt_s'] * 1000:g} ms) with the "
                  f"{m['locator']} locator: {m['episodes']} x {m['steps']} steps at "
                  f"{m['image_width']}x{m['image_height']}", show_header=False,
                  title_justify="left")
    table.add_column(style="bold")
    table.add_column(justify="right")
    table.add_row("tracking error, mean / p95 (px)", f"{m['error_px_mean']:.2f} / "
                  f"{m['error_px_p95']:.2f}")
    table.add_row("tracking error, mean / p95 (cm)", f"{m['error_cm_mean']:.2f} / "
                  f"{m['error_cm_p95']:.2f}")
    table.add_row("inside the fovea (|u|, |v| < 0.1)", f"{m['in_fovea']:.1%}")
    table.add_row(f"the same with the first {m['acquire_steps']} steps (px mean, fovea)",
                  f"{m['error_px_mean_all']:.2f}, {m['in_fovea_all']:.1%}")
    table.add_row("locator error (px, mean)", f"{m['locator_error_px_mean']:.2f}")
    table.add_row("loop rate (Hz; compute alone)", f"{m['loop_rate_hz']:.1f} "
                  f"({m['compute_rate_hz']:.1f}); the paper's robot ~{m['paper_rate_hz']:g}")
    out_console.print(table)
    out_console.print(_latency_table("latency per stage", m["latency_ms"]))
    if out is not None:
        out_console.print(f"wrote {write_tracking(cfg, result, out, on_existing=mode)}")
    if result.video is not None:
        out_console.print(f"wrote {result.video}")


@handle_errors
def bench_loop(
    steps: int = typer.Option(40, "--steps", help="Timed control steps per setting."),
    precisions: str = typer.Option("bf16,fp32", "--precisions",
                                   help="The network's numerics to time, a comma list."),
    full_size: bool = typer.Option(True, "--full-size/--no-full-size",
                                   help="Also 1280x800 with the 50k retina."),
    json_out: Path = bench_json_option(),
) -> None:
    """Per-stage latency and loop rate of the closed loop (render, retina, network, policy,
    IK) at 320x200 with the 8k retina and at 1280x800 with the 50k retina.

    Example: `retinakit bench loop --steps 20 --no-full-size`
    """
    from retinakit.benchmarks.loop import bench_loop as run
    from retinakit.benchmarks.record import machine_state

    options = {"steps": steps, "precisions": precisions, "full_size": full_size}
    machine = machine_state()
    rows = run(steps=steps, precisions=tuple(p for p in precisions.split(",") if p),
               full_size=full_size, log=lambda s: out_console.print(s))
    for i, r in enumerate(rows):
        out_console.print(f"[{i + 1}] {r.name}")
    table = Table(title=f"closed loop, {steps} timed steps per setting: ms per step, mean / p95",
                  title_justify="left")
    table.add_column("stage")
    for i in range(len(rows)):
        table.add_column(f"[{i + 1}]", justify="right")
    for stage, label in (("render", "render"), ("retina", "retina"), ("network", "network"),
                         ("policy", "policy"), ("ik", "IK"), ("total", "total")):
        table.add_row(label, *[f"{r.latency_ms[stage]['mean']:.1f} / "
                               f"{r.latency_ms[stage]['p95']:.1f}" for r in rows])
    table.add_row("loop rate (Hz)", *[f"{r.loop_rate_hz:.1f}" for r in rows])
    table.add_row("target (Hz)", *[f"{r.target_hz:g}" if r.target_hz else "" for r in rows])
    out_console.print(table)
    save_bench(json_out, "loop", {"steps": steps, "rows": rows}, options, machine)


def register(app: typer.Typer) -> None:
    register_stage(app, "track", track_command)
    register_stage(bench_app, "loop", bench_loop)
