"""``retinakit finetune-locator``: the zoo's any-object locator fine-tuned on your own mesh."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from retinakit.config import require
from retinakit.finetune import FinetuneLocatorConfig
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.log_options import log_dir_of
from retinakit_cli.output_options import on_existing, resume_option
from retinakit_cli.scene_options import parse_colour_option, parse_factors
from retinakit_cli.stage_options import (
    config_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

_D = FinetuneLocatorConfig()  # the defaults: one source, the config dataclass


SCENE = "Scene of the collected images"
TRAINING = "Training"


@handle_errors
def finetune_locator_command(
    ctx: typer.Context,
    mesh: str = typer.Argument(None, help="Your object: an .obj, .stl or .urdf file (a path, or "
                               "relative to pybullet_data).", show_default=False),
    out: Path = typer.Option(Path(_D.out), "--out", "-o", help="The vision_model to write "
                             "(the retina and images go to OUT_work/)."),
    images: int = typer.Option(_D.images, "--images", help="Images to collect (a fifth held "
                               "out)."),
    epochs: int = typer.Option(_D.epochs, "--epochs", help="Passes over them."),
    resume: bool = resume_option("Go on after an interruption (finished stages are kept)."),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    randomise: str = typer.Option(",".join(_D.randomise), "--randomise", help="Factors drawn per "
                                  "episode (colours, table, light, camera; '' none); the yaw "
                                  "always is.", rich_help_panel=SCENE),
    table: str = typer.Option(_D.table, "--table", help="The table top or set (see collect "
                              "--help).", rich_help_panel=SCENE),
    object_scale: float = typer.Option(_D.object_scale, "--object-scale", help="Scale of the "
                                       "file's model.", rich_help_panel=SCENE),
    colour: str = typer.Option(None, "--colour", help="The object's colour R,G,B (default: its "
                               "own).", rich_help_panel=SCENE),
    label_centre: str = typer.Option(_D.label_centre, "--label-centre", help="The point the "
                                     "labels follow (see collect --help; default: collect's).",
                                     show_default=False, rich_help_panel=SCENE),
    policy: str = typer.Option(_D.policy, "--policy", help="A dynamics agent (zoo name or file) "
                               "guiding episodes to near-centre views ('' none).",
                               rich_help_panel=SCENE),
    policy_fraction: float = typer.Option(_D.policy_fraction, "--policy-fraction",
                                          help="Fraction of the episodes it guides.",
                                          rich_help_panel=SCENE),
    base: str = typer.Option(_D.base, "--base", help="The model to start from (zoo name or "
                             "file).", rich_help_panel=TRAINING),
    lr: float = typer.Option(_D.lr, "--lr", help="SGD learning rate.", rich_help_panel=TRAINING),
    seed: int = typer.Option(_D.seed, "--seed", help="Seed of the episodes, split and batches.",
                             rich_help_panel=TRAINING),
    workers: int = typer.Option(_D.workers, "--workers", "-w", help="Collect's processes.",
                                rich_help_panel=TRAINING),
    num_threads: int = typer.Option(_D.num_threads, "--num-threads", help="torch threads (0: "
                                    "every core; 1 beside another job).",
                                    rich_help_panel=TRAINING),
    restart: bool = typer.Option(False, "--restart", help="Discard what an interrupted run "
                                 "left and start again.", rich_help_panel=TRAINING),
    force: bool = typer.Option(False, "--force", help="Replace OUT and its images.",
                               rich_help_panel=TRAINING),
    tensorboard: Path = typer.Option(None, "--tensorboard", help="TensorBoard folder (default: "
                                     "OUT_tb/).", show_default=False, rich_help_panel=TRAINING),
    no_tensorboard: bool = typer.Option(False, "--no-tensorboard", help="No TensorBoard files.",
                                        rich_help_panel=TRAINING),
) -> None:
    """Fine-tune the zoo's any-object locator on your own object.

    Example: `retinakit finetune-locator my_object.obj --out my_locator.h5`
    \f
    Collects --images cortical images of MESH through the starting model's
    retina, at its camera size and scale (part of the episodes guided by a
    dynamics agent), then trains that model on for --epochs. Evaluate it with
    the zoo's dynamics agent: `retinakit evaluate ddpg_dynamics.h5 --locator
    vision --vision OUT --fixations 25 --object MESH --baselines`.
    """
    from retinakit.finetune import finetune_locator

    flags = dict(
        object=mesh or "", out=str(out), base=base, images=images, epochs=epochs, lr=lr,
        randomise=parse_factors(randomise), table=table, object_scale=object_scale,
        colour=parse_colour_option(colour), label_centre=label_centre, policy=policy,
        policy_fraction=policy_fraction, seed=seed, workers=workers, num_threads=num_threads)
    cfg, _ = resolve_config(ctx, FinetuneLocatorConfig, "finetune-locator", flags,
                            config_file=config, params={"object": "mesh"})
    if print_config:
        print_stage("finetune-locator", cfg)
        return
    require(bool(cfg.object), "finetune-locator: missing MESH (give it on the command line, or "
                              "as object: in --config)")
    log_dir = log_dir_of(Path(cfg.out), tensorboard, no_tensorboard)
    cfg = replace(cfg, log_dir=str(log_dir or ""))
    result = finetune_locator(cfg, on_existing=on_existing(resume, restart, force))
    s = result.settings
    out_console.print(
        f"started from {result.base} ({s['arch']}, {s['width']}x{s['height']} camera, scale "
        f"{s['scale']:g}, {s['precision']}); images: {result.data}")
    minutes = ", ".join(f"{k} {v / 60:.1f} min" for k, v in result.seconds.items())
    out_console.print(
        f"wrote {result.path}: best held-out MSE {result.best_val_loss:.5f} at epoch "
        f"{result.best_epoch} of {result.epochs_done} ({minutes})")


def register(app: typer.Typer) -> None:
    register_stage(app, "finetune-locator", finetune_locator_command)
