"""``retinakit collect`` (camera images + labels from random-noise exploration) and
``retinakit bench env``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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
from retinakit_cli.panels import OUTPUT_PANEL, RUNTIME_PANEL, SCENE_PANEL
from retinakit_cli.scene_options import (
    colour_option,
    label_centre_option,
    object_option,
    object_scale_option,
    parse_colour_option,
    parse_factors,
    table_option,
    task_option,
)
from retinakit_cli.stage_options import (
    config_option,
    field_option,
    given,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
    retina_layer,
)

_C = "retinakit.data.collect:CollectConfig"
_CONVERT = "retinakit.data.convert:ConvertConfig"
EXPLORE_PANEL = "Exploration"


@handle_errors
def collect_command(
    ctx: typer.Context,
    n: int = field_option(_C, "n", "--n", help="Number of samples (images) to collect."),
    out: Path = typer.Option(Path("images.h5"), "--out", "-o",
                             help="Output images artifact (.h5)."),
    width: int = field_option(_C, "width", "--width", help="Image width, pixels."),
    height: int = field_option(_C, "height", "--height", help="Image height, pixels."),
    retina: Path = typer.Option(None, "--retina", show_default=False,
                                help="Write cortical images through this retina (or vision "
                                     "model), at its image size unless given."),
    scale: float = field_option(_CONVERT, "scale", "--scale",
                                help="With --retina: cortical image size factor."),
    seed: int = field_option(_C, "seed", "--seed",
                             help="Seed: same seed and n, same file contents."),
    like: Path = like_option("camera size, scene and (with --retina) cortical scale"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    object_: str = object_option(None),
    workers: int = typer.Option(None, "--workers", "-w", rich_help_panel=RUNTIME_PANEL,
                                help="Worker processes (one PyBullet client each; default 1, "
                                     "with --backend ray one per free CPU of the cluster); the "
                                     "contents do not depend on it.", show_default=False),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    task_cpus: float = task_cpus_option(),
    renderer: str = field_option(_C, "renderer", "--renderer", rich_help_panel=RUNTIME_PANEL,
                                 help="egl, tiny or auto (EGL with a TinyRenderer fallback)."),
    object_scale: float = object_scale_option(_C),
    label_centre: str = label_centre_option(_C),
    task: str = task_option(_C),
    colour: str = colour_option(),
    randomise: str = typer.Option(
        None, "--randomise", rich_help_panel=SCENE_PANEL,
        help="Domain randomisation, the factors drawn per episode (comma list): objects (the "
             "target from --object's set, default the train pool), colours (any hue, or the "
             "object's own), table (from --table's set, default train), light (direction and "
             "intensity), camera (height jitter of ±2 cm). Labels stay the target's (u, v)."),
    table: str = table_option(_C),
    episode_length: int = field_option(_C, "episode_length", "--episode-length",
                                       rich_help_panel=EXPLORE_PANEL,
                                       help="Samples per episode: the reset plus noisy moves."),
    arm_mesh: str = field_option(_C, "arm_mesh", "--arm-mesh", rich_help_panel=SCENE_PANEL,
                                 help="Arm meshes drawn: collision (low-poly; the camera sees "
                                      "the arm only by its shadow; ~35% faster) or visual."),
    noise_sigma: float = field_option(_C, "noise_sigma", "--noise-sigma",
                                      rich_help_panel=EXPLORE_PANEL,
                                      help="Sigma of the random-exploration action noise (the "
                                           "agent's 0.2; actions are in [-1, 1])."),
    policy: Path = field_option(_C, "policy", "--policy", rich_help_panel=EXPLORE_PANEL,
                                help="A dynamics agent (agent.h5) that guides a fraction of the "
                                     "episodes: its action plus --policy-noise. Fills the "
                                     "near-centre states an agent visits, which random "
                                     "exploration rarely reaches."),
    policy_fraction: float = field_option(_C, "policy_fraction", "--policy-fraction",
                                          rich_help_panel=EXPLORE_PANEL,
                                          help="With --policy: fraction of guided episodes."),
    policy_noise: float = field_option(_C, "policy_noise_sigma", "--policy-noise",
                                       rich_help_panel=EXPLORE_PANEL,
                                       help="With --policy: sigma of the noise on its actions."),
    resume: bool = resume_option(),
    restart: bool = restart_option(),
    force: bool = force_option(),
    also_downscale: bool = typer.Option(
        False, "--also-downscale", rich_help_panel=OUTPUT_PANEL,
        help="With --retina: also write the plain-downscale baseline of the same frames at the "
             "cortical image's pixel size, to OUT_downscale.h5 (what `convert --downscale "
             "--like OUT` gives from kept images): the retina-vs-downscale comparison without "
             "keeping full-size frames."),
) -> None:
    """Collect camera images and labels by random-noise exploration of the hand-eye scene.

    Example: `retinakit collect --n 200 --like model_cards/resnet64_retina/resnet64_retina.h5`
    \f
    Writes an `images` artifact: /images (N, H, W, 3) uint8, /labels (target_uv, ee_xy,
    object_xyz, episode, step, guided, object) and /camera. With --policy AGENT.h5 a fraction of the
    episodes follow that agent (plus noise) instead: data for a vision model that an agent
    will use near the image centre. Ctrl-C or a kill keeps what was written; rerun the
    same command with --resume to finish it. With --retina RETINA.h5 it writes the `cortical`
    artifact instead (same content as collect followed by convert), for datasets too large to
    keep at full size; --also-downscale adds the plain-downscale baseline of the same frames.

    --like ARTIFACT (a zoo model, or any artifact) takes the camera size and the scene of the
    data it was made from (what the artifact records), and with --retina its cortical scale;
    flags override it. Data for the zoo's 8k models: `--like
    model_cards/resnet64_retina/resnet64_retina.h5` gives 320x200 (and x0.35 with --retina).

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

    taken = {**retina_layer(retina), **like_layer(like)}
    flags = dict(n=n, seed=seed, width=width, height=height, renderer=renderer,
                 object=object_, object_scale=object_scale, label_centre=label_centre,
                 task=task, colour=parse_colour_option(colour), randomise=parse_factors(randomise),
                 table=table, episode_length=episode_length, arm_mesh=arm_mesh,
                 noise_sigma=noise_sigma, policy=None if policy is None else str(policy),
                 policy_fraction=policy_fraction, policy_noise_sigma=policy_noise,
                 workers=1 if workers is None else workers)
    # an experiment's collect stage: a retina input, and its scale and also_downscale
    extras: dict[str, Any] = {"retina": None, "scale": None, "also_downscale": None}
    config_, out = resolve_config(ctx, CollectConfig, "collect", flags, config_file=config,
                                  like=taken, out=out, extras=extras,
                                  params={"policy_noise_sigma": "policy_noise",
                                          "object": "object_"})
    if retina is None and extras["retina"] is not None:
        retina = Path(str(extras["retina"]))
    if not given(ctx, "scale"):
        scale = next((v for v in (extras["scale"], taken.get("scale") if retina else None)
                      if v is not None), scale)
    if not given(ctx, "also_downscale") and extras["also_downscale"] is not None:
        also_downscale = bool(extras["also_downscale"])
    if print_config:
        cortical = {"scale": scale, "also_downscale": also_downscale} if retina else {}
        print_stage("collect", config_, out, extra=cortical, inputs={"retina": retina})
        return
    mode = on_existing(resume, restart, force)
    runner = make_backend(backend, ray_address, workers=workers, cpus=task_cpus)
    sink = None
    require(retina is not None or not also_downscale, "--also-downscale needs --retina RETINA.h5")
    if retina is not None:
        from retinakit.data.collect import camera_description
        from retinakit.data.convert import CorticalSink

        config_.validate()
        downscale = out.with_name(f"{out.stem}_downscale{out.suffix or '.h5'}")
        sink = CorticalSink(config_, camera_description(config_), retina, scale,
                            also_downscale=downscale if also_downscale else None)
    path = collect(config_, out, on_existing=mode, sink=sink, backend=runner)
    w, h = config_.width, config_.height
    if sink is None:
        out_console.print(f"wrote {path} ({config_.n} images {w}x{h})")
    else:
        hc, wc = sink.retina.cortical_shape
        out_console.print(f"wrote {path} ({config_.n} cortical images {wc}x{hc} from {w}x{h})")
        if sink.downscale_path is not None:
            out_console.print(f"wrote {sink.downscale_path} ({config_.n} downscaled images "
                              f"{wc}x{hc}, the same frames)")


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
    """Environment steps/s (no render; image mode per renderer) and collect images/s.

    Example: `retinakit bench env --steps 500 --width 320 --height 200`
    """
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
    register_stage(app, "collect", collect_command)
    register_stage(bench_app, "env", bench_env, common=("steps", "collect_n", "width", "height"))
