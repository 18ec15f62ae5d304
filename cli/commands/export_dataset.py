"""``retinakit export-dataset``: collected episodes as a LeRobot v3.0 folder or a Minari dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit.config import require
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option
from retinakit_cli.stage_options import (
    config_option,
    field_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

# Defaults are the config dataclass's (one source of truth); it imports nothing heavy.
from retinakit.dataset_formats.export import FORMATS, DatasetExportConfig  # isort: skip

_C = "retinakit.dataset_formats.export:DatasetExportConfig"
DATASET_PANEL = "Dataset metadata"


@handle_errors
def export_dataset_command(
    ctx: typer.Context,
    source: Path = typer.Argument(None, help="An images (or cortical) artifact from collect.",
                                  show_default=False),
    format: str = field_option(_C, "format", "--format", "-f",
                               help=" or ".join(FORMATS) + "."),
    out: Path = field_option(_C, "out", "--out", "-o", path=True,
                             help="Folder written: LeRobot's dataset root, or Minari's datasets "
                                  "root (the dataset lies under it by its id)."),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    repo_id: str = field_option(_C, "repo_id", "--repo-id", rich_help_panel=DATASET_PANEL,
                                help="LeRobot repo id / Minari dataset id."),
    task: str = field_option(_C, "task", "--task", rich_help_panel=DATASET_PANEL,
                             help="The task string of every episode."),
    fps: int = field_option(_C, "fps", "--fps", rich_help_panel=DATASET_PANEL,
                            help="Frames per second of timestamps and video (one frame per "
                                 "env step; the simulator has no clock)."),
    crf: int = field_option(_C, "crf", "--crf", rich_help_panel=DATASET_PANEL,
                            help="LeRobot: the video's x264 rate factor (lower: closer)."),
    force: bool = force_option(),
) -> None:
    """Export every episode of a collected dataset for robot-learning tools.

    Example: `retinakit export-dataset runs/demo/images.h5 --format lerobot --out lerobot/`
    \f
    LeRobot: the camera as an H.264 video, the arm's (x, y) as observation.state, the move as
    action, the label (u, v) as observation.target_uv, with the camera's and retina's settings
    in meta/info.json. Minari: image, state and label observations, actions, rewards,
    terminations and truncations per episode (needs the minari extra of retinakit).
    """
    from retinakit.dataset_formats import export_dataset

    flags = dict(source="" if source is None else str(source), format=format, out=str(out),
                 repo_id=repo_id, task=task, fps=fps, crf=crf, force=force)
    config_, _ = resolve_config(ctx, DatasetExportConfig, "export-dataset", flags,
                                config_file=config)
    if print_config:
        print_stage("export-dataset", config_)
        return
    require(bool(config_.source), "export-dataset: missing SOURCE (give it on the command "
                                  "line, or as source: in --config)")
    written = export_dataset(config_)
    out_console.print(f"wrote {written} ({config_.format})")


def register(app: typer.Typer) -> None:
    register_stage(app, "export-dataset", export_dataset_command)
