"""Options that say where a training logs what a user can watch live (``--tensorboard DIR``,
``--no-tensorboard``, ``--wandb PROJECT``), shared by train-agent and train-vision (one
wording); :func:`log_dir_of` turns them into the folder (:mod:`retinakit.run_log`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.markup import escape

from retinakit.run_log import LOG_DIR_SUFFIX, WANDB_EXTRA, resolve_log_dir
from retinakit_cli.panels import LOG_PANEL


def tensorboard_option() -> Any:
    return _option(
        None, "--tensorboard", help="Folder of the TensorBoard event files (`tensorboard "
        f"--logdir` on it, or on the run folder). Default: OUT's stem + {LOG_DIR_SUFFIX} "
        "beside OUT.", show_default=False)


def no_tensorboard_option() -> Any:
    return _option(False, "--no-tensorboard", help="Write no TensorBoard event files.")


def wandb_option() -> Any:
    return _option(
        None, "--wandb", help=escape(f"A Weights & Biases project mirroring the TensorBoard "
                                     f"logs ({WANDB_EXTRA}; WANDB_MODE=offline works without "
                                     "a network)."), show_default=False)


def log_dir_of(out: Path, tensorboard: Path | None, no_tensorboard: bool) -> Path | None:
    """The log folder these options give for the output ``out`` (None: no logs)."""
    return resolve_log_dir(out, tensorboard, enabled=not no_tensorboard)


def _option(*args, **kwargs):
    """typer.Option in this file's help panel."""
    kwargs.setdefault("rich_help_panel", LOG_PANEL)
    return typer.Option(*args, **kwargs)

