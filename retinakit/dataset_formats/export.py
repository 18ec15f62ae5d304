"""``retinakit export-dataset``: an images/cortical artifact as a LeRobot or Minari dataset."""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from retinakit.config import require
from retinakit.errors import ConfigError

FORMATS = ("lerobot", "minari")


@dataclass
class DatasetExportConfig:
    """Options of ``retinakit export-dataset``."""

    source: str = ""
    """The images (or cortical) artifact to export: every episode, as collected."""
    format: str = "lerobot"
    """``lerobot`` (a LeRobot v3.0 folder) or ``minari`` (a Minari dataset)."""
    out: str = "dataset"
    """The folder written: the LeRobot dataset's root, or Minari's datasets root."""
    repo_id: str = "retinakit/hand-eye-centring"
    """LeRobot's repo id / Minari's dataset id (``namespace/name-v0``) for the dataset."""
    task: str = "centre the wrist camera over the object on the table"
    """The task string every episode carries."""
    fps: int = 10
    """Frames per second of the timestamps and the video. The simulator has no clock (one
    frame per env step); 10 is what the real arm's move-and-look cycle would give."""
    crf: int = 10
    """LeRobot: x264's constant-rate factor of the video (lower: closer to the frames)."""
    force: bool = False
    """Replace ``out`` when it exists (else refused)."""

    def validate(self) -> None:
        require(self.format in FORMATS,
                f"--format must be one of {', '.join(FORMATS)}, found '{self.format}'")
        require(self.fps >= 1, f"--fps must be >= 1, found {self.fps}")
        require(0 <= self.crf <= 51, f"--crf must be 0..51 (x264), found {self.crf}")
        require(bool(self.repo_id.strip()), "--repo-id must not be empty")


def _minari_id(repo_id: str) -> str:
    """Minari ids end in a version (``name-v0``)."""
    return repo_id if "-v" in repo_id.rsplit("/", 1)[-1] else f"{repo_id}-v0"


def export_dataset(config: DatasetExportConfig) -> Path:
    """Write the dataset; returns its folder. It is written beside ``out`` and moved there at
    the end, so a killed export leaves no half dataset at ``out``."""
    from retinakit.dataset_formats.source import read_source

    config.validate()
    out = Path(config.out)
    if out.exists() and any(out.iterdir()):
        if not config.force:
            raise ConfigError(f"{out} exists and is not empty: --force replaces it "
                              "(its files are lost)")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        with read_source(config.source) as source:
            if config.format == "lerobot":
                from retinakit.dataset_formats.lerobot import write_lerobot

                write_lerobot(source, staging, config.repo_id, config.task, config.fps,
                              config.crf)
                written = out
            else:
                from retinakit.dataset_formats.minari_format import write_minari

                folder = write_minari(source, staging, _minari_id(config.repo_id),
                                      config.task)
                written = out / folder.relative_to(staging)
        if out.exists():
            shutil.rmtree(out)
        staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return written
