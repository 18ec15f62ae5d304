"""A trained model's held-out rows in files made from its data; fine-tuning (``--init-from``).

``rows_of_model_data`` finds a model's training data inside another cortical file (the same
file, or a ``retinakit merge`` of it with more); ``evaluate`` then tests on its held-out rows
and the new ones, and ``train-vision --init-from`` keeps them held out.

Fine-tuning on more data must not test on images the starting model learnt from. So the new
run inherits the starting model's split wherever its training data reappears:

- the same cortical file: the same train/test rows;
- a merge (``retinakit merge``) that has that file as one input, or all of that file's own
  merge inputs as inputs, at any depth (a merge of a merge of it): those rows are mapped
  through ``labels/source`` (of each merge on the way, read from the input files where they
  are); the rows of the other inputs get a fresh seeded split by episode;
- a file that shares only some inputs with it is refused (its rows cannot be mapped);
- that data collected again (the same seeds on another machine: new ids), as the file or as one
  input of a merge: found by its rows' fingerprints (the same episodes and targets, images
  within rounding, as a resumed training checks), then as above;
- data unrelated to it: a fresh split, as without ``--init-from``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch

from retinakit.artifacts import locate_parent, open_artifact, parent_id, parent_record
from retinakit.config import require
from retinakit.errors import ConfigError
from retinakit.vision.data import (
    CorticalMeta,
    rebuilt_differences,
    same_data_collected_again,
    split_indices,
)
from retinakit.vision.store import read_weights


@dataclass
class ModelSplit:
    """Which rows of its data a ``vision_model`` trained on and which it held out."""

    path: str
    """The model artifact."""
    data_id: str
    """Id of the cortical artifact it was trained (and split) on."""
    data_inputs: list[str]
    """Ids of that artifact's merge inputs, in order (empty when it is not a merge)."""
    train_index: np.ndarray
    test_index: np.ndarray
    n_rows: int
    row_fingerprint: np.ndarray | None = None
    """Its data's rows' fingerprints (``CorticalData.row_fingerprint``), where recorded: what
    finds that data when it was collected again under new ids."""


def read_model_split(fh: h5py.File) -> ModelSplit | None:
    """The split of an open ``vision_model`` artifact (None when it has none yet)."""
    if "split/test_index" not in fh:
        return None
    parents = json.loads(fh.attrs.get("parents", "[]"))
    data_config = json.loads(str(fh.attrs.get("cortical_config", "{}")) or "{}")
    n_inputs = len(data_config.get("inputs", []))
    return ModelSplit(
        path=str(fh.filename),
        data_id=str(fh["split"].attrs["data_id"]),
        data_inputs=[str(p.get("id")) for p in parents[1 : 1 + n_inputs]],
        train_index=np.array(fh["split/train_index"]),
        test_index=np.array(fh["split/test_index"]),
        n_rows=int(fh["split"].attrs["n_rows"]),
        row_fingerprint=(np.array(fh["split/row_fingerprint"])
                         if "split/row_fingerprint" in fh else None),
    )


def rows_of_model_data(
    split: ModelSplit, data_path: str | os.PathLike, meta: CorticalMeta,
    fingerprint: Callable[[], np.ndarray] | None = None,
) -> np.ndarray | None:
    """The rows of ``data_path`` that are the model's data, in that data's order: all of them
    for the file itself, its block for a merge of it (or of all its inputs) with more; None
    when the file holds none of it. ConfigError when it holds only part of it (some of its
    inputs): those rows cannot be matched to the model's split. ``fingerprint``: the file's
    rows' fingerprints (``CorticalData.row_fingerprint``, called only where needed), to find
    the model's data collected again under new ids."""
    if meta.id == split.data_id:
        return np.arange(split.n_rows)
    blocks = _merged_blocks(data_path, meta.config, meta.parents)
    if split.data_id in blocks:
        rows = blocks[split.data_id]
    elif split.data_inputs and all(i in blocks for i in split.data_inputs):
        rows = np.concatenate([blocks[i] for i in split.data_inputs])
    else:
        require(
            not set(split.data_inputs) & ({meta.id} | set(blocks)),
            f"{data_path}: shares some but not all input files with the data {split.path} was "
            "trained on, so its held-out images cannot be told apart; merge that file itself "
            "(or all of its inputs) with the new data",
        )
        return _rows_collected_again(split, meta, blocks, fingerprint)
    require(len(rows) == split.n_rows,
            f"{data_path}: holds {len(rows)} rows of the data {split.path} was trained on, "
            f"which had {split.n_rows}")
    return rows


def _rows_collected_again(split: ModelSplit, meta: CorticalMeta,
                          blocks: dict[str, np.ndarray],
                          fingerprint: Callable[[], np.ndarray] | None) -> np.ndarray | None:
    """The rows (the whole file, or one merge input's block) that are the model's data
    collected again, found by their fingerprints; None where none is."""
    if split.row_fingerprint is None or fingerprint is None:
        return None
    candidates = [rows for rows in [np.arange(meta.n_rows), *blocks.values()]
                  if len(rows) == split.n_rows]
    if not candidates:
        return None  # no block of its size: not worth reading the images
    now = fingerprint()
    for rows in candidates:
        if rows.max() < len(now) and same_data_collected_again(
                rebuilt_differences(split.row_fingerprint, now[rows])):
            return rows
    return None


@dataclass
class InitModel:
    """What a fine-tuning run takes from its starting ``vision_model`` artifact."""

    path: str
    record: dict[str, str]
    """Its ``parents`` entry in the new model."""
    architecture: str
    weights: dict[str, torch.Tensor]
    mean: np.ndarray
    std: np.ndarray
    split: ModelSplit
    cortical_parents: list[dict[str, Any]]
    """Its cortical parents: data a fine-tuned model must not be tested on either."""
    geometry: tuple[str, int, int, float]
    """(transform, cortical height, width, scale) of its inputs."""
    retina_id: str | None
    """Id of the retina its data was converted with (None: downscale)."""


def load_init_model(path: str | os.PathLike) -> InitModel:
    """Read the starting model ``path`` (a ``vision_model`` artifact with a recorded split)."""
    with open_artifact(path, "vision_model") as fh:
        split = read_model_split(fh)
        require(split is not None and "weights" in fh,
                f"{path}: has no finished weights or split to start from (still training?)")
        assert split is not None
        parents = json.loads(fh.attrs.get("parents", "[]"))
        return InitModel(
            path=str(path),
            record=parent_record(path),
            architecture=str(fh.attrs["architecture"]),
            weights=dict(read_weights(fh["weights"])),
            mean=np.array(fh["normalisation/mean"]),
            std=np.array(fh["normalisation/std"]),
            split=split,
            cortical_parents=[p for p in parents if p.get("kind") == "cortical"],
            geometry=(
                str(fh.attrs["transform"]),
                int(fh.attrs["cortical_height"]),
                int(fh.attrs["cortical_width"]),
                float(fh.attrs.get("cortical_scale", 0.0)),
            ),
            retina_id=parent_id(parents, "retina"),
        )


def check_compatible(init: InitModel, arch: str, meta: CorticalMeta) -> None:
    """ConfigError unless ``init`` has architecture ``arch`` and was trained on images like
    ``meta``'s (same transform, cortical size, scale and retina; a plain front end, downscale
    or crop, may start from the other's network: both are camera pixels, no retina)."""
    from retinakit.data.convert import PLAIN_TRANSFORMS

    require(same_trunk(init.architecture, arch),
            f"--init-from {init.path}: is a {init.architecture}, not a {arch} (pass --arch "
            f"{init.architecture})")
    mine = (meta.transform, meta.height, meta.width, meta.cortical_scale)
    plain = {mine[0], init.geometry[0]} <= set(PLAIN_TRANSFORMS)
    if ((mine[0] != init.geometry[0] and not plain) or mine[1:3] != init.geometry[1:3]
            or not np.isclose(mine[3], init.geometry[3])):
        raise ConfigError(
            f"--init-from {init.path}: was trained on {init.geometry[0]} images "
            f"{init.geometry[1]}x{init.geometry[2]} (scale {init.geometry[3]:g}), the data is "
            f"{mine[0]} {mine[1]}x{mine[2]} (scale {mine[3]:g}); convert with --scale "
            f"{init.geometry[3]:g} (or --like {init.path})"
        )
    require(parent_id(meta.parents, "retina") == init.retina_id
            or same_retina(init.path, meta),
            f"--init-from {init.path}: was trained on images of another retina than the data's "
            f"(convert with its retina: --like {init.path} where the model carries it)")


#: Names of the head's weights (vision/models.py): what another head does not share.
HEAD_WEIGHTS = ("fc.", "score.", "offset.", "context_hidden.", "context_score.", "positions")


def same_trunk(first: str, second: str) -> bool:
    """Whether two architectures share their convolutions (they differ at most in the head)."""
    def trunk(name: str) -> str:
        return name.removesuffix("_context").removesuffix("_offset").removesuffix("_spatial")
    return trunk(first) == trunk(second)


def load_init_weights(model: torch.nn.Module, init: InitModel) -> None:
    """Load ``init``'s weights into ``model``: all of them for the same architecture; for
    another head (see :func:`same_trunk`), the convolutions and whatever head weights the two
    share (a soft-argmax's scores into one with votes); the rest keep their fresh values."""
    if init.architecture == model.architecture:
        model.load_state_dict(init.weights)
        return
    mine = model.state_dict()
    shared = {k: v for k, v in init.weights.items() if k in mine and mine[k].shape == v.shape}
    missing, _ = model.load_state_dict(shared, strict=False)
    require(all(k.startswith(HEAD_WEIGHTS) for k in missing),
            f"--init-from {init.path}: its weights do not fit a {model.architecture}")


def same_retina(model_path: str | os.PathLike, meta: CorticalMeta) -> bool:
    """Whether the retina a model's data was converted with computes the same cortical images
    as the one of ``meta``'s data (:meth:`~retinakit.retina.retina.Retina.computes_same`),
    when both are available: e.g. a zoo model carrying a rebuilt copy of the data's retina."""
    from retinakit.errors import RetinakitError
    from retinakit.retina.retina import Retina
    from retinakit.vision.api import load, model_retina
    from retinakit.vision.positions import find_data_retina

    found = find_data_retina(meta)
    if found is None:
        return False
    try:
        theirs = model_retina(load(model_path))
    except RetinakitError:
        return False
    return theirs.computes_same(Retina.load(found))


def inherited_split(
    init: InitModel,
    data_path: str | os.PathLike,
    meta: CorticalMeta,
    n_rows: int,
    val_fraction: float,
    seed: int,
    episodes: np.ndarray | None,
    fingerprint: Callable[[], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """(train, test, how) rows of the first ``n_rows`` rows of ``data_path`` for a run that
    starts from ``init`` (see the module docstring; ``fingerprint`` as for
    :func:`rows_of_model_data`); ``how`` says which case applied."""
    rows = rows_of_model_data(init.split, data_path, meta, fingerprint)
    if rows is None:
        train, test = split_indices(n_rows, val_fraction, seed, episodes)
        return train, test, "a fresh split (no data in common with the starting model)"
    train, test = rows[init.split.train_index], rows[init.split.test_index]
    rest = np.setdiff1d(np.arange(n_rows), rows)  # rows of the new inputs
    how = "the starting model's split" + (", then a fresh one of the new inputs" * bool(len(rest)))
    if len(rest) >= 2:
        rest_train, rest_test = split_indices(
            len(rest), val_fraction, seed, None if episodes is None else episodes[rest])
        train = np.concatenate([train, rest[rest_train]])
        test = np.concatenate([test, rest[rest_test]])
    elif len(rest):
        train = np.concatenate([train, rest])
    train, test = np.sort(train[train < n_rows]), np.sort(test[test < n_rows])
    require(len(train) > 0 and len(test) > 0,
            f"{data_path}: too few rows ({n_rows}) to keep both a training and a held-out part")
    return train.astype(np.int64), test.astype(np.int64), how


def _merged_blocks(data_path: str | os.PathLike, config: dict[str, Any],
                   parents: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Rows of every file a merge was made of, at any depth (artifact id -> row indices of
    ``data_path``): its inputs, and the inputs of each input that is itself a merge, read
    from that input's file where it still is ({} when ``data_path`` is not a merge)."""
    records = parents[: len(config.get("inputs", []))]
    blocks = _source_blocks(data_path, [str(p.get("id")) for p in records])
    for record in records:
        found = locate_parent(record, Path(data_path).resolve().parent)
        if found is None:
            continue
        with open_artifact(found, "cortical") as fh:
            same_file = str(fh.attrs.get("id", "")) == str(record.get("id"))
            inner_config = json.loads(str(fh.attrs.get("config", "{}")) or "{}")
            inner_parents = json.loads(str(fh.attrs.get("parents", "[]")))
            inner_rows = len(fh["labels/target_uv"])
        outer = blocks[str(record.get("id"))]
        if not (same_file and inner_config.get("inputs") and inner_rows == len(outer)):
            continue  # not a merge, or not the file that was merged (its rows cannot be mapped)
        for inner_id, rows in _merged_blocks(found, inner_config, inner_parents).items():
            blocks.setdefault(inner_id, outer[rows])
    return blocks


def _source_blocks(data_path: str | os.PathLike, inputs: list[str]) -> dict[str, np.ndarray]:
    """Rows of each merge input of ``data_path`` (input id -> row indices); {} when the file
    is not a merge."""
    if not inputs:
        return {}
    with open_artifact(data_path, "cortical") as fh:
        require("labels/source" in fh, f"{data_path}: a merge without labels/source (damaged?)")
        source = np.asarray(fh["labels/source"][:])
    return {input_id: np.flatnonzero(source == k) for k, input_id in enumerate(inputs)}
