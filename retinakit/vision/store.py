"""How a ``vision_model`` artifact stores a network (the kind's layout).

``vision_model`` layout:

- ``/weights/<name>``: the best (lowest validation loss) state dict, one plain dataset per tensor
  (float32 parameters and batch-norm statistics, int64 counters; readable by any HDF5 tool);
  attribute ``keys`` lists the state-dict order. The input normalisation is there too
  (``mean``, ``std``: per-channel, of raw 0-255 pixels) and repeated in ``/normalisation``.
- ``/checkpoint/state_0``, ``/checkpoint/state_1``: uint8 bytes of ``torch.save`` of the model,
  optimiser and scheduler state after the last two epochs (epoch e in ``state_{e % 2}``; what
  ``--resume`` continues from, :func:`read_checkpoint`): the next epoch's overwrites the older
  one, so a kill while writing it leaves the last one whole (files made before hold one
  ``/checkpoint/state``).
- ``/history/{epoch, train_loss, val_loss, lr, seconds}``: one row per finished epoch.
- ``/split/{train_index, test_index}``: int64 row indices of the cortical artifact; attributes
  ``seed``, ``val_fraction``, ``split_by``, ``n_rows``, ``data_id``, ``data_digest`` (its
  ``artifacts.content_digest``) and, where the run went on with its data collected again,
  ``rebuilt_from`` (JSON: the earlier ids, and how the rows differed); ``/split/row_fingerprint``:
  float32 (n_rows, 4), each row's mean pixel value, target (u, v) and episode
  (``CorticalData.row_fingerprint``).
- ``/normalisation/{mean, std}``: float32 (3,).
- ``/retina`` (zoo copies, written by :func:`write_retina`): the retina the training data was
  converted with, as the ``retina`` artifact holds it (``Retina.write_group``), so the model
  runs on camera images with no other file; attributes ``retina_id``, ``retina_path`` (where it
  was read from), ``retina_config`` (JSON) and ``fingerprint``. A retina built from a shipped
  tessellation is carried as its recipe only (attribute ``recipe = "rebuild"``, and
  ``probe``: float32 (Hc, Wc), its ``Retina.probe_response``): :func:`read_retina` builds it
  again and checks the fingerprint, or, where this CPU rounds differently, the probe.
- root attributes: ``architecture``, ``feature_dim``, ``n_parameters``, ``transform`` ("retina"
  or "downscale"), ``cortical_height``, ``cortical_width``, ``image_width``, ``image_height``,
  ``epochs_done``, ``best_epoch``, ``best_val_loss``, ``stop_reason`` ("converged": the
  learning rate fell below ``min_lr``; "epochs"), ``n_train``, ``n_test``, ``device``,
  ``cortical_config`` (JSON of the cortical artifact's config, to rebuild its transform),
  Parents: the cortical artifact, then its own parents (the images
  artifact and, for "retina", the retina) so the camera -> retina -> network path can be rebuilt.
"""

from __future__ import annotations

import io
import json
import os
from collections import OrderedDict
from typing import TYPE_CHECKING

import h5py
import numpy as np
import torch

from retinakit.artifacts import read_info
from retinakit.errors import ArtifactError
from retinakit.integrity import read_verified, require_finite, rewritten

if TYPE_CHECKING:
    from retinakit.retina.retina import Retina


def write_weights(group: h5py.Group, state: dict[str, torch.Tensor]) -> None:
    """Store a state dict as one dataset per tensor, overwriting same-shaped ones in place."""
    for key, tensor in state.items():
        arr = tensor.detach().cpu().numpy()
        if key in group and group[key].shape == arr.shape and group[key].dtype == arr.dtype:
            rewritten(group[key])
            group[key][...] = arr
        else:
            if key in group:
                del group[key]
            group.create_dataset(key, data=arr)
    group.attrs["keys"] = np.array(list(state.keys()), dtype=h5py.string_dtype())


def read_weights(group: h5py.Group) -> OrderedDict[str, torch.Tensor]:
    """The state dict written by :func:`write_weights`, each tensor checked against its recorded
    checksum (DamagedError) and refused when it holds NaN or infinite values."""
    if "keys" not in group.attrs:
        raise ArtifactError(f"{group.file.filename}: {group.name} holds no weights (file damaged?)")
    state: OrderedDict[str, torch.Tensor] = OrderedDict()
    for key in group.attrs["keys"]:
        key = key.decode() if isinstance(key, bytes) else str(key)
        if key not in group:
            raise ArtifactError(f"{group.file.filename}: missing weight '{group.name}/{key}'")
        values = np.array(read_verified(group[key]))
        if values.dtype.kind == "f":
            require_finite(values, f"{group.file.filename}: weight {group[key].name}")
        state[key] = torch.from_numpy(values)
    return state


def write_retina(fh: h5py.File, retina_path: str | os.PathLike, *,
                 by_recipe: bool = True) -> None:
    """Carry the retina artifact at ``retina_path`` inside a vision model (``/retina``).

    A retina built from a shipped tessellation is carried as its recipe when building it
    again computes the same images (``by_recipe``): attributes and its probe response only,
    ~20 MB less for the 50k retina; :func:`read_retina` rebuilds it and checks it. Any other
    retina is carried whole."""
    from retinakit.retina.retina import Retina

    if read_info(retina_path).kind == "vision_model":  # data converted with a model's retina
        with h5py.File(retina_path, "r") as src:
            if "retina" in fh:
                del fh["retina"]
            src.copy(src["retina"], fh, "retina")
        return
    info = read_info(retina_path, "retina")
    retina = Retina.load(retina_path)
    if "retina" in fh:
        del fh["retina"]
    group = fh.create_group("retina")
    rebuilt = retina.rebuilt() if by_recipe else None
    fingerprint = retina.fingerprint()
    if rebuilt is not None and rebuilt.computes_same(retina):
        group.attrs["recipe"] = "rebuild"  # Retina.rebuilt() from retina_config
        # what a rebuild on another CPU is checked against (its fingerprint may differ there)
        group.create_dataset("probe", data=retina.probe_response(), compression="gzip",
                             shuffle=True)
    else:
        retina.write_group(group)
    group.attrs["fingerprint"] = fingerprint
    group.attrs["retina_id"] = info.id
    group.attrs["retina_path"] = str(retina_path)
    group.attrs["retina_config"] = json.dumps(info.config, sort_keys=True)


def read_retina(fh: h5py.File) -> Retina | None:
    """The retina a vision model carries (``/retina``), or None when it carries none."""
    from retinakit.config import config_from_dict
    from retinakit.retina.retina import Retina, RetinaConfig, rebuild_retina

    if "retina" not in fh:
        return None
    group = fh["retina"]
    config = json.loads(group.attrs["retina_config"])
    if group.attrs.get("recipe") != "rebuild":
        return Retina.read_group(group, config)
    # carried as its recipe: build it again (about a second for 50k nodes), check it is the same
    rebuilt = rebuild_retina(config_from_dict(RetinaConfig, config))
    where = f"{fh.filename}:/retina"
    if rebuilt is None:
        raise ArtifactError(f"{where}: carries the recipe of a retina built from "
                            f"{config.get('source')!r}, which this installation does not ship")
    same = rebuilt.fingerprint() == str(group.attrs["fingerprint"]) or (
        "probe" in group and rebuilt.computes_same(read_verified(group["probe"])))
    if not same:
        raise ArtifactError(f"{where}: rebuilding its retina from {config.get('source')!r} gave "
                            "another retina (this retinakit builds retinas differently from the "
                            "one that wrote it)")
    return rebuilt


def carried_retina_id(fh: h5py.File) -> str | None:
    """Id of the retina artifact a vision model carries, None when it carries none."""
    return str(fh["retina"].attrs["retina_id"]) if "retina" in fh else None


def write_blob(group: h5py.Group, name: str, obj: object) -> None:
    """``torch.save`` an object into a growable uint8 dataset (rewritten in place when it fits)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    data = np.frombuffer(buf.getvalue(), dtype=np.uint8)
    if name not in group:
        group.create_dataset(name, shape=(0,), maxshape=(None,), dtype=np.uint8, chunks=(1 << 20,))
    ds = group[name]
    rewritten(ds)
    ds.resize(len(data), axis=0)
    ds[...] = data


def checkpoint_slot(epoch: int) -> str:
    """The ``/checkpoint`` dataset that holds the training state after ``epoch``."""
    return f"state_{epoch % 2}"


def read_checkpoint(fh: h5py.File, epoch: int) -> dict:
    """The training state after ``epoch`` (its slot, or the single ``state`` of older files);
    ArtifactError when it is missing, unreadable or of another epoch."""
    group = fh.get("checkpoint")
    if group is None:
        raise ArtifactError(f"{fh.filename}: no /checkpoint (file damaged?)")
    name = checkpoint_slot(epoch) if checkpoint_slot(epoch) in group else "state"
    try:
        state = read_blob(group, name)
    except ArtifactError:
        raise
    except Exception as exc:  # a torn blob fails in torch.load's own ways
        raise ArtifactError(
            f"{fh.filename}: /checkpoint/{name} is unreadable ({type(exc).__name__})"
        ) from None
    found = state.get("epoch") if isinstance(state, dict) else None
    if found != epoch:
        raise ArtifactError(
            f"{fh.filename}: /checkpoint/{name} holds epoch {found}, expected {epoch}"
        )
    return state


def read_blob(group: h5py.Group, name: str) -> object:
    """The object stored by :func:`write_blob`."""
    if name not in group:
        raise ArtifactError(f"{group.file.filename}: missing dataset '{group.name}/{name}'")
    data = np.array(read_verified(group[name])).tobytes()
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
