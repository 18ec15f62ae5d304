"""``retinakit export-dataset``: collected episodes as a LeRobot v3.0 folder or a Minari dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option

# Defaults are the config dataclass's (one source of truth); it imports nothing heavy.
from retinakit.dataset_formats.export import FORMATS, DatasetExportConfig  # isort: skip

_D = DatasetExportConfig()


@handle_errors
def export_dataset_command(
    source: Path = typer.Argument(..., help="An images (or cortical) artifact from collect."),
    format: str = typer.Option(_D.format, "--format", "-f", help=" or ".join(FORMATS) + "."),
    out: Path = typer.Option(Path(_D.out), "--out", "-o",
                             help="Folder written: LeRobot's dataset root, or Minari's datasets "
                                  "root (the dataset lies under it by its id)."),
    repo_id: str = typer.Option(_D.repo_id, "--repo-id",
                                help="LeRobot repo id / Minari dataset id."),
    task: str = typer.Option(_D.task, "--task", help="The task string of every episode."),
    fps: int = typer.Option(_D.fps, "--fps",
                            help="Frames per second of timestamps and video (one frame per "
                                 "env step; the simulator has no clock)."),
    crf: int = typer.Option(_D.crf, "--crf",
                            help="LeRobot: the video's x264 rate factor (lower: closer)."),
    force: bool = force_option(),
) -> None:
    """Export every episode of a collected dataset for robot-learning tools.

    LeRobot: the camera as an H.264 video, the arm's (x, y) as observation.state, the move as
    action, the label (u, v) as observation.target_uv, with the camera's and retina's settings
    in meta/info.json. Minari: image, state and label observations, actions, rewards,
    terminations and truncations per episode (needs the minari extra of retinakit).

    Example: retinakit export-dataset runs/demo/images.h5 --format lerobot --out runs/demo/lerobot
    """
    from retinakit.dataset_formats import export_dataset

    config = DatasetExportConfig(source=str(source), format=format, out=str(out),
                                 repo_id=repo_id, task=task, fps=fps, crf=crf, force=force)
    written = export_dataset(config)
    out_console.print(f"wrote {written} ({format})")


def register(app: typer.Typer) -> None:
    app.command("export-dataset")(export_dataset_command)
