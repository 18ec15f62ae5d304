"""``retinakit merge``: one dataset from several of the same kind and geometry.

Use it to add data to a dataset without recollecting it: more episodes of another seed, guided
episodes (``collect --policy``), another object. Inputs are ``images`` artifacts of one image
size, or ``cortical`` artifacts of one transform, size and retina (pixels of two retinas mean
different things, so that is refused). Rows are copied in input order; episode numbers are
offset so episodes stay distinct (``train-vision`` splits by episode) and ``labels/source``
records which input each row came from. Labels missing from some inputs are dropped, except
``guided``: a file without it predates ``collect --policy``, so none of its episodes was guided.

Image rows stored one per chunk (full-size images) are copied as compressed chunks, without
recompressing them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

import h5py
import numpy as np

from retinakit.artifacts import (
    ArtifactInfo,
    ArtifactWriter,
    OnExisting,
    append_compressed_rows,
    append_rows,
    create_rows,
    guard_output,
    open_artifact,
    parent_id,
    parent_record,
    read_compressed_rows,
    read_info,
    require_dataset,
)
from retinakit.errors import ConfigError
from retinakit.integrity import reading
from retinakit.progress import progress_bar

#: The main row dataset of each kind that can be merged.
ROW_DATASET = {"images": "images", "cortical": "cortical"}
#: Root attributes that describe the geometry: they must agree and are copied to the output.
GEOMETRY = {
    "images": ("width", "height", "episode_length"),
    "cortical": ("cortical_height", "cortical_width", "cortical_scale", "image_width",
                 "image_height", "transform"),
}
#: Most inputs (``labels/source`` is uint8).
MAX_INPUTS = 255
#: Rows copied per read (cortical rows are small; full-size images are copied chunk by chunk).
BLOCK_ROWS = 1024


def check_mergeable(inputs: Sequence[str | os.PathLike]) -> list[ArtifactInfo]:
    """The infos of ``inputs`` when they can be merged, or ConfigError (one line) naming what
    differs."""
    if not 2 <= len(inputs) <= MAX_INPUTS:
        raise ConfigError(f"merge: expected 2 to {MAX_INPUTS} input files, found {len(inputs)}")
    infos = [read_info(path, tuple(ROW_DATASET)) for path in inputs]
    first = infos[0]
    for path, info in zip(inputs[1:], infos[1:], strict=True):
        if info.kind != first.kind:
            raise ConfigError(f"{path}: a {info.kind!r} artifact cannot be merged with the "
                              f"{first.kind!r} artifact {inputs[0]}")
        for key in GEOMETRY[first.kind]:
            mine, theirs = info.attrs.get(key), first.attrs.get(key)  # plain already
            if mine != theirs:
                raise ConfigError(f"{path}: {key} is {mine!r}, {inputs[0]} has {theirs!r} "
                                  "(only datasets of the same geometry can be merged)")
        retinas = parent_id(info.parents, "retina"), parent_id(first.parents, "retina")
        if first.kind == "cortical" and retinas[0] != retinas[1]:
            raise ConfigError(f"{path}: converted with another retina than {inputs[0]} "
                              "(their cortical pixels do not mean the same)")
    return infos


def _label_rows(files: Sequence[h5py.File]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Labels every input has (plus ``guided``, zero where absent), name -> (shape, dtype);
    ``source`` is made anew (an input may itself be a merge)."""
    names = set(files[0]["labels"].keys())
    for fh in files[1:]:
        names &= set(fh["labels"].keys())
    names.discard("source")
    if any("guided" in fh["labels"] for fh in files):
        names.add("guided")
    labels = {}
    for name in sorted(names):
        ds = next(fh["labels"][name] for fh in files if name in fh["labels"])
        labels[name] = (ds.shape[1:], ds.dtype)
    return labels


def _copy_rows(src: h5py.Dataset, dst: h5py.Dataset) -> None:
    """Append all of ``src`` to ``dst``: raw chunks when both hold one gzip row per chunk."""
    raw = (src.chunks is not None and src.chunks[0] == 1 and src.compression == "gzip"
           and dst.chunks is not None and dst.chunks[0] == 1 and dst.compression == "gzip")
    for first in range(0, src.shape[0], BLOCK_ROWS):
        last = min(first + BLOCK_ROWS, src.shape[0])
        if raw:
            # checked once, copied with their checksums
            append_compressed_rows(dst, read_compressed_rows(src, first, last, checksummed=True),
                                   checksummed=True)
        else:
            with reading(src):
                rows = src[first:last]
            append_rows(dst, rows)


def merge(inputs: Sequence[str | os.PathLike], out: str | os.PathLike, *,
          progress: bool = True, on_existing: OnExisting | str = OnExisting.REFUSE) -> Path:
    """Write the rows of ``inputs`` (in order) to one artifact ``out``; returns ``out``. An
    existing ``out`` is refused (before any work) unless ``on_existing`` is ``force``."""
    infos = check_mergeable(inputs)
    kind = infos[0].kind
    out = Path(out)
    if any(Path(p).resolve() == out.resolve() for p in inputs):
        raise ConfigError(f"--out {out}: is one of the inputs (write the merge to a new file)")
    guard_output(out, on_existing)
    parents = [parent_record(path) for path in inputs]
    seen = {p["id"] for p in parents}
    for info in infos:  # the inputs' own parents (images, retina) too, so the chain is one level
        for parent in info.parents:
            if parent.get("id") not in seen:
                parents.append(parent)
                seen.add(parent.get("id"))
    rows = ROW_DATASET[kind]
    config = {"inputs": [str(p) for p in inputs]}
    with ExitStack() as stack:
        files = [stack.enter_context(open_artifact(p, kind)) for p in inputs]
        labels = _label_rows(files)
        total = sum(require_dataset(fh, rows).shape[0] for fh in files)
        with ArtifactWriter(out, kind, config=config, seed=infos[0].seed,
                            parents=parents, on_existing=on_existing) as writer:
            fh_out = writer.file
            assert fh_out is not None
            for key in (*GEOMETRY[kind], "renderer"):
                if key in files[0].attrs:
                    fh_out.attrs[key] = files[0].attrs[key]
            template = files[0][rows]
            create_rows(fh_out, rows, template.shape[1:], template.dtype,
                        rows_per_chunk=template.chunks[0] if template.chunks else None)
            group = fh_out.create_group("labels")
            out_labels = {name: create_rows(group, name, shape, dtype)
                          for name, (shape, dtype) in labels.items()}
            out_labels["source"] = create_rows(group, "source", (), "uint8")
            has_camera = all("camera" in fh for fh in files)
            if has_camera:
                fh_out.copy(files[0]["camera/projection_matrix"], "camera/projection_matrix")
                for key, value in files[0]["camera"].attrs.items():
                    fh_out["camera"].attrs[key] = value
                views = create_rows(fh_out["camera"], "view_matrix", (4, 4), "float32")
            episode_offset = 0
            with progress_bar(total, "merge", unit="row", disable=not progress) as bar:
                for index, fh in enumerate(files):
                    n = fh[rows].shape[0]
                    _copy_rows(fh[rows], fh_out[rows])
                    for name, ds in out_labels.items():
                        if name == "source":
                            append_rows(ds, np.full(n, index, dtype=np.uint8))
                        elif name == "episode":
                            episode = fh["labels/episode"][:]
                            append_rows(ds, episode + episode_offset)
                        elif name in fh["labels"]:
                            append_rows(ds, fh["labels"][name][:])
                        else:  # "guided" absent: collected before --policy, never guided
                            append_rows(ds, np.zeros((n, *ds.shape[1:]), dtype=ds.dtype))
                    if "episode" in fh["labels"] and n:
                        episode_offset += int(fh["labels/episode"][:].max()) + 1
                    if has_camera:
                        append_rows(views, fh["camera/view_matrix"][:])
                    bar.advance(n)
            fh_out.attrs["rows_done"] = fh_out[rows].shape[0]
            if kind == "images":
                fh_out.attrs["n"] = fh_out[rows].shape[0]
    return out
