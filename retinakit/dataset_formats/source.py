"""The episodes of an images or cortical artifact, as the dataset formats read them."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.artifacts import ArtifactInfo, info_of, open_artifact, require_dataset
from retinakit.errors import ArtifactError

#: Labels every exported frame needs; ``action`` and ``reward`` since images schema 2.
NEEDED_LABELS = ("episode", "step", "target_uv", "ee_xy", "action", "reward")


@dataclass
class Episode:
    """One episode's rows ``start .. stop - 1`` of the source (its steps 0 .. length - 1)."""

    index: int
    """The episode's number in the source (``labels/episode``)."""
    start: int
    stop: int

    @property
    def length(self) -> int:
        return self.stop - self.start


@dataclass
class Source:
    """An opened images/cortical artifact: its frames' dataset, its labels (read whole: a few
    dozen bytes a row) and the settings that made it."""

    path: Path
    info: ArtifactInfo
    frames: h5py.Dataset
    """uint8 (N, H, W, 3): ``/images`` or ``/cortical``."""
    labels: dict[str, np.ndarray]
    episodes: list[Episode]
    camera: dict[str, Any] = field(default_factory=dict)
    transform: str = "camera"
    """``camera`` (an images artifact), ``retina`` or ``downscale`` (cortical)."""

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self.frames.shape[1:])  # type: ignore[return-value]

    def episode_frames(self, episode: Episode) -> np.ndarray:
        """uint8 (length, H, W, 3): the episode's frames (an episode is a few dozen frames)."""
        return self.frames[episode.start:episode.stop]

    def iter_frames(self, block: int = 64) -> Iterator[np.ndarray]:
        """Every frame in row order, read a block at a time."""
        for first in range(0, self.frames.shape[0], block):
            yield from self.frames[first:first + block]

    def metadata(self) -> dict[str, Any]:
        """What made the frames, for the exported dataset's metadata: the source artifact's id,
        kind and config, its camera and, for a cortical artifact, its retina's settings."""
        attrs = {k: _plain(v) for k, v in self.frames.file.attrs.items()
                 if k in ("width", "height", "renderer", "transform", "image_width",
                          "image_height", "cortical_width", "cortical_height", "cortical_scale")}
        return {"source_id": self.info.id, "source_kind": self.info.kind,
                "source_schema_version": self.info.schema_version, "attrs": attrs,
                "camera": self.camera, "config": self.info.config,
                "parents": self.info.parents}


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.generic,)):
        return value.item()
    if isinstance(value, bytes):
        return value.decode()
    return value


def _camera(fh: h5py.File) -> dict[str, Any]:
    if "camera" not in fh:
        return {}
    group = fh["camera"]
    camera = {k: _plain(v) for k, v in group.attrs.items()}
    if "projection_matrix" in group:
        camera["projection_matrix"] = group["projection_matrix"][()].tolist()
    return camera


def episodes_of(path: Path, episode: np.ndarray, step: np.ndarray) -> list[Episode]:
    """The source's episodes: runs of equal ``labels/episode``, each starting at step 0 with
    steps counting up by one (else the rows are not whole episodes: one line saying where)."""
    if len(episode) == 0:
        raise ArtifactError(f"{path}: no rows to export")
    cuts = np.flatnonzero(np.diff(episode) != 0) + 1
    bounds = np.concatenate([[0], cuts, [len(episode)]])
    found = []
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        steps = step[start:stop]
        if not np.array_equal(steps, np.arange(len(steps))):
            raise ArtifactError(
                f"{path}: rows {start}..{stop - 1} (episode {int(episode[start])}) are not one "
                "whole episode from step 0; export the artifact collect wrote, not a subset")
        found.append(Episode(int(episode[start]), int(start), int(stop)))
    return found


def open_source(fh: h5py.File) -> Source:
    """Read an artifact opened with :func:`~retinakit.artifacts.open_artifact` (kind images or
    cortical). One line, nothing written, when it lacks what an episode dataset needs."""
    path = Path(fh.filename)
    info = info_of(fh)
    name = "images" if info.kind == "images" else "cortical"
    frames = require_dataset(fh, name)
    missing = [k for k in NEEDED_LABELS if f"labels/{k}" not in fh]
    if missing:
        raise ArtifactError(
            f"{path}: no labels/{', labels/'.join(missing)} (collected before actions and "
            f"rewards were recorded, {info.kind} schema {info.schema_version}); collect it again "
            "with this version (same seed, same images) to export it")
    labels = {k: np.asarray(fh["labels"][k][()]) for k in fh["labels"]}
    transform = "camera" if info.kind == "images" else str(fh.attrs.get("transform", "retina"))
    return Source(path=path, info=info, frames=frames, labels=labels,
                  episodes=episodes_of(path, labels["episode"], labels["step"]),
                  camera=_camera(fh), transform=transform)


@contextlib.contextmanager
def read_source(path: str | Path) -> Iterator[Source]:
    """:func:`open_source` of the artifact at ``path``, closed on exit."""
    with open_artifact(path, ("images", "cortical")) as fh:
        yield open_source(fh)


def metadata_json(source: Source) -> str:
    """:meth:`Source.metadata` as canonical JSON."""
    return json.dumps(source.metadata(), sort_keys=True, default=_plain)
