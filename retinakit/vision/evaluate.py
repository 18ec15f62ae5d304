"""``retinakit evaluate`` for a ``vision_model``: test-set errors, error by eccentricity, plots.

The test set is the model's recorded held-out split when the data is the artifact it was
trained on (same id); for a merge of that artifact (or of all its inputs) with new data, its
held-out rows there plus every row of the new inputs; every image of the file otherwise.
Metrics:

- ``mse``: mean squared error over both coordinates (the training loss);
- ``mae_u``, ``mae_v``, ``mae``: mean absolute error of u, of v, and of both together;
- ``mean_error_uv``: mean Euclidean error in (u, v) units;
- ``mae_px_u``, ``mae_px_v``, ``mean_error_px``: the same in pixels of the camera image
  (``u * W/2``, ``v * H/2`` with the camera size recorded in the cortical artifact);
- per eccentricity bin of the target's ``|(u, v)|``: count, mean Euclidean error (uv and px);
- ``by_source`` (data made by ``retinakit merge``): the main metrics per input file, e.g. the
  random-exploration and the guided episodes of a mixed dataset, each on its held-out part.

A file that went into a merged training set is refused as test data ("whole file" would
include training images): evaluate on the merged file, whose ``by_source`` covers it.

The ``evaluation`` artifact holds them as the JSON attribute ``metrics`` (and one attribute per
scalar), ``/predictions`` and ``/targets`` (N, 2) float32, ``/index`` (rows of the data file) and
``/eccentricity/{edges, count, mean_error_uv, mean_error_px}``, ``/objects`` (each row's
``labels/object``, where the data has them: what the target was, e.g. "cube 0.0150" for a cube
of another size) and the model's training
``/history/{epoch, lr, train_loss, val_loss, seconds}`` (so its learning curve can be drawn
from the evaluation alone); attribute ``subject`` is "vision_model". Figures (with
``figures``): ``loss_curve.png`` (train/validation loss per epoch, like the paper's Fig. 4),
``error_scatter.png`` and ``error_vs_eccentricity.png``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    guard_output,
    open_artifact,
    parent_record,
    read_info,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import require
from retinakit.errors import ConfigError
from retinakit.integrity import require_finite
from retinakit.progress import progress_bar
from retinakit.threads import set_threads
from retinakit.vision.api import load
from retinakit.vision.data import CorticalData
from retinakit.vision.heldout import read_model_split, rows_of_model_data
from retinakit.vision.train import read_history, resolve_device

#: Metrics repeated per input file of a merged dataset (``by_source``).
SOURCE_METRICS = ("n", "mse", "mae", "mean_error_uv", "mean_error_px", "median_error_px")
#: Default eccentricity bin edges of |(u, v)| (the corner of the image is at sqrt(2)).
ECCENTRICITY_EDGES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.5)


@dataclass
class EvaluateVisionConfig:
    """Options of ``retinakit evaluate`` for a vision model."""

    model: str = ""
    """Path of the ``vision_model`` artifact."""
    data: str = ""
    """Path of the ``cortical`` artifact to evaluate on."""
    out: str | None = None
    """Where to write the ``evaluation`` artifact (None: do not write one)."""
    figures: str | None = None
    """Folder for the PNG figures (None: no figures)."""
    batch_size: int = 128
    """Images per forward pass."""
    limit: int = 0
    """Evaluate on the first ``limit`` test images only (0: all)."""
    eccentricity_edges: tuple[float, ...] = ECCENTRICITY_EDGES
    """Bin edges of the target's |(u, v)| for the error-by-eccentricity table."""
    device: str = "auto"
    """"auto" (CUDA when available), "cpu" or "cuda"."""
    num_threads: int = 0
    """CPU threads for torch (0: OMP_NUM_THREADS where set, else every core; see
    :mod:`retinakit.threads`)."""
    precision: str = ""
    """Numerics of inference, "fp32" or "bf16"; "": those the model was trained in."""


@dataclass
class VisionEvaluation:
    """Metrics of a vision model on a test set (see the module docstring)."""

    metrics: dict[str, Any]
    predictions: np.ndarray
    targets: np.ndarray
    index: np.ndarray
    eccentricity: dict[str, list[float]]
    #: Each evaluated row's ``labels/object`` (bytes), or None where the data has none.
    objects: np.ndarray | None = None
    history: dict[str, list[float]] = field(default_factory=dict)
    out: Path | None = None
    figures: list[Path] = field(default_factory=list)


def uv_metrics(
    pred: np.ndarray,
    target: np.ndarray,
    image_size: tuple[int, int],
    edges: tuple[float, ...] = ECCENTRICITY_EDGES,
) -> tuple[dict[str, Any], dict[str, list[float]]]:
    """Scalar metrics and the per-eccentricity table of predictions vs targets (both (N, 2))."""
    width, height = image_size
    err = pred.astype(np.float64) - target.astype(np.float64)
    err_px = err * np.array([width / 2.0, height / 2.0])
    euclid = np.hypot(err[:, 0], err[:, 1])
    euclid_px = np.hypot(err_px[:, 0], err_px[:, 1])
    metrics: dict[str, Any] = {
        "n": int(len(pred)),
        "mse": float(np.mean(err**2)),
        "mae_u": float(np.mean(np.abs(err[:, 0]))),
        "mae_v": float(np.mean(np.abs(err[:, 1]))),
        "mae": float(np.mean(np.abs(err))),
        "mean_error_uv": float(np.mean(euclid)),
        "mae_px_u": float(np.mean(np.abs(err_px[:, 0]))),
        "mae_px_v": float(np.mean(np.abs(err_px[:, 1]))),
        "mean_error_px": float(np.mean(euclid_px)),
        "median_error_px": float(np.median(euclid_px)),
        "image_width": int(width),
        "image_height": int(height),
    }
    ecc = np.hypot(target[:, 0], target[:, 1])
    bins = np.clip(np.digitize(ecc, edges[1:-1]), 0, len(edges) - 2)
    table: dict[str, list[float]] = {
        "edges": list(map(float, edges)),
        "count": [],
        "mean_error_uv": [],
        "mean_error_px": [],
    }
    for b in range(len(edges) - 1):
        sel = bins == b
        table["count"].append(int(sel.sum()))
        table["mean_error_uv"].append(float(euclid[sel].mean()) if sel.any() else float("nan"))
        table["mean_error_px"].append(float(euclid_px[sel].mean()) if sel.any() else float("nan"))
    return metrics, table


def metrics_by_source(
    pred: np.ndarray, target: np.ndarray, source: np.ndarray, inputs: list[str],
    image_size: tuple[int, int],
) -> list[dict[str, Any]]:
    """:data:`SOURCE_METRICS` of the rows from each input of a merged dataset."""
    rows = []
    for k in np.unique(source):
        sel = source == k
        metrics, _ = uv_metrics(pred[sel], target[sel], image_size)
        name = inputs[int(k)] if int(k) < len(inputs) else f"input {int(k)}"
        rows.append({"source": int(k), "input": name,
                     **{key: metrics[key] for key in SOURCE_METRICS}})
    return rows


def _source_labels(path: str, index: np.ndarray) -> tuple[np.ndarray | None, list[str]]:
    """``labels/source`` of ``index`` and the merged inputs, or (None, []) for unmerged data."""
    with open_artifact(path, "cortical") as fh:
        if "labels/source" not in fh:
            return None, []
        source = np.asarray(fh["labels/source"][:])[index]
    return source, [str(p) for p in read_info(path).config.get("inputs", [])]


def _object_labels(path: str, index: np.ndarray) -> np.ndarray | None:
    """``labels/object`` of ``index`` (what each row's target was), or None without them."""
    with open_artifact(path, "cortical") as fh:
        if "labels/object" not in fh:
            return None
        return np.asarray(fh["labels/object"][:])[index]


def _predict_setup(cfg: EvaluateVisionConfig, model: Any = None) -> Any:
    """A worker's model (``model``: the calling process's, when the work runs there)."""
    if model is not None:
        return model
    set_threads(cfg.num_threads)
    return load(cfg.model, device=resolve_device(cfg.device), precision=cfg.precision or None)


def _predict_task(model: Any, item: tuple[int, np.ndarray, int]) -> np.ndarray:
    _, images, batch_size = item
    return model.predict_cortical(images, batch_size=batch_size)


def _describe_batch(item: tuple[int, np.ndarray, int]) -> str:
    first, images, _ = item
    return f"test images {first}-{first + len(images) - 1}"


def evaluate_vision(cfg: EvaluateVisionConfig, *, show_progress: bool = True,
                    backend: Backend | None = None,
                    on_existing: OnExisting | str = OnExisting.REFUSE) -> VisionEvaluation:
    """Evaluate a vision model on a cortical artifact; write the evaluation artifact and figures.

    Refuses (ConfigError) data whose cortical size or transform differs from the model's, and
    (before any work) an existing ``cfg.out`` unless ``on_existing`` is ``force``.
    ``backend``: where the batches are predicted (:mod:`retinakit.backends`; default this
    process; a Ray worker reserves ``backend.num_gpus`` for the model).
    """
    if cfg.out:
        guard_output(cfg.out, on_existing)
    backend = prepare(backend)
    require(bool(cfg.model), "model: a vision_model artifact path is required")
    require(bool(cfg.data), "data: a cortical artifact path is required")
    require(cfg.batch_size >= 1, f"batch_size must be >= 1, found {cfg.batch_size}")
    require(cfg.limit >= 0, f"limit must be >= 0 (0: all), found {cfg.limit}")
    edges = tuple(float(e) for e in cfg.eccentricity_edges)
    require(
        len(edges) >= 2 and all(a < b for a, b in zip(edges[:-1], edges[1:], strict=True)),
        f"eccentricity_edges must be increasing and at least 2, found {list(edges)}",
    )
    set_threads(cfg.num_threads)
    device = resolve_device(cfg.device)
    model = load(cfg.model, device=device, precision=cfg.precision or None)
    with open_artifact(cfg.model, "vision_model") as fh:
        history = read_history(fh)
        split = read_model_split(fh)
    split_rows = split.n_rows if split is not None else 0

    with CorticalData(cfg.data, cache_max_mb=0) as data:
        meta = data.meta
        if (meta.height, meta.width) != model.cortical_shape:
            raise ConfigError(
                f"{cfg.data}: cortical images are {meta.height}x{meta.width} but the model "
                f"{cfg.model} was trained on {model.cortical_shape[0]}x{model.cortical_shape[1]}; "
                f"{fitting_data_hint(cfg.model, meta)}"
            )
        if meta.transform != model.transform:
            raise ConfigError(
                f"{cfg.data}: transform is '{meta.transform}' but the model {cfg.model} was "
                f"trained on '{model.transform}' images"
            )
        trained_on = split is not None and meta.id == split.data_id
        if not trained_on and any(
            p.get("kind") == "cortical" and p.get("id") == meta.id for p in model.parents
        ):
            raise ConfigError(
                f"{cfg.data}: part of the model's training data (an input of the merged file it "
                "was trained on); evaluate on that merged file: its held-out split is reported "
                "per input file"
            )
        own = (None if split is None
               else rows_of_model_data(split, cfg.data, meta, data.row_fingerprint))
        if own is None:
            index, subset = np.arange(data.n_rows), "whole file"
        elif trained_on:
            index, subset = split.test_index, "test split"
        else:  # its data collected again, or merged with more: its held-out rows, the new ones
            others = np.setdiff1d(np.arange(data.n_rows), own)
            index = np.sort(np.concatenate([own[split.test_index], others]))
            subset = "test split + new inputs" if len(others) else "test split"
        index = index[index < data.n_rows]
        if cfg.limit:
            index = index[: cfg.limit]
        require(len(index) > 0, f"{cfg.data}: no images to evaluate")
        image_size = (meta.image_width or 0, meta.image_height or 0)
        preds, targets = [], []
        remote = backend is not None and backend.is_ray
        batches: list = []  # the targets of the batches in flight, in order

        def items():
            first = 0
            for images, tgt in data.batches(index, cfg.batch_size):
                batches.append(tgt)
                yield first, images, cfg.batch_size
                first += len(images)

        results = ordered_map(_predict_task, items(), backend=backend, setup=_predict_setup,
                              setup_args=(cfg,) if remote else (cfg, model),
                              describe=_describe_batch)
        with progress_bar(len(index), "evaluate", unit="img", disable=not show_progress) as bar:
            for pred_batch in results:
                preds.append(pred_batch)
                targets.append(batches.pop(0))
                bar.advance(len(pred_batch))
    pred = np.concatenate(preds).astype(np.float32)
    target = np.concatenate(targets).astype(np.float32)
    # a NaN model (or data) gives no evaluation: refused before anything is printed or written
    require_finite(pred, f"{cfg.model}: its predictions on {cfg.data}")
    metrics, table = uv_metrics(pred, target, image_size, edges)
    require_finite([metrics[k] for k in ("mse", "mae", "mean_error_uv")],
                   f"{cfg.model}: its evaluation on {cfg.data} (mse, mae, mean_error_uv)")
    source, inputs = _source_labels(cfg.data, index)
    objects = _object_labels(cfg.data, index)
    if source is not None:
        metrics["by_source"] = metrics_by_source(pred, target, source, inputs, image_size)
    metrics.update(
        subset=subset,
        architecture=model.architecture,
        transform=model.transform,
        best_epoch=model.best_epoch,
        epochs_done=model.epochs_done,
        cortical_height=model.cortical_shape[0],
        cortical_width=model.cortical_shape[1],
        stop_reason=model.stop_reason,
        split_rows=split_rows,
        # the training's wall time, its epochs' sum (with whatever shared the machine then)
        training_seconds=float(sum(history.get("seconds", []))),
    )
    if not image_size[0]:
        for k in ("mae_px_u", "mae_px_v", "mean_error_px", "median_error_px"):
            metrics[k] = float("nan")  # no camera size recorded in the data
    result = VisionEvaluation(
        metrics=metrics,
        predictions=pred,
        targets=target,
        index=index,
        eccentricity=table,
        history=history,
        objects=objects,
    )
    if cfg.figures:
        result.figures = write_figures(
            result, Path(cfg.figures), title=f"{model.architecture} ({model.transform})"
        )
    if cfg.out:
        result.out = write_evaluation(cfg, result, backend, on_existing=on_existing)
    return result


def write_evaluation(cfg: EvaluateVisionConfig, result: VisionEvaluation,
                     backend: Backend | None = None,
                     on_existing: OnExisting | str = OnExisting.REFUSE) -> Path:
    """Write the ``evaluation`` artifact of a vision model (layout in the module docstring);
    ``backend``: the one that ran it, recorded in the config."""
    out = Path(cfg.out or "eval.h5")
    kept = {k: v for k, v in vars(cfg).items() if k not in ("device", "num_threads")}
    config = with_backend(kept, backend)
    with ArtifactWriter(
        out,
        "evaluation",
        config=config,
        parents=[parent_record(cfg.model), parent_record(cfg.data)],
        on_existing=on_existing,
    ) as w:
        f = w.file
        f.attrs["subject"] = "vision_model"
        f.attrs["metrics"] = json.dumps(result.metrics, sort_keys=True)
        for key, value in result.metrics.items():
            if not isinstance(value, (list, dict)):  # by_source lives in the JSON only
                f.attrs[key] = value
        f.create_dataset("predictions", data=result.predictions)
        f.create_dataset("targets", data=result.targets)
        f.create_dataset("index", data=result.index.astype(np.int64))
        if result.objects is not None:
            f.create_dataset("objects", data=result.objects)
        g = f.create_group("eccentricity")
        for key, values in result.eccentricity.items():
            g.create_dataset(key, data=np.asarray(values))
        if result.history:
            h = f.create_group("history")
            for key, values in result.history.items():
                h.create_dataset(key, data=np.asarray(values, dtype=np.float64))
    return out


def write_figures(result: VisionEvaluation, folder: Path, title: str = "") -> list[Path]:
    """The loss curve (Fig. 4 style), error scatter and error-by-eccentricity PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    hist = result.history
    if hist.get("epoch"):
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(hist["epoch"], hist["train_loss"], label="train")
        ax.plot(hist["epoch"], hist["val_loss"], label="validation")
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel("MSE loss")
        ax.set_title(f"{title} training")
        ax.legend()
        fig.tight_layout()
        paths.append(folder / "loss_curve.png")
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)

    err = np.hypot(*(result.predictions - result.targets).T)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    sc = axes[0].scatter(result.targets[:, 0], result.targets[:, 1], c=err, s=6, cmap="viridis")
    axes[0].set_xlim(-1, 1)
    axes[0].set_ylim(1, -1)  # image coordinates: v grows downwards
    axes[0].set_xlabel("target u")
    axes[0].set_ylabel("target v")
    axes[0].set_title("error |pred - target| by position")
    fig.colorbar(sc, ax=axes[0])
    for k, name in enumerate("uv"):
        axes[1].scatter(result.targets[:, k], result.predictions[:, k], s=4, label=name, alpha=0.6)
    axes[1].plot([-1, 1], [-1, 1], "k--", lw=1)
    axes[1].set_xlabel("target")
    axes[1].set_ylabel("prediction")
    axes[1].set_title(f"{title}: MSE {result.metrics['mse']:.2e}")
    axes[1].legend()
    fig.tight_layout()
    paths.append(folder / "error_scatter.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    table = result.eccentricity
    edges = np.array(table["edges"])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.bar((edges[:-1] + edges[1:]) / 2, table["mean_error_uv"], width=np.diff(edges) * 0.9)
    ax.set_xlabel("eccentricity |(u, v)| of the target")
    ax.set_ylabel("mean error (u, v units)")
    ax.set_title(f"{title}: error vs eccentricity")
    fig.tight_layout()
    paths.append(folder / "error_vs_eccentricity.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def fitting_data_hint(model_path: str, meta: Any) -> str:
    """What to convert (or collect) so that the data fits the model: the setting that differs,
    with the value that would fit, e.g. "convert with --scale 0.35 (or --like MODEL)"."""
    from retinakit.artifacts import read_info

    attrs = read_info(model_path).attrs
    want = (attrs.get("image_width"), attrs.get("image_height"))
    have = (meta.image_width, meta.image_height)
    hints = []
    if None not in want and tuple(map(int, have)) != tuple(map(int, want)):
        hints.append(f"collect at --width {want[0]} --height {want[1]}")
    scale = attrs.get("cortical_scale")
    if attrs.get("transform") == "retina" and scale:
        hints.append(f"convert with --scale {float(scale):g}")
    elif attrs.get("cortical_width"):
        hints.append(f"convert --downscale --size {attrs['cortical_width']}x"
                     f"{attrs['cortical_height']}")
    todo = " and ".join(hints) or "convert with the same retina and scale"
    return f"{todo} (or --like {model_path})"

