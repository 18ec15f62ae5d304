"""``retinakit collect`` (camera images + labels from random-noise exploration) and
``retinakit bench env``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit.config import require
from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.backend_options import (
    backend_option,
    make_backend,
    ray_address_option,
    task_cpus_option,
)
from retinakit_cli.output_options import force_option, on_existing, restart_option, resume_option
from retinakit_cli.scene_options import (
    colour_option,
    label_centre_option,
    object_option,
    object_scale_option,
    parse_colour_option,
    parse_factors,
    table_option,
)


@handle_errors
def collect_command(
    n: int = typer.Option(1000, "--n", help="Number of samples (images) to collect."),
    seed: int = typer.Option(0, "--seed", help="Seed: same seed and n, same file contents."),
    out: Path = typer.Option(Path("images.h5"), "--out", "-o",
                             help="Output images artifact (.h5)."),
    width: int = typer.Option(1280, "--width", help="Image width, pixels."),
    height: int = typer.Option(800, "--height", help="Image height, pixels."),
    workers: int = typer.Option(None, "--workers", "-w",
                                help="Worker processes (one PyBullet client each; default 1, "
                                     "with --backend ray one per free CPU of the cluster); the "
                                     "contents do not depend on it.", show_default=False),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    task_cpus: float = task_cpus_option(),
    renderer: str = typer.Option("auto", "--renderer",
                                 help="egl, tiny or auto (EGL with a TinyRenderer fallback)."),
    object_: str = object_option(None),
    object_scale: float = object_scale_option(),
    label_centre: str = label_centre_option(),
    colour: str = colour_option(),
    randomise: str = typer.Option(
        None, "--randomise",
        help="Domain randomisation, the factors drawn per episode (comma list): objects (the "
             "target from --object's set, default the train pool), colours (any hue, or the "
             "object's own), table (from --table's set, default train), light (direction and "
             "intensity), camera (height jitter of ±2 cm). Labels stay the target's (u, v)."),
    table: str = table_option(),
    episode_length: int = typer.Option(10, "--episode-length",
                                       help="Samples per episode: the reset plus noisy moves."),
    arm_mesh: str = typer.Option("collision", "--arm-mesh",
                                 help="Arm meshes drawn: collision (low-poly; the camera sees "
                                      "the arm only by its shadow; ~35% faster) or visual."),
    noise_sigma: float = typer.Option(0.2, "--noise-sigma",
                                      help="Sigma of the random-exploration action noise (the "
                                           "agent's 0.2; actions are in [-1, 1])."),
    policy: Path = typer.Option(None, "--policy",
                                help="A dynamics agent (agent.h5) that guides a fraction of the "
                                     "episodes: its action plus --policy-noise. Fills the "
                                     "near-centre states an agent visits, which random "
                                     "exploration rarely reaches."),
    policy_fraction: float = typer.Option(0.5, "--policy-fraction",
                                          help="With --policy: fraction of guided episodes."),
    policy_noise: float = typer.Option(0.05, "--policy-noise",
                                       help="With --policy: sigma of the noise on its actions."),
    resume: bool = resume_option(),
    restart: bool = restart_option(),
    force: bool = force_option(),
    retina: Path = typer.Option(None, "--retina",
                                help="Write a cortical artifact directly through this retina "
                                     "(no full-size images kept)."),
    scale: float = typer.Option(0.7, "--scale",
                                help="With --retina: cortical image size factor (0.7: the "
                                     "paper's 30% downscale)."),
    also_downscale: bool = typer.Option(
        False, "--also-downscale",
        help="With --retina: also write the plain-downscale baseline of the same frames at the "
             "cortical image's pixel size, to OUT_downscale.h5 (what `convert --downscale "
             "--like OUT` gives from kept images): the retina-vs-downscale comparison without "
             "keeping full-size frames."),
) -> None:
    """Collect camera images and labels by random-noise exploration of the hand-eye scene.

    Writes an `images` artifact: /images (N, H, W, 3) uint8, /labels (target_uv, ee_xy,
    object_xyz, episode, step, guided, object) and /camera. With --policy AGENT.h5 a fraction of the
    episodes follow that agent (plus noise) instead: data for a vision model that an agent
    will use near the image centre. Ctrl-C or a kill keeps what was written; rerun the
    same command with --resume to finish it. With --retina RETINA.h5 it writes the `cortical`
    artifact instead (same content as collect followed by convert), for datasets too large to
    keep at full size; --also-downscale adds the plain-downscale baseline of the same frames.

    With --backend ray the episodes run on a Ray cluster (one simulator per worker
    process; --ray-address auto joins the cluster `ray start --head` made): the same file, rows
    in episode order; a worker that dies is retried, and --resume continues on either backend.

    For a locator that generalises (domain randomisation), e.g.:
    `retinakit collect --n 20000 --randomise objects,colours,table,light,camera --retina R.h5`
    draws every episode's object (primitives and 800 random_urdfs), colours, table top and
    light from its seed; `--object random-test --table test` gives test data of objects and
    tables it never saw. `labels/object` names each row's object.
    """
    # Imported here so `retinakit --help` does not load PyBullet.
    from retinakit.data.collect import CollectConfig, collect

    config = CollectConfig(n=n, seed=seed, width=width, height=height, renderer=renderer,
                           object=object_ or "cube", object_scale=object_scale,
                           label_centre=label_centre, colour=parse_colour_option(colour),
                           randomise=parse_factors(randomise), table=table,
                           episode_length=episode_length, arm_mesh=arm_mesh,
                           noise_sigma=noise_sigma,
                           policy=None if policy is None else str(policy),
                           policy_fraction=policy_fraction, policy_noise_sigma=policy_noise,
                           workers=1 if workers is None else workers)
    mode = on_existing(resume, restart, force)
    runner = make_backend(backend, ray_address, workers=workers, cpus=task_cpus)
    sink = None
    require(retina is not None or not also_downscale, "--also-downscale needs --retina RETINA.h5")
    if retina is not None:
        from retinakit.data.collect import camera_description
        from retinakit.data.convert import CorticalSink

        config.validate()
        downscale = out.with_name(f"{out.stem}_downscale{out.suffix or '.h5'}")
        sink = CorticalSink(config, camera_description(config), retina, scale,
                            also_downscale=downscale if also_downscale else None)
    path = collect(config, out, on_existing=mode, sink=sink, backend=runner)
    if sink is None:
        out_console.print(f"wrote {path} ({n} images {width}x{height})")
    else:
        hc, wc = sink.retina.cortical_shape
        out_console.print(f"wrote {path} ({n} cortical images {wc}x{hc} from {width}x{height})")
        if sink.downscale_path is not None:
            out_console.print(f"wrote {sink.downscale_path} ({n} downscaled images {wc}x{hc}, "
                              "the same frames)")


@handle_errors
def bench_env(
    steps: int = typer.Option(2000, "--steps", min=1, help="Steps of dynamics + oracle."),
    image_steps: int = typer.Option(10, "--image-steps", min=1,
                                    help="Steps per renderer in image mode."),
    collect_n: int = typer.Option(40, "--collect-n", min=1, help="Images per collect run."),
    width: int = typer.Option(1280, "--width", help="Image width, pixels."),
    height: int = typer.Option(800, "--height", help="Image height, pixels."),
    json_out: Path = bench_json_option(),
) -> None:
    """Environment steps/s (no render; image mode per renderer) and collect images/s."""
    from retinakit.benchmarks.env import bench_env as run
    from retinakit.benchmarks.record import machine_state

    options = {"steps": steps, "image_steps": image_steps, "collect_n": collect_n,
               "width": width, "height": height}
    machine = machine_state()
    results = run(dynamics_steps=steps, image_steps=image_steps, collect_n=collect_n,
                  width=width, height=height)
    save_bench(json_out, "env", {"rows": results}, options, machine)
    if str(json_out) == "-":
        return
    table = Table(title="hand-eye environment")
    for col in ("measure", "rate", "unit", "detail"):
        table.add_column(col)
    for r in results:
        table.add_row(r.name, f"{r.rate:,.1f}", f"{r.unit}/s", r.detail)
    out_console.print(table)


def register(app: typer.Typer) -> None:
    app.command("collect")(collect_command)
    bench_app.command("env")(bench_env)
