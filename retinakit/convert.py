"""``retinakit convert``: an images artifact -> a ``cortical`` artifact, through a retina.

The images are streamed in batches through :meth:`Retina.to_cortical` (memory stays flat as N
grows) and written as ``/cortical`` uint8 (N, Hc, Wc, 3); ``/labels/*`` (and ``/camera`` when
present) are copied; ``parents`` records the images artifact and the retina; root attributes
``transform`` ("retina"), ``rows_done``, ``image_width``, ``image_height``, ``cortical_height``,
``cortical_width`` and ``cortical_scale``. An interrupted conversion keeps its partial file and
``resume=True`` continues from ``rows_done``.

The ``downscale`` baseline writes the same kind of artifact with ``transform="downscale"``:
the camera images resized with ``cv2.INTER_AREA`` to the pixel size of a cortical image (given
as ``size`` or taken from a cortical artifact, ``like``), so a network can be trained on the
same pixel budget without the retina.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.artifacts import (
    ArtifactWriter,
    append_rows,
    create_rows,
    open_artifact,
    parent_record,
    read_info,
    require_dataset,
    truncate_rows,
)
from retinakit.collect import record_renderer
from retinakit.config import require
from retinakit.errors import ConfigError
from retinakit.progress import progress_bar, terminate_as_interrupt


@dataclass(frozen=True)
class ConvertConfig:
    """Options of ``retinakit convert``."""

    #: The input ``images`` artifact.
    images: str
    #: Where the ``cortical`` artifact is written.
    out: str
    #: The ``retina`` artifact (transform "retina"); None for the downscale baseline.
    retina: str | None = None
    #: "retina" or "downscale".
    transform: str = "retina"
    #: Cortical image size factor (0.7 = the paper's 30 % downscale), rendered directly.
    scale: float = 0.7
    #: Downscale target (width, height); None = the cortical size of ``like``.
    size: tuple[int, int] | None = None
    #: A cortical artifact whose image size the downscale baseline matches.
    like: str | None = None
    #: Images per batch (memory ~ batch x image size).
    batch_size: int = 8
    #: Torch device of the retina transform ("cpu" or "cuda").
    device: str = "cpu"


class CorticalRows:
    """The row datasets of a cortical artifact being written: ``/cortical`` and ``/labels/*``.

    Shared by ``convert`` and by ``collect --retina`` (which writes the cortical artifact
    directly): :meth:`append` transforms a batch of camera images and appends it with its
    labels, then advances ``rows_done``.
    """

    def __init__(
        self,
        f: h5py.File,
        frame_shape: tuple[int, int],
        labels: dict[str, tuple[tuple[int, ...], Any]],
        *,
        retina: Any = None,
        size: tuple[int, int] | None = None,
        resumed: bool = False,
    ) -> None:
        """``frame_shape``: (Hc, Wc) of the output; ``labels``: name -> (row shape, dtype).
        Exactly one of ``retina`` (a Retina) and ``size`` (downscale (W, H)) is given."""
        self.f = f
        self.retina = retina
        self.size = size
        hc, wc = frame_shape
        if resumed:
            done = int(f.attrs.get("rows_done", 0))
            self.cortical = require_dataset(f, "cortical")
            truncate_rows(self.cortical, done)
            self.labels = {name: require_dataset(f, f"labels/{name}") for name in labels}
            for ds in self.labels.values():
                truncate_rows(ds, done)
        else:
            self.cortical = create_rows(f, "cortical", (hc, wc, 3), "uint8")
            group = f.require_group("labels")
            self.labels = {name: create_rows(group, name, shape, dtype)
                           for name, (shape, dtype) in labels.items()}
            f.attrs["rows_done"] = 0

    @property
    def rows_done(self) -> int:
        return int(self.f.attrs["rows_done"])

    def transform(self, images: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 camera images -> (B, Hc, Wc, 3) uint8."""
        if self.retina is not None:
            return self.retina.to_cortical(images, dtype=np.uint8)
        import cv2

        w, h = self.size
        return np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in images])

    def append(self, images: np.ndarray, labels: dict[str, np.ndarray]) -> int:
        """Transform and append a batch with its labels; flush; returns rows_done."""
        out = self.transform(images)
        append_rows(self.cortical, out)
        for name, ds in self.labels.items():
            append_rows(ds, labels[name])
        self.f.attrs["rows_done"] = self.cortical.shape[0]
        self.f.flush()
        return self.rows_done


def _downscale_size(config: ConvertConfig) -> tuple[int, int]:
    if config.size is not None:
        w, h = (int(v) for v in config.size)
        require(w >= 1 and h >= 1, f"--size must be positive, found {w}x{h}")
        return w, h
    require(config.like is not None,
            "downscale needs --size WxH or --like CORTICAL.h5 (found neither)")
    with open_artifact(config.like, "cortical") as f:
        _, hc, wc, _ = require_dataset(f, "cortical").shape
    return int(wc), int(hc)


def check_retina_fits(
    retina: Any, width: int, height: int, retina_path: Any, images_path: Any
) -> None:
    """Refuse a retina built for another image size than the dataset's."""
    rw, rh = retina.image_size
    if (rw, rh) != (width, height):
        raise ConfigError(
            f"{retina_path}: retina built for {rw}x{rh} images, but {images_path} holds "
            f"{width}x{height} images; build one with `retinakit retina build --width {width} "
            f"--height {height}`"
        )


def convert(
    config: ConvertConfig,
    *,
    resume: bool = False,
    show_progress: bool = True,
    on_batch: Callable[[int], None] | None = None,
) -> Path:
    """Write the cortical (or downscaled) artifact of ``config.images``; returns its path.

    ``resume=True`` continues a partial file left by an interrupted run (same config).
    ``on_batch(rows_done)`` is called after every written batch.
    """
    require(config.transform in ("retina", "downscale"),
            f"transform must be 'retina' or 'downscale', found {config.transform!r}")
    require(config.batch_size >= 1, f"batch_size must be >= 1, found {config.batch_size}")
    images_path = Path(config.images)
    out = Path(config.out)
    require(out.resolve() != images_path.resolve(), f"--out {out} would overwrite the input")
    info = read_info(images_path, "images")
    parents = [parent_record(images_path)]
    retina = None
    size = None
    with open_artifact(images_path, "images") as src:
        images = require_dataset(src, "images")
        n, h, w, c = images.shape
        require(c == 3, f"{images_path}: expected RGB images (N, H, W, 3), found {images.shape}")
        if config.transform == "retina":
            require(config.retina is not None, "transform 'retina' needs --retina RETINA.h5")
            require(config.scale > 0, f"--scale must be > 0, found {config.scale}")
            from retinakit.retina.retina import Retina

            retina = Retina.load(config.retina)
            check_retina_fits(retina, w, h, config.retina, images_path)
            retina = retina.with_cortical_scale(config.scale).to(config.device)
            frame_shape = retina.cortical_shape
            parents.append(parent_record(config.retina))
        else:
            size = _downscale_size(config)
            frame_shape = (size[1], size[0])
        label_group = src["labels"] if "labels" in src else {}
        labels = {name: (ds.shape[1:], ds.dtype) for name, ds in label_group.items()
                  if isinstance(ds, h5py.Dataset)}
        for name, (_, _) in labels.items():
            require(label_group[name].shape[0] >= n,
                    f"{images_path}: labels/{name} has {label_group[name].shape[0]} rows, "
                    f"expected {n}")
        with terminate_as_interrupt(), ArtifactWriter(
            out, "cortical", config=config, seed=info.seed, parents=parents,
            resumable=True, resume=resume,
        ) as writer:
            f = writer.file
            rows = CorticalRows(f, frame_shape, labels, retina=retina, size=size,
                                resumed=writer.resumed)
            if not writer.resumed:
                f.attrs["transform"] = config.transform
                f.attrs["image_width"] = w
                f.attrs["image_height"] = h
                f.attrs["cortical_height"] = frame_shape[0]
                f.attrs["cortical_width"] = frame_shape[1]
                f.attrs["cortical_scale"] = float(config.scale) if retina is not None else 0.0
                for key in ("renderer",):
                    if key in src.attrs:
                        f.attrs[key] = src.attrs[key]
                if "camera" in src:
                    src.copy(src["camera"], f, name="camera")
            start = rows.rows_done
            with progress_bar(n, f"convert ({config.transform})", unit="img", completed=start,
                              disable=not show_progress) as bar:
                for first in range(start, n, config.batch_size):
                    last = min(first + config.batch_size, n)
                    batch = images[first:last]
                    rows.append(batch, {name: label_group[name][first:last] for name in labels})
                    bar.advance(last - first)
                    if on_batch is not None:
                        on_batch(last)
    return out


class CorticalSink:
    """The ``collect --retina`` sink: writes the cortical artifact directly while collecting.

    Follows :class:`retinakit.collect.Sink`. Each block of camera images goes through the
    retina and only the cortical images are kept; labels, ``/camera`` and the root attributes
    are those ``convert`` writes, so ``collect --retina`` gives the same content as ``collect``
    followed by ``convert`` (the config and parents name what was actually run).
    """

    kind = "cortical"

    def __init__(self, config: Any, camera: dict[str, Any], retina: str | os.PathLike,
                 scale: float = 0.7, device: str = "cpu") -> None:
        from retinakit.retina.retina import Retina

        require(scale > 0, f"--scale must be > 0, found {scale}")
        self.config = config
        self.camera = camera
        self.retina_path = Path(retina)
        loaded = Retina.load(self.retina_path)
        check_retina_fits(loaded, config.width, config.height, self.retina_path,
                          f"--width/--height ({config.width}x{config.height})")
        self.retina = loaded.with_cortical_scale(scale).to(device)
        self.scale = float(scale)
        self.parents = [parent_record(self.retina_path)]
        self.config_extra = {"transform": "retina", "retina": str(self.retina_path),
                             "scale": self.scale}
        self.rows: CorticalRows | None = None

    def open(self, fh: h5py.File, resumed: bool) -> int:
        from retinakit.collect import _LABELS, write_camera_group

        labels = {name: (shape, dtype) for name, shape, dtype in _LABELS}
        resumed = resumed and "cortical" in fh
        self.rows = CorticalRows(fh, self.retina.cortical_shape, labels, retina=self.retina,
                                 resumed=resumed)
        if resumed:
            truncate_rows(fh["camera"]["view_matrix"], self.rows.rows_done)
            return self.rows.rows_done
        write_camera_group(fh, self.camera)
        hc, wc = self.retina.cortical_shape
        fh.attrs.update({"transform": "retina", "image_width": self.config.width,
                         "image_height": self.config.height, "cortical_height": hc,
                         "cortical_width": wc, "cortical_scale": self.scale})
        return 0

    def write_block(self, fh: h5py.File, block: Any) -> None:
        record_renderer(fh, block.renderer)
        assert self.rows is not None
        self.rows.append(block.images, {name: getattr(block, name) for name in self.rows.labels})
        append_rows(fh["camera"]["view_matrix"], block.view_matrix)

    def close(self, fh: h5py.File) -> None:  # noqa: ARG002 - nothing left to write
        return None
