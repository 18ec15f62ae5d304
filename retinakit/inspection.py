"""Describe an artifact: its root attributes and every dataset's shape, dtype and chunks."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py

from retinakit.artifacts import info_of, is_being_written, open_artifact


def describe(path: str | os.PathLike) -> dict[str, Any]:
    """A JSON-ready description of a validated artifact (raises ArtifactError otherwise). A
    file another process is writing (a run's ``.partial``) is described as its last flush left
    it, with ``being_written`` True."""
    path = Path(path)
    being_written = path.is_file() and is_being_written(path)
    with open_artifact(path, snapshot=being_written) as fh:
        info = info_of(fh)
        datasets: list[dict[str, Any]] = []

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                datasets.append(
                    {
                        "name": "/" + name,
                        "shape": list(obj.shape),
                        "dtype": str(obj.dtype),
                        "chunks": None if obj.chunks is None else list(obj.chunks),
                        "compression": obj.compression,
                        "stored_bytes": int(obj.id.get_storage_size()),
                    }
                )

        fh.visititems(visit)
        history = _history(fh)
    attrs = dict(info.attrs)
    if info.kind == "retina" and "fixation_x" in attrs and "fixation_rule" not in attrs:
        from retinakit.retina.retina import fixation_rule  # files made before it was stored

        attrs["fixation_rule"] = fixation_rule(
            (attrs["fixation_x"], attrs["fixation_y"]),
            (attrs["image_width"], attrs["image_height"]))
    return {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "kind": info.kind,
        "schema_version": info.schema_version,
        "id": info.id,
        "created_utc": info.created_utc,
        "seed": info.seed,
        "config": info.config,
        "software": info.software,
        "parents": info.parents,
        "attributes": attrs,
        "datasets": datasets,
        "history": history,
        "being_written": being_written,
    }


def _history(fh: h5py.File) -> dict[str, list[float]] | None:
    """A training's per-epoch rows (``/history``: 1-D datasets of one length, e.g. a vision
    model's epoch, lr, train and validation loss), or None."""
    group = fh.get("history")
    if not isinstance(group, h5py.Group):
        return None
    columns = {name: ds for name, ds in group.items()
               if isinstance(ds, h5py.Dataset) and ds.ndim == 1}
    lengths = {len(ds) for ds in columns.values()}
    if not columns or len(lengths) != 1:
        return None
    return {name: ds[()].tolist() for name, ds in columns.items()}
