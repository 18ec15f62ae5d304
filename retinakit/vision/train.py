"""``retinakit train-vision``: the paper's recipe for ResNet64/ResNet128 on cortical images.

MSE on the object's (u, v); SGD (lr 0.01, momentum 0.9, weight decay 1e-5), batch 32; the
learning rate is divided by 10 when the validation loss has not improved for 10 epochs
(ReduceLROnPlateau), and the run ends when it would drop below ``min_lr`` (converged) or after
``epochs``; 20% of the data (by episode) held out by a seeded split. Batches stream
from the HDF5 file (see :mod:`retinakit.vision.data`). Every epoch is checkpointed into the
partial output file, and within an epoch every ``checkpoint_minutes`` and at the next batch
after Ctrl-C, so ``resume=True`` continues an interrupted run and gives the same weights as an
uninterrupted one (the epoch's row order is drawn from ``(seed, epoch)``, and a resume within
an epoch skips the batches done; the model, optimiser and scheduler states are restored
exactly); a resumed run may change only where it ends (``epochs``, ``min_lr``), and a finished
run that stopped at its ``epochs`` trains on with a larger one. The best weights (lowest
validation loss) are what the artifact's ``/weights`` holds; layout in
:mod:`retinakit.vision.store`.
"""

from __future__ import annotations

import itertools
import json
import os
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from torch import nn

from retinakit.artifacts import (
    RUN_ONLY_KEYS,
    ArtifactWriter,
    OnExisting,
    append_rows,
    checkpoint,
    content_digest,
    create_rows,
    differences_text,
    guard_output,
    on_existing_of,
    open_artifact,
    parent_record,
    partial_path_for,
    read_info,
    reopen_finished,
    rows_intact,
    same_config,
    truncate_rows,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import config_to_dict, require
from retinakit.errors import NonFiniteError
from retinakit.progress import (
    Interrupted,
    StopRequest,
    console,
    progress_bar,
    stop_at_safe_point,
    terminate_as_interrupt,
)
from retinakit.run_log import VisionRunLog, finish_wandb, start_wandb
from retinakit.threads import set_threads
from retinakit.vision.data import (
    CorticalData,
    rebuilt_differences,
    same_data_collected_again,
    split_indices,
)
from retinakit.vision.heldout import (
    InitModel,
    check_compatible,
    inherited_split,
    load_init_model,
    load_init_weights,
)
from retinakit.vision.models import (
    ARCHITECTURES,
    CorticalResNet,
    build_model,
    count_parameters,
    to_input,
)
from retinakit.vision.positions import cortical_positions
from retinakit.vision.precision import PRECISIONS, autocast, native_bf16
from retinakit.vision.store import (
    checkpoint_slot,
    read_blob,
    read_checkpoint,
    write_blob,
    write_weights,
)

#: Config fields that only say how to run, not what is computed: not part of the stored config,
#: so a run may be resumed with other values.
RUNTIME_FIELDS = ("device", "num_threads", "data", "out", "checkpoint_minutes", "log_dir",
                  "wandb")
#: Config fields that only say where a run ends: a partial run may be resumed with other values
#: (its epochs so far do not depend on them), e.g. to go on past --epochs until it converges.
RUN_LENGTH_FIELDS = ("epochs", "min_lr")


@dataclass
class TrainVisionConfig:
    """Options of ``retinakit train-vision`` (defaults: the paper's recipe)."""

    data: str = ""
    """Path of the ``cortical`` artifact to train on."""
    out: str = "vision.h5"
    """Path of the ``vision_model`` artifact to write."""
    arch: str = "resnet64"
    """Network: "resnet64" (Table I) or "resnet128" (Table II), either with coordinate
    input channels ("_coord") and/or a spatial soft-argmax head ("_spatial", with centre votes:
    "_spatial_offset"; scores that also see the whole image: "_spatial_offset_context"), e.g.
    "resnet64_coord_spatial" (see ``vision/models.py``)."""
    epochs: int = 50
    """Number of passes over the training split."""
    batch_size: int = 32
    """Images per SGD step (the paper: 32)."""
    lr: float = 0.01
    """Initial SGD learning rate."""
    momentum: float = 0.9
    """SGD momentum."""
    weight_decay: float = 1e-5
    """L2 weight decay of SGD."""
    lr_factor: float = 0.1
    """Factor applied to the learning rate when the validation loss plateaus."""
    lr_patience: int = 10
    """Epochs without improvement of the validation loss before the learning rate drops."""
    min_lr: float = 0.0
    """Converged: the run ends at the plateau that would take the learning rate below this
    (0: it runs every epoch). From lr 0.01, 1e-4 trains at 0.01, 0.001 and 0.0001 and ends at
    the third plateau; ``epochs`` stays the upper bound."""
    val_fraction: float = 0.2
    """Fraction held out for validation/test (the paper: 20k of 100k)."""
    split_by: str = "episode"
    """Hold out whole "episode"s (no near-duplicates across the split) or single "row"s."""
    limit: int = 0
    """Use only the first ``limit`` images of the dataset (0: all), for quick runs."""
    seed: int = 0
    """Seed of the split, the initial weights and the batch order."""
    block_rows: int = 256
    """Rows read from HDF5 in one contiguous block."""
    blocks_per_buffer: int = 4
    """Blocks pooled and shuffled together (the shuffle buffer is block_rows x this)."""
    cache_max_mb: float = 1024
    """Read the used rows into memory once when they take at most this many MiB."""
    norm_rows: int = 2048
    """Training images (evenly spaced) used to compute the per-channel mean/std."""
    device: str = "auto"
    """"auto" (CUDA when available), "cpu" or "cuda"."""
    num_threads: int = 0
    """CPU threads for torch (0: OMP_NUM_THREADS where set, else every core; see
    :mod:`retinakit.threads`)."""
    checkpoint_minutes: float = 10.0
    """Also save the training state within an epoch this often (0: only at epoch ends), so a
    kill loses at most this much of an epoch (one at the paper's scale on a CPU takes hours);
    Ctrl-C or SIGTERM saves at the next batch and stops. A resumed run goes on from that batch
    and ends with the weights of an uninterrupted one."""
    init_from: str = ""
    """A ``vision_model`` artifact whose best weights and input normalisation start the run
    (fine-tuning; "": random initial weights). Its held-out rows stay held out (see
    :mod:`retinakit.vision.heldout`). A model of the same network with another head gives its
    convolutions and the head weights the two share; the rest start fresh."""
    precise_bn: int = 0
    """Before each validation, re-estimate batch norm's running mean and variance from this
    many training batches with the epoch's final weights (PreciseBN, Wu & Johnson 2021; 0: keep
    PyTorch's running averages, as the paper's recipe does). Why: at lr 0.01 the running
    averages lag the weights, so the validation loss (which picks the best epoch and drops the
    learning rate) can be many times what the weights give: the zoo's ResNet128 trained on at
    lr 0.01 scored 0.0095-0.13 on held-out images with its running averages and 0.0031-0.0058
    with re-estimated ones (results/batchnorm_lag/; the probe is in the git history as
    scripts/batchnorm_lag.py). Training itself is unchanged (it normalises by each batch's own
    statistics). Stored only when used, so runs from before the option resume as they were."""
    precision: str = "fp32"
    """"fp32", or "bf16": mixed precision (bfloat16 autocast, fp32 master weights); ~2x faster
    training on CPUs with AMX/AVX512-BF16 and on recent GPUs, several times slower on CPUs
    without (AVX2 only: 6 against 74 img/s for ResNet128 on an AMD EPYC). Stored: it changes
    the result."""
    log_dir: str = ""
    """Folder of TensorBoard event files (:class:`retinakit.run_log.VisionRunLog`; "": none;
    the CLI's default is beside ``out``)."""
    wandb: str = ""
    """A Weights & Biases project mirroring those logs ("": none)."""


def validate_config(cfg: TrainVisionConfig) -> None:
    """Check every field's range; one-line ConfigError otherwise."""
    require(bool(cfg.data), "data: a cortical artifact path is required")
    require(
        cfg.arch in ARCHITECTURES,
        f"arch must be one of {sorted(ARCHITECTURES)}, found {cfg.arch!r}",
    )
    require(cfg.epochs >= 1, f"epochs must be >= 1, found {cfg.epochs}")
    require(cfg.batch_size >= 2, f"batch_size must be >= 2 (batch norm), found {cfg.batch_size}")
    require(cfg.lr > 0, f"lr must be > 0, found {cfg.lr}")
    require(0 <= cfg.momentum < 1, f"momentum must be in [0, 1), found {cfg.momentum}")
    require(cfg.weight_decay >= 0, f"weight_decay must be >= 0, found {cfg.weight_decay}")
    require(0 < cfg.lr_factor < 1, f"lr_factor must be in (0, 1), found {cfg.lr_factor}")
    require(cfg.lr_patience >= 0, f"lr_patience must be >= 0, found {cfg.lr_patience}")
    require(0 <= cfg.min_lr < cfg.lr,
            f"min_lr must be >= 0 and below lr ({cfg.lr}), found {cfg.min_lr}")
    require(0 < cfg.val_fraction < 1, f"val_fraction must be in (0, 1), found {cfg.val_fraction}")
    require(
        cfg.split_by in ("episode", "row"),
        f"split_by must be 'episode' or 'row', found {cfg.split_by!r}",
    )
    require(cfg.limit >= 0, f"limit must be >= 0 (0: all), found {cfg.limit}")
    require(cfg.block_rows >= 1, f"block_rows must be >= 1, found {cfg.block_rows}")
    require(
        cfg.blocks_per_buffer >= 1, f"blocks_per_buffer must be >= 1, found {cfg.blocks_per_buffer}"
    )
    require(cfg.norm_rows >= 1, f"norm_rows must be >= 1, found {cfg.norm_rows}")
    require(cfg.precise_bn >= 0, f"precise_bn must be >= 0 (0: off), found {cfg.precise_bn}")
    require(
        cfg.device in ("auto", "cpu", "cuda"),
        f"device must be auto, cpu or cuda, found {cfg.device!r}",
    )
    require(
        cfg.num_threads >= 0, f"num_threads must be >= 0 (0: all cores), found {cfg.num_threads}"
    )
    require(cfg.checkpoint_minutes >= 0,
            f"checkpoint_minutes must be >= 0 (0: at epoch ends only), found "
            f"{cfg.checkpoint_minutes}")
    require(
        cfg.precision in PRECISIONS,
        f"precision must be one of {', '.join(PRECISIONS)}, found {cfg.precision!r}",
    )


def resolve_device(name: str) -> torch.device:
    """ "auto" -> CUDA when available else CPU; "cuda" without a GPU is a ConfigError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    require(
        name != "cuda" or torch.cuda.is_available(),
        "device 'cuda' requested but no CUDA GPU is available",
    )
    return torch.device(name)


@dataclass
class TrainVisionResult:
    """What a run produced."""

    path: Path
    epochs_done: int
    converged: bool
    """Whether the run ended at ``min_lr`` (before ``epochs``)."""
    best_epoch: int
    best_val_loss: float
    history: dict[str, list[float]]


@dataclass
class EpochProgress:
    """How far an epoch's training pass has got: what a mid-epoch checkpoint saves besides the
    model and optimiser, so the resumed pass skips those batches and ends with the same loss."""

    batches: int = 0
    loss_sum: float = 0.0
    """Sum over the batches done of (batch MSE x batch size)."""
    images: int = 0
    seconds: float = 0.0
    """Time spent on this epoch by the runs before this one."""


def _run_epoch(
    model: CorticalResNet,
    batches,
    device: torch.device,
    optimizer: torch.optim.Optimizer | None,
    on_batch: Callable[[int, float], None] | None = None,
    precision: str = "fp32",
    progress: EpochProgress | None = None,
    observe: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None = None,
) -> float:
    """One pass; trains when ``optimizer`` is given. Returns the mean per-image MSE.

    With ``progress`` the pass skips the ``progress.batches`` batches already done (drawn, not
    run) and counts into it after each batch, before ``on_batch``. ``observe(images, targets,
    predictions)`` sees each batch's predictions (the run log's validation summary)."""
    loss_fn = nn.MSELoss()
    model.train(optimizer is not None)
    progress = progress if progress is not None else EpochProgress()
    with torch.set_grad_enabled(optimizer is not None):
        for images, targets in itertools.islice(batches, progress.batches, None):
            x = to_input(images, device)
            y = torch.from_numpy(targets).to(device)
            with autocast(device, precision):
                prediction = model(x)
            loss = loss_fn(prediction.float(), y)
            if observe is not None:
                observe(images, targets, prediction.detach().float().cpu().numpy())
            if not torch.isfinite(loss):  # checked before the step: the model stays finite
                what = "training" if optimizer is not None else "validation"
                raise NonFiniteError(
                    f"the {what} loss came out {float(loss.detach())} at batch "
                    f"{progress.batches + 1} "
                    "of the epoch; stopped: the partial file keeps its last checkpoint")
            if optimizer is not None:
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
            value = float(loss.detach())
            progress.batches += 1
            progress.loss_sum += value * len(images)
            progress.images += len(images)
            if on_batch is not None:
                on_batch(len(images), value)
    return progress.loss_sum / max(progress.images, 1)


def _stored_config(cfg: TrainVisionConfig) -> dict[str, Any]:
    stored = {k: v for k, v in config_to_dict(cfg).items() if k not in RUNTIME_FIELDS}
    if not stored["precise_bn"]:  # off: what every run before the option did
        del stored["precise_bn"]
    return stored


def reestimate_batch_norm(model: CorticalResNet, batches, n_batches: int,
                          device: torch.device, precision: str = "fp32") -> int:
    """Replace every batch norm layer's running mean and variance by their average over the
    first ``n_batches`` of ``batches`` (forward passes in training mode, no gradients), as
    PreciseBN does; the layers' momentum and batch counts are restored afterwards. Returns the
    batches used."""
    layers = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    kept = [(m.momentum, m.num_batches_tracked.clone()) for m in layers]
    for layer in layers:
        layer.reset_running_stats()
        layer.momentum = None  # a cumulative average over the batches below
    used = 0
    model.train()
    try:
        with torch.no_grad():
            for images, _ in itertools.islice(batches, n_batches):
                with autocast(device, precision):
                    model(to_input(images, device))
                used += 1
    finally:
        for layer, (momentum, count) in zip(layers, kept, strict=True):
            layer.momentum = momentum
            layer.num_batches_tracked.copy_(count)
    return used


def _parents(data: str) -> list[dict[str, Any]]:
    info = read_info(data, "cortical")
    own = parent_record(data)
    # the cortical artifact's own parents (images, retina) follow, so the path can be rebuilt
    return [own] + [p for p in info.parents if p.get("id") != own["id"]]


def _fingerprint_data(split: h5py.Group, data: CorticalData, path: str,
                      digest: str | None = None) -> None:
    """Record what identifies the data a run trains on beyond its id: the contents' digest
    (``digest`` where already computed) and each row's fingerprint
    (:meth:`CorticalData.row_fingerprint`)."""
    split.attrs["data_digest"] = digest or content_digest(path)
    if "row_fingerprint" in split:
        del split["row_fingerprint"]
    split.create_dataset("row_fingerprint", data=data.row_fingerprint())


def _accept_rebuilt_data(
    f: h5py.File, data: CorticalData, path: str, parents: list[dict[str, Any]], partial: Path
) -> None:
    """Let a partial run go on with ``data`` though it was started on another artifact, when
    that one was the same data collected again (e.g. from the same seeds on a new machine):
    the same contents' digest, or, on another CPU, the same episodes and targets with images
    that differ by rounding only (``same_data_collected_again``); refuse it in one line
    otherwise. The run then names the new artifact (its id and parents), so that
    evaluate's held-out checks find it, and records how the two differed."""
    split = f["split"]
    started_on, data_id = str(split.attrs.get("data_id")), data.meta.id
    refused = f"{partial}: was started on another dataset than {path}"
    recorded = split.attrs.get("data_digest")
    require(recorded is not None, refused)
    digest = content_digest(path)
    if digest == str(recorded):
        how, differences = "same contents", {}
    else:
        require("row_fingerprint" in split, refused)
        found = rebuilt_differences(split["row_fingerprint"][()], data.row_fingerprint())
        require(found is not None, refused)
        differences = found
        require(same_data_collected_again(differences),
                f"{refused} (its rows differ by up to {differences['max_mean_pixel']:.3g} in "
                f"mean pixel value and {differences['max_target']:.3g} in (u, v))")
        how = (f"the same episodes and targets, images within "
               f"{differences['max_mean_pixel']:.3g} of 255 in mean pixel value")
    console.print(f"note: {path} is the dataset {partial.name} was started on, collected "
                  f"again ({how}; id {data_id} for {started_on}): resuming on it")
    split.attrs["data_id"] = data_id
    earlier = json.loads(str(split.attrs.get("rebuilt_from", "[]")))
    split.attrs["rebuilt_from"] = json.dumps([*earlier, {"id": started_on, **differences}])
    _fingerprint_data(split, data, path, digest)
    f.attrs["parents"] = json.dumps(parents)


def _initial_split(
    cfg: TrainVisionConfig, data: CorticalData, init: InitModel | None
) -> tuple[np.ndarray, np.ndarray]:
    """The (train, test) rows of a new run: seeded by episode, or inherited from ``init``."""
    episodes = data.episodes() if cfg.split_by == "episode" else None
    if init is None:
        return split_indices(data.n_rows, cfg.val_fraction, cfg.seed, episodes)
    check_compatible(init, cfg.arch, data.meta)
    train, test, how = inherited_split(
        init, cfg.data, data.meta, data.n_rows, cfg.val_fraction, cfg.seed, episodes,
        data.row_fingerprint,
    )
    console.print(f"starting from {cfg.init_from}: held out by {how}")
    return train, test


def train_vision(
    cfg: TrainVisionConfig,
    *,
    resume: bool = False,
    on_existing: OnExisting | str | None = None,
    show_progress: bool = True,
    epoch_callback: Callable[[int, dict[str, float]], None] | None = None,
    batch_callback: Callable[[int, int], None] | None = None,
    backend: Backend | None = None,
) -> TrainVisionResult:
    """Train ``cfg.arch`` on ``cfg.data`` and write the ``vision_model`` artifact ``cfg.out``.

    ``resume=True`` continues ``<out>.partial`` left by an interrupted run with the same options
    (a finished ``out`` is returned as is, or trained on when it stopped at its ``epochs`` and
    ``cfg.epochs`` is larger); ``on_existing`` (:class:`~retinakit.artifacts.OnExisting`) says
    what happens to an existing ``out`` or partial file otherwise (default: refused, in one
    line). ``epoch_callback(epoch, row)`` is called after each epoch has been
    checkpointed (``row``: that epoch's history); an exception it raises stops the run and keeps
    the partial file, as a Ctrl-C would; ``batch_callback(epoch, batches)`` likewise after each
    training batch (and its mid-epoch checkpoint, if one was due). ``backend``: the one running
    this run (a sweep's worker), recorded in the config.
    """
    validate_config(cfg)
    mode = on_existing_of(on_existing, resume=resume)
    out = Path(cfg.out)
    if mode is OnExisting.RESUME and out.exists() and not partial_path_for(out).exists():
        if not _extends_finished(cfg, out):
            return _result_of(out)
    guard_output(out, mode, resumable=True)  # before any work: a refusal costs nothing
    threads = set_threads(cfg.num_threads)
    device = resolve_device(cfg.device)
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
    if cfg.precision == "bf16" and not native_bf16(device):
        # bf16 training has no fast path there (inference has: retinakit.vision.precision)
        console.print("note: this CPU has no bf16 units (AVX512-BF16 or AMX): bf16 training "
                      "runs several times slower than fp32 here (`retinakit bench vision`)")
    parents = _parents(cfg.data)
    init = load_init_model(cfg.init_from) if cfg.init_from else None
    if init is not None:
        # the starting model, and the data it learnt from: evaluate refuses to test on that
        known = {p.get("id") for p in parents}
        for record in [init.record, *init.cortical_parents]:
            if record.get("id") not in known:
                parents.append(record)
                known.add(record.get("id"))

    with ExitStack() as stack:
        stack.enter_context(terminate_as_interrupt())
        data = stack.enter_context(
            CorticalData(
                cfg.data,
                limit=cfg.limit,
                cache_max_mb=cfg.cache_max_mb,
                block_rows=cfg.block_rows,
                blocks_per_buffer=cfg.blocks_per_buffer,
            )
        )
        # Computed before the output exists, so bad --init-from data fails without a partial file.
        new_split = _initial_split(cfg, data, init)
        writer = stack.enter_context(
            ArtifactWriter(
                out,
                "vision_model",
                config=with_backend(_stored_config(cfg), backend),
                seed=cfg.seed,
                parents=parents,
                resumable=True,
                on_existing=mode,
                check=_partial_damage,
                resume_may_change=RUN_LENGTH_FIELDS,
                announce_resume=False,  # said below, with the epoch and batch
            )
        )
        f = writer.file
        meta = data.meta
        if writer.resumed and "split" in f and f["split"].attrs.get("data_id") != meta.id:
            _accept_rebuilt_data(f, data, cfg.data, parents, writer.partial_path)
        elif writer.resumed and "split" in f and "row_fingerprint" not in f["split"]:
            _fingerprint_data(f["split"], data, cfg.data)  # a run started before it was kept
        if not writer.resumed or "split" not in f:
            train_idx, test_idx = new_split
            split = f.require_group("split")
            for name, arr in (("train_index", train_idx), ("test_index", test_idx)):
                if name in split:
                    del split[name]
                split.create_dataset(name, data=arr)
            split.attrs.update(
                seed=cfg.seed,
                val_fraction=cfg.val_fraction,
                split_by=cfg.split_by,
                n_rows=data.n_rows,
                data_id=meta.id,
            )
            _fingerprint_data(split, data, cfg.data)
            if init is None:
                mean, std = data.channel_stats(train_idx, cfg.norm_rows)
            else:  # the starting weights were learnt on inputs normalised this way
                mean, std = init.mean, init.std
                split.attrs["inherited_from"] = init.record["id"]
            norm = f.require_group("normalisation")
            for name, arr in (("mean", mean), ("std", std)):
                if name in norm:
                    del norm[name]
                norm.create_dataset(name, data=arr)
            hist = f.require_group("history")
            for name, dtype in (
                ("epoch", "int32"),
                ("train_loss", "float64"),
                ("val_loss", "float64"),
                ("lr", "float64"),
                ("seconds", "float64"),
            ):
                if name not in hist:
                    create_rows(hist, name, (), dtype, compression=None)
            f.attrs.update(
                architecture=cfg.arch,
                transform=meta.transform,
                cortical_height=meta.height,
                cortical_width=meta.width,
                cortical_scale=meta.cortical_scale,
                image_width=meta.image_width,
                image_height=meta.image_height,
                n_train=len(train_idx),
                n_test=len(test_idx),
                cortical_config=json.dumps(meta.config, sort_keys=True),
                epochs_done=0,
                best_epoch=-1,
                best_val_loss=float("inf"),
            )
            checkpoint(f)  # the layout is durable: a kill from here on resumes
        train_idx = np.array(f["split/train_index"])
        test_idx = np.array(f["split/test_index"])
        f.attrs["device"] = str(device)
        f.attrs["num_threads"] = threads
        f.attrs["shuffle"] = data.shuffle_mode  # "rows" when the split fits the cache

        torch.manual_seed(cfg.seed)
        model = build_model(cfg.arch)
        model.set_normalisation(np.array(f["normalisation/mean"]), np.array(f["normalisation/std"]))
        if model.spatial:  # where each cortical pixel looks (saved with the weights)
            model.set_positions(cortical_positions(meta))
        f.attrs["feature_dim"] = model.feature_dim
        f.attrs["n_parameters"] = count_parameters(model)
        # Channels-last weights match to_input's layout (NHWC pixels): faster oneDNN kernels.
        model.to(device, memory_format=torch.channels_last)
        optimizer = torch.optim.SGD(
            model.parameters(), lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay
        )
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode="min", factor=cfg.lr_factor, patience=cfg.lr_patience
        )
        epochs_done = int(f.attrs["epochs_done"])
        require(cfg.epochs >= epochs_done, f"{writer.partial_path}: has {epochs_done} epochs done; "
                f"--epochs must be at least that, found {cfg.epochs}")
        if init is not None and epochs_done == 0:
            load_init_weights(model, init)
        resumed, state = _mid_epoch_state(f, epochs_done) if writer.resumed else (None, None)
        if state is None and epochs_done > 0:
            state = read_checkpoint(f, epochs_done)
        if state is not None:
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            scheduler.load_state_dict(state["scheduler"])
            where = (f"in epoch {epochs_done + 1}, after {resumed.images:,} of its images"
                     if resumed is not None else f"after epoch {epochs_done}")
            console.print(f"resuming {writer.partial_path} {where} (of {cfg.epochs})")
        elif writer.resumed:
            console.print(f"resuming {writer.partial_path} before its first epoch (of "
                          f"{cfg.epochs})")
        best_val = float(f.attrs["best_val_loss"])
        history = f["history"]
        for name in history:  # rows of an epoch interrupted before its checkpoint
            truncate_rows(history[name], epochs_done)
        if writer.resumed:
            checkpoint(f)
        n_train = len(train_idx)
        saver = _MidEpochSaver(f, model, optimizer, scheduler, cfg.checkpoint_minutes)
        run_log = _open_run_log(stack, cfg, meta, n_train, epochs_done, resumed)

        # with min_lr the run may end before its last epoch (the bar's eta is then an upper bound)
        of_epochs = f"{cfg.epochs} at most" if cfg.min_lr > 0 else str(cfg.epochs)
        with progress_bar(
            cfg.epochs * n_train,
            f"train {cfg.arch}",
            unit="img",
            completed=epochs_done * n_train + (resumed.images if resumed is not None else 0),
            disable=not show_progress,
        ) as bar:
            for epoch in range(epochs_done, cfg.epochs):
                if _converged(optimizer, cfg.min_lr):  # checked here too, for a resumed run
                    break
                started = time.perf_counter()
                lr = optimizer.param_groups[0]["lr"]
                progress = resumed if resumed is not None else EpochProgress()
                resumed = None

                def on_batch(
                    n: int,
                    loss: float,
                    epoch: int = epoch,
                    progress: EpochProgress = progress,
                    started: float = started,
                    best: float = best_val,
                ) -> None:
                    bar.advance(n)
                    bar.status(
                        f"epoch {epoch + 1}/{of_epochs} train "
                        f"{progress.loss_sum / progress.images:.4f} best val {best:.4f}"
                    )
                    if run_log is not None:
                        run_log.train_batch(epoch, progress.images, progress.batches, loss)
                    saver.after_batch(epoch, progress, started)
                    if batch_callback is not None:
                        batch_callback(epoch + 1, progress.batches)

                rng = np.random.default_rng([cfg.seed, epoch])
                with stop_at_safe_point() as saver.stop:
                    train_loss = _run_epoch(
                        model,
                        data.batches(train_idx, cfg.batch_size, rng, min_batch=2),
                        device,
                        optimizer,
                        on_batch,
                        cfg.precision,
                        progress,
                    )
                train_s = progress.seconds + time.perf_counter() - started
                if cfg.checkpoint_minutes > 0:  # a kill during validation loses no training
                    saver.save(epoch, progress, started)
                if cfg.precise_bn:  # a seeded draw of its own: the epochs' order is unchanged
                    reestimate_batch_norm(
                        model,
                        data.batches(train_idx, cfg.batch_size,
                                     np.random.default_rng([cfg.seed, epoch, 1]), min_batch=2),
                        cfg.precise_bn, device, cfg.precision)
                val_loss = _run_epoch(
                    model, data.batches(test_idx, 256), device, None, precision=cfg.precision,
                    observe=run_log.validation_batch if run_log is not None else None,
                )
                scheduler.step(val_loss)
                if val_loss < best_val:
                    best_val = val_loss
                    write_weights(f.require_group("weights"), model.state_dict())
                    f.attrs["best_epoch"] = epoch + 1
                    f.attrs["best_val_loss"] = best_val
                row = {
                    "epoch": epoch + 1,
                    "train_loss": train_loss,
                    "val_loss": val_loss,
                    "lr": lr,
                    "seconds": progress.seconds + time.perf_counter() - started,
                }
                for name, value in row.items():
                    append_rows(history[name], np.array([value]))
                # The new state goes into the other slot and is flushed before epochs_done
                # names it: a kill at any moment leaves the last checkpoint whole.
                saver.store(epoch, {"epoch": epoch + 1}, epochs_done=epoch + 1)
                bar.status(
                    f"epoch {epoch + 1}/{of_epochs} train {train_loss:.4f} val {val_loss:.4f}"
                )
                if run_log is not None:
                    run_log.epoch(epoch, train_loss=train_loss, val_mse=val_loss, lr=lr,
                                  images_per_s=progress.images / max(train_s, 1e-9))
                if epoch_callback is not None:
                    epoch_callback(epoch + 1, row)
            # a run resumed mid-epoch that then ends at once (its --epochs, or converged by a
            # new --min-lr) leaves that state unused
            f.attrs["batches_done"] = 0
            converged = _converged(optimizer, cfg.min_lr)
            f.attrs["stop_reason"] = "converged" if converged else "epochs"
            if converged:
                bar.status(f"converged after epoch {int(f.attrs['epochs_done'])}: the learning "
                           f"rate is below min_lr {cfg.min_lr:g}")
    return _result_of(out)


def _open_run_log(stack: ExitStack, cfg: TrainVisionConfig, meta: Any, n_train: int,
                  epochs_done: int, resumed: EpochProgress | None) -> VisionRunLog | None:
    """The run's TensorBoard log (None without ``cfg.log_dir``), closed with ``stack``; a
    resumed run's log drops what was logged after its checkpoint."""
    if not cfg.log_dir:
        return None
    from retinakit.errors import RetinakitError

    folder = Path(cfg.log_dir)
    run = start_wandb(cfg.wandb, folder, Path(cfg.out).stem, _stored_config(cfg))
    stack.callback(finish_wandb, run)
    try:  # where each cortical pixel looks, to draw (u, v) on the images
        positions = cortical_positions(meta)
    except RetinakitError:  # the data's retina is not here: the summary prints (u, v) only
        positions = None
    done = epochs_done * n_train + (resumed.images if resumed is not None else 0)
    log = VisionRunLog(folder, n_train=n_train,
                       batches_per_epoch=max(1, n_train // cfg.batch_size),
                       image_size=(meta.image_width, meta.image_height), positions=positions,
                       purge_step=done + 1 if done else None)
    stack.callback(log.close)
    return log


def _extends_finished(cfg: TrainVisionConfig, out: Path) -> bool:
    """Whether ``--resume`` on the finished ``out`` trains it on (to a larger ``--epochs``; it
    then becomes the partial file again, see :func:`~retinakit.artifacts.reopen_finished`)
    rather than returning it as it is; ConfigError when it was made with other options."""
    info = read_info(out, "vision_model")
    done = int(info.attrs["epochs_done"])
    # a converged run would stop where it did with any larger --epochs
    converged = info.attrs.get("stop_reason") == "converged"
    if not same_config(info.config, _stored_config(cfg), RUN_LENGTH_FIELDS):
        differ = differences_text(info.config, _stored_config(cfg),
                                  (*RUN_ONLY_KEYS, *RUN_LENGTH_FIELDS))
        require(False, f"{out}: is finished and was made with other options ({differ}): rerun "
                "with those, or --force to replace it")
    if converged:
        require(cfg.epochs >= done,
                f"{out}: converged after {done} epochs, more than --epochs {cfg.epochs}")
        return False
    if cfg.epochs <= done:
        require(same_config(info.config, _stored_config(cfg)),
                f"{out}: is finished after {done} epochs; --epochs above that trains it on")
        return False
    reopen_finished(out)
    console.print(f"training {out} on from epoch {done} (it had stopped at its --epochs) to at "
                  f"most {cfg.epochs}; the file is replaced when the run ends")
    return True


def _converged(optimizer: torch.optim.Optimizer, min_lr: float) -> bool:
    """Whether the learning rate has dropped below ``min_lr`` (a relative margin absorbs the
    rounding of repeated ÷10: 0.01 / 10 / 10 is 1.0000000000000002e-4)."""
    return min_lr > 0 and optimizer.param_groups[0]["lr"] < min_lr * (1 - 1e-6)


class _MidEpochSaver:
    """Saves the training state within an epoch: every ``minutes`` (0: never) and when a stop
    is requested (``stop``, set per training pass by :func:`stop_at_safe_point`), which it
    then raises as :class:`Interrupted`.

    The state goes into the checkpoint slot that the epoch's end will fill, so the last whole
    epoch's state stays intact beside it; ``batches_done`` names it only once it is flushed."""

    def __init__(self, f, model, optimizer, scheduler, minutes: float) -> None:
        self.f, self.model, self.optimizer, self.scheduler = f, model, optimizer, scheduler
        self.every_s = float(minutes) * 60.0
        self.saved_at = time.perf_counter()
        self.stop: StopRequest = StopRequest()

    def after_batch(self, epoch: int, progress: EpochProgress, started: float) -> None:
        due = self.every_s > 0 and time.perf_counter() - self.saved_at >= self.every_s
        if due or self.stop.requested:
            self.save(epoch, progress, started)
        if self.stop.requested:
            raise Interrupted()

    def save(self, epoch: int, progress: EpochProgress, started: float) -> None:
        """Checkpoint the state after ``progress.batches`` batches of epoch ``epoch + 1``."""
        spent = progress.seconds + time.perf_counter() - started
        # "epoch": the epochs done, this state is within the next one
        self.store(epoch, {"epoch": epoch, "progress": asdict(replace(progress, seconds=spent))},
                   batches_done=progress.batches)

    def store(self, epoch: int, extra: dict, **attrs) -> None:
        """Write the model, optimiser and scheduler states (and ``extra``) into the slot of
        epoch ``epoch + 1``, then :func:`checkpoint` ``attrs`` (what names the new state)."""
        f = self.f
        f.attrs["batches_done"] = 0  # while the slot is rewritten it holds nothing to resume
        f.flush()
        write_blob(
            f.require_group("checkpoint"),
            checkpoint_slot(epoch + 1),
            {
                "model": self.model.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(),
                **extra,
            },
        )
        f.flush()
        checkpoint(f, **attrs)
        self.saved_at = time.perf_counter()


def _mid_epoch_state(f, epochs_done: int) -> tuple[EpochProgress | None, dict | None]:
    """The state a mid-epoch checkpoint saved within epoch ``epochs_done + 1`` and how far that
    epoch had got, or (None, None) when there is none (or it cannot be read: the epoch then
    starts again from the last whole epoch's state)."""
    batches = int(f.attrs.get("batches_done", 0))
    if batches <= 0:
        return None, None
    try:
        state = read_blob(f["checkpoint"], checkpoint_slot(epochs_done + 1))
    except Exception:  # noqa: BLE001 - a torn blob fails in torch.load's own ways
        state = None
    if (not isinstance(state, dict) or state.get("epoch") != epochs_done
            or state.get("progress", {}).get("batches") != batches):
        console.print(f"note: the mid-epoch checkpoint of epoch {epochs_done + 1} is unreadable: "
                      "that epoch starts again")
        return None, None
    return EpochProgress(**state["progress"]), state


_HISTORY = ("epoch", "train_loss", "val_loss", "lr", "seconds")


def _partial_damage(f) -> str | None:
    """Why a partial vision_model file cannot be resumed, or None: its layout, its history
    rows up to ``epochs_done`` and the checkpoint of that epoch must all be there."""
    for group in ("split", "normalisation", "history"):
        if group not in f:
            return f"group '{group}' is missing"
    epochs = int(f.attrs.get("epochs_done", 0))
    reason = rows_intact(f, [f"history/{name}" for name in _HISTORY], epochs)
    if reason is None and epochs > 0:
        read_checkpoint(f, epochs)  # raises when it is not that epoch's, or unreadable
    return reason


def read_history(fh) -> dict[str, list[float]]:
    """The per-epoch history of an open vision_model artifact."""
    if "history" not in fh:
        return {}
    return {name: [float(v) for v in np.array(fh["history"][name])] for name in fh["history"]}


def _result_of(path: Path) -> TrainVisionResult:
    with open_artifact(path, "vision_model") as fh:
        return TrainVisionResult(
            path=path,
            epochs_done=int(fh.attrs["epochs_done"]),
            converged=fh.attrs.get("stop_reason") == "converged",
            best_epoch=int(fh.attrs["best_epoch"]),
            best_val_loss=float(fh.attrs["best_val_loss"]),
            history=read_history(fh),
        )


# --------------------------------------------------------------------------------------------
# Sweeps: one run per (architecture, seed), each a task on a backend
# --------------------------------------------------------------------------------------------


def sweep_out(out: str | os.PathLike, arch: str, seed: int) -> Path:
    """The artifact of one run of a sweep: ``vision.h5`` -> ``vision_resnet64_seed1.h5``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_{arch}_seed{seed}{out.suffix or '.h5'}")


def sweep_configs(cfg: TrainVisionConfig, archs: tuple[str, ...],
                  seeds: tuple[int, ...]) -> list[TrainVisionConfig]:
    """The runs of a sweep over ``archs`` x ``seeds`` (``cfg`` gives every other option); one
    run keeps ``cfg.out``, more get :func:`sweep_out` names."""
    archs = tuple(archs) or (cfg.arch,)
    seeds = tuple(seeds) or (cfg.seed,)
    require(len(set(archs)) == len(archs) and len(set(seeds)) == len(seeds),
            f"--archs/--seeds: expected distinct values, found {list(archs)} and {list(seeds)}")
    single = len(archs) * len(seeds) == 1
    runs = [replace(cfg, arch=a, seed=s, out=cfg.out if single else str(sweep_out(cfg.out, a, s)))
            for a in archs for s in seeds]
    for run in runs:
        validate_config(run)
    return runs


def _sweep_task(state: tuple[Backend | None, OnExisting], run: TrainVisionConfig
                ) -> TrainVisionResult:
    backend, mode = state
    return train_vision(run, on_existing=mode, show_progress=False, backend=backend)


def train_vision_sweep(
    runs: list[TrainVisionConfig],
    *,
    resume: bool = False,
    on_existing: OnExisting | str | None = None,
    show_progress: bool = True,
    backend: Backend | None = None,
) -> list[TrainVisionResult]:
    """Train every run of a sweep (:func:`sweep_configs`), one task each on ``backend``
    (a Ray worker reserves ``backend.num_gpus``); results in the order of ``runs``.

    ``on_existing`` (or ``resume``) applies to every run's output, checked for all of them
    before the first starts. On Ray each run resumes its own partial file, so a worker that dies
    is retried from its last epoch (under ``force``: from the start).
    """
    backend = prepare(backend)
    mode = on_existing_of(on_existing, resume=resume)
    for run in runs:  # every refusal before any run starts
        if mode is not OnExisting.RESUME:
            guard_output(run.out, mode, resumable=True)
    if not backend.is_ray:
        results = []
        for run in runs:
            results.append(train_vision(run, on_existing=mode, show_progress=show_progress,
                                        backend=backend))
        return results
    # checked above: a Ray task resumes what its own first try wrote (a worker died)
    run_mode = OnExisting.FORCE if mode is OnExisting.FORCE else OnExisting.RESUME
    results = []
    tasks = ordered_map(_sweep_task, runs, backend=backend, setup=_sweep_setup,
                        setup_args=(backend, run_mode),
                        describe=lambda r: f"{r.arch} seed {r.seed}")
    with progress_bar(len(runs), "train-vision sweep", unit="runs",
                      disable=not show_progress) as bar:
        for result in tasks:
            results.append(result)
            bar.advance(1)
            bar.status(f"{result.path.name}: best val {result.best_val_loss:.5f}")
    return results


def _sweep_setup(backend: Backend, mode: OnExisting) -> tuple[Backend, OnExisting]:
    return backend, mode
