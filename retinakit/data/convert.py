"""``retinakit convert``: an images artifact -> a ``cortical`` artifact, through a retina.

The images are streamed in batches through :meth:`Retina.to_cortical` (memory stays flat as N
grows) and written as ``/cortical`` uint8 (N, Hc, Wc, 3); ``/labels/*`` (and ``/camera`` when
present) are copied; ``parents`` records the images artifact and the retina; root attributes
``transform`` ("retina"), ``rows_done``, ``image_width``, ``image_height``, ``cortical_height``,
``cortical_width``, ``cortical_scale`` and ``retina_path`` (which of the retina's kernels made
the rows, :data:`~retinakit.retina.retina.PATHS`: the driver's path, which every worker must take,
as a resumed conversion takes the file's; a worker that cannot is refused in one line, since two
paths may round a value near .5 to neighbouring levels). An interrupted conversion keeps its
partial file and
``resume=True`` continues from ``rows_done`` (each batch is a
:func:`~retinakit.artifacts.checkpoint`; a partial file damaged by a kill starts again).

The plain front ends (:data:`PLAIN_TRANSFORMS`, :func:`plain_frames`) write the same kind of
artifact at the pixel size of a cortical image (given as ``size`` or taken from a cortical
artifact, ``like``), so a network can be trained on the same pixel budget without the retina:
``transform="downscale"``, the whole frame resized with ``cv2.INTER_AREA``; ``"crop"``, the
window of that size at the frame's centre at full resolution (the fovea alone: all the detail,
a small part of the view).
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    append_compressed_rows,
    append_rows,
    checkpoint,
    compress_row,
    create_rows,
    describe_partial,
    finished_run,
    guard_output,
    on_existing_of,
    open_artifact,
    parent_record,
    read_info,
    read_rows,
    require_dataset,
    rows_intact,
    truncate_rows,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import config_to_dict, require
from retinakit.data.collect import record_renderer
from retinakit.errors import ConfigError
from retinakit.progress import progress_bar, terminate_as_interrupt

#: The front ends that turn a camera frame into a network's input image.
TRANSFORMS = ("retina", "downscale", "crop")
#: Those without a retina, at a cortical image's pixel size (:func:`plain_frames`).
PLAIN_TRANSFORMS = ("downscale", "crop")


def plain_frames(images: np.ndarray, transform: str, size: tuple[int, int]) -> np.ndarray:
    """Camera frames uint8 (B, H, W, 3) -> (B, h, w, 3) by a plain front end, ``size`` = (w, h):
    "downscale" resizes the whole frame (``cv2.INTER_AREA``: each output pixel the mean of the
    input pixels it covers); "crop" keeps the w x h window at the frame's centre, pixel for
    pixel (offset ((W - w) // 2, (H - h) // 2)). The one implementation: convert, collect's
    companion files and a model's camera transform (``vision.api``) all call it."""
    w, h = size
    if transform == "crop":
        height, width = images.shape[1:3]
        require(w <= width and h <= height,
                f"crop: a {w}x{h} window does not fit {width}x{height} frames")
        x0, y0 = (width - w) // 2, (height - h) // 2
        return np.ascontiguousarray(images[:, y0:y0 + h, x0:x0 + w])
    require(transform == "downscale",
            f"transform must be one of {', '.join(PLAIN_TRANSFORMS)}, found {transform!r}")
    import cv2

    return np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in images])


@dataclass(frozen=True)
class ConvertConfig:
    """Options of ``retinakit convert``."""

    #: The input ``images`` artifact.
    images: str
    #: Where the ``cortical`` artifact is written.
    out: str
    #: The ``retina`` artifact (transform "retina"); None for the plain front ends.
    retina: str | None = None
    #: "retina", "downscale" (the whole frame resized) or "crop" (the frame's centre at full
    #: resolution), the last two at ``size`` (:func:`plain_frames`).
    transform: str = "retina"
    #: Cortical image size factor (0.7 = the paper's 30 % downscale), rendered directly.
    scale: float = 0.7
    #: Downscale or crop size (width, height); None = the cortical size of ``like``.
    size: tuple[int, int] | None = None
    #: A cortical artifact whose image size the downscale or crop matches.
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
        retina_path: str | None = None,
        plain: str = "downscale",
    ) -> None:
        """``frame_shape``: (Hc, Wc) of the output; ``labels``: name -> (row shape, dtype).
        Exactly one of ``retina`` (a Retina) and ``size`` ((W, H) of the plain front end
        ``plain``, :func:`plain_frames`) is given; ``retina_path``: the retina's path the rows
        are made by (:func:`retina_path_of`)."""
        self.f = f
        self.retina = retina
        self.size = size
        self.plain = plain
        self.retina_path = retina_path
        hc, wc = frame_shape
        if resumed:
            done = int(f.attrs.get("rows_done", 0))
            self.cortical = require_dataset(f, "cortical")
            truncate_rows(self.cortical, done)
            self.labels = {name: require_dataset(f, f"labels/{name}") for name in labels}
            for ds in self.labels.values():
                truncate_rows(ds, done)
        else:
            # One image per chunk, each written once, and labels uncompressed (rewritten in
            # place): a kill at any moment leaves the checkpointed rows intact (see
            # retinakit.data.collect._LABELS).
            self.cortical = create_rows(f, "cortical", (hc, wc, 3), "uint8", rows_per_chunk=1)
            group = f.require_group("labels")
            self.labels = {name: create_rows(group, name, shape, dtype, compression=None)
                           for name, (shape, dtype) in labels.items()}
            f.attrs["rows_done"] = 0

    @property
    def rows_done(self) -> int:
        return int(self.f.attrs["rows_done"])

    def transform(self, images: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 camera images -> (B, Hc, Wc, 3) uint8."""
        if self.retina is not None:
            return cortical_bytes(self.retina, images, self.retina_path)
        return plain_frames(images, self.plain, self.size)

    def append(self, images: np.ndarray, labels: dict[str, np.ndarray]) -> int:
        """Transform and append a batch with its labels; flush; returns rows_done."""
        out = self.transform(images)
        append_rows(self.cortical, out)
        return self._append_labels(labels)

    def append_compressed(self, chunks: list[bytes], labels: dict[str, np.ndarray]) -> int:
        """Append cortical rows already transformed and compressed (:func:`convert_task`)
        with their labels; flush; returns rows_done."""
        append_compressed_rows(self.cortical, chunks, checksummed=True)
        return self._append_labels(labels)

    def _append_labels(self, labels: dict[str, np.ndarray]) -> int:
        for name, ds in self.labels.items():
            append_rows(ds, labels[name])
        checkpoint(self.f, rows_done=self.cortical.shape[0])
        return self.rows_done

    @staticmethod
    def check(f: h5py.File, labels: Any, extra: tuple[str, ...] = ()) -> str | None:
        """Why a partial cortical file cannot be resumed (see
        :func:`~retinakit.artifacts.rows_intact`), or None."""
        names = ("cortical", *(f"labels/{name}" for name in labels), *extra)
        return rows_intact(f, names, int(f.attrs.get("rows_done", 0)))


def _downscale_size(config: ConvertConfig) -> tuple[int, int]:
    if config.size is not None:
        w, h = (int(v) for v in config.size)
        require(w >= 1 and h >= 1, f"--size must be positive, found {w}x{h}")
        return w, h
    require(config.like is not None,
            f"{config.transform} needs --size WxH or --like CORTICAL.h5 (found neither)")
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
            f"{width}x{height} images; collect with --width {rw} --height {rh} (or --like "
            f"{retina_path}), or build a retina for these with `retinakit retina build --width "
            f"{width} --height {height}`"
        )


def retina_path_of(f: h5py.File, retina: Any, device: str, resumed: bool) -> str:
    """The retina's path (:data:`~retinakit.retina.retina.PATHS`) the rows of cortical file
    ``f`` are made by: what a resumed file records, else what this process takes on ``device``
    (recorded in the ``retina_path`` attribute). A resumed file made before the attribute
    existed goes on with this process's path and records none (its first rows' is unknown)."""
    if resumed and "retina_path" in f.attrs:
        return str(f.attrs["retina_path"])
    path = retina.path(3, device=device)
    if not resumed:
        f.attrs["retina_path"] = path
    return path


def cortical_bytes(retina: Any, images: np.ndarray, path: str | None) -> np.ndarray:
    """(B, Hc, Wc, 3) uint8 cortical images of ``images`` by the retina's ``path`` (None: this
    process's own), refused in one line where this process cannot take it."""
    if path is None:
        return retina.to_cortical(images, dtype=np.uint8)
    from retinakit.retina.retina import path_backend

    retina.require_path(path, images.shape[-1])
    return retina.to_cortical(images, dtype=np.uint8, backend=path_backend(path))


def convert_setup(retina: Any, size: tuple[int, int] | None, device: str,
                  path: str | None = None, plain: str = "downscale") -> Any:
    """A worker's transform (the retina on its device and the path it must take, or the
    plain front end and its size)."""
    if retina is not None:
        retina = retina.to(device)
    return retina, size, path, plain


def convert_task(state: Any, item: tuple[int, int, np.ndarray]) -> list[bytes]:
    """One row range: its camera images transformed and compressed (one chunk a row). The
    path is checked in every task, not in the setup: a local pool whose initializer raises
    would start new workers for ever."""
    retina, size, path, plain = state
    _, _, images = item
    out = cortical_bytes(retina, images, path) if retina is not None else plain_frames(
        images, plain, size)
    return [compress_row(row, checksum=True) for row in out]


def _describe_rows(item: tuple[int, int, Any]) -> str:
    return f"rows {item[0]}-{item[1] - 1}"


def convert(
    config: ConvertConfig,
    *,
    resume: bool = False,
    on_existing: OnExisting | str | None = None,
    show_progress: bool = True,
    on_batch: Callable[[int], None] | None = None,
    backend: Backend | None = None,
) -> Path:
    """Write the cortical (or downscaled) artifact of ``config.images``; returns its path.

    ``resume=True`` continues a partial file left by an interrupted run (same config, either
    backend); ``on_existing`` (:class:`~retinakit.artifacts.OnExisting`) says what happens to
    an existing output or partial file otherwise (default: refused). ``on_batch(rows_done)``
    is called after every written batch. ``backend``: where
    the batches are transformed (:mod:`retinakit.backends`: row ranges as tasks, the retina
    sent to the object store once; default in this process); the rows do not depend on it.
    """
    mode = on_existing_of(on_existing, resume=resume)
    backend = prepare(backend)
    require(config.transform in TRANSFORMS,
            f"transform must be one of {', '.join(TRANSFORMS)}, found {config.transform!r}")
    require(config.batch_size >= 1, f"batch_size must be >= 1, found {config.batch_size}")
    images_path = Path(config.images)
    out = Path(config.out)
    require(out.resolve() != images_path.resolve(), f"--out {out} would overwrite the input")
    stored = with_backend(config_to_dict(config), backend)
    parents = [parent_record(images_path)]
    if config.transform == "retina" and config.retina is not None:
        from retinakit.retina.retina import retina_parent_record

        parents.append(retina_parent_record(config.retina))
    if mode is OnExisting.RESUME and finished_run(out, "cortical", stored, parents=parents):
        return out  # finished already: nothing to resume
    info = read_info(images_path, "images")
    with open_artifact(images_path, "images") as src:
        total = require_dataset(src, "images").shape[0]
    # before any work: a refusal costs nothing
    guard_output(out, mode, resumable=True,
                 partial_holds=functools.partial(describe_partial, total=total))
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
            retina = retina.with_cortical_scale(config.scale)  # to config.device in workers
            frame_shape = retina.cortical_shape
        else:
            size = _downscale_size(config)
            frame_shape = (size[1], size[0])
            require(config.transform != "crop" or (size[0] <= w and size[1] <= h),
                    f"crop: a {size[0]}x{size[1]} window does not fit {images_path}'s {w}x{h} "
                    f"frames")
        label_group = src["labels"] if "labels" in src else {}
        labels = {name: (ds.shape[1:], ds.dtype) for name, ds in label_group.items()
                  if isinstance(ds, h5py.Dataset)}
        for name, (_, _) in labels.items():
            require(label_group[name].shape[0] >= n,
                    f"{images_path}: labels/{name} has {label_group[name].shape[0]} rows, "
                    f"expected {n}")
        with terminate_as_interrupt(), ArtifactWriter(
            out, "cortical", config=stored,
            seed=info.seed, parents=parents,
            resumable=True, on_existing=mode, check=lambda f: CorticalRows.check(f, labels),
            rows_total=n,
        ) as writer:
            f = writer.file
            rows = CorticalRows(f, frame_shape, labels, resumed=writer.resumed)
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
            path = (retina_path_of(f, retina, config.device, writer.resumed)
                    if retina is not None else None)
            checkpoint(f)  # the layout (or the rows cut back to) is durable
            start = rows.rows_done
            ranges = [(first, min(first + config.batch_size, n))
                      for first in range(start, n, config.batch_size)]
            # read lazily: only the batches in flight are in memory
            items = ((first, last, read_rows(images, first, last)) for first, last in ranges)
            results = ordered_map(convert_task, items, backend=backend, setup=convert_setup,
                                  setup_args=(retina, size, config.device, path,
                                              config.transform),
                                  describe=_describe_rows)
            with progress_bar(n, f"convert ({config.transform})", unit="img", completed=start,
                              disable=not show_progress) as bar:
                for (first, last), chunks in zip(ranges, results, strict=True):
                    rows.append_compressed(
                        chunks, {name: read_rows(label_group[name], first, last)
                                 for name in labels})
                    bar.advance(last - first)
                    if on_batch is not None:
                        on_batch(last)
    return out


class CorticalSink:
    """The ``collect --retina`` sink: writes the cortical artifact directly while collecting.

    Follows :class:`retinakit.data.collect.Sink`. Each block of camera images goes through the
    retina and only the cortical images are kept; labels, ``/camera`` and the root attributes
    are those ``convert`` writes, so ``collect --retina`` gives the same content as ``collect``
    followed by ``convert`` (the config and parents name what was actually run).
    """

    kind = "cortical"

    def __init__(self, config: Any, camera: dict[str, Any], retina: str | os.PathLike,
                 scale: float = 0.7, device: str = "cpu",
                 also_downscale: str | os.PathLike | None = None) -> None:
        """``also_downscale``: also write the plain-downscale baseline of the same frames, at
        the cortical image's pixel size, to this path (what ``convert --downscale --like``
        gives from a kept images artifact)."""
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
        from retinakit.retina.retina import retina_parent_record

        self.parents = [retina_parent_record(self.retina_path)]
        self.config_extra = {"transform": "retina", "retina": str(self.retina_path),
                             "scale": self.scale}
        self.rows: CorticalRows | None = None
        self.downscale_path = None if also_downscale is None else Path(also_downscale)
        self.downscale_rows: CorticalRows | None = None
        self._downscale_writer: ArtifactWriter | None = None
        if self.downscale_path is not None:
            self.config_extra["also_downscale"] = str(self.downscale_path)

    def _labels(self) -> dict[str, tuple[tuple[int, ...], Any]]:
        from retinakit.data.collect import _LABELS

        return {name: (shape, dtype) for name, shape, dtype in _LABELS}

    @contextlib.contextmanager
    def companions(self, stored_config: dict[str, Any], parents: list[dict[str, Any]],
                   on_existing: OnExisting | str) -> Iterator[None]:
        """The downscale baseline's own resumable artifact, open while collect writes (collect
        enters this around its writer; without ``also_downscale`` it does nothing). It is
        written and checkpointed before the cortical file at every block, so after a kill it
        holds at least the cortical file's rows, and :meth:`open` cuts it back to them."""
        if self.downscale_path is None:
            yield
            return
        require(self.downscale_path.resolve() != self.retina_path.resolve(),
                f"--also-downscale {self.downscale_path} would overwrite the retina")
        hc, wc = self.retina.cortical_shape
        # collect's options, then what was done to its frames: resized to the cortical image's
        # size, which the retina and scale set (the retina itself is not a parent: unused)
        skip = ("transform", "retina", "scale", "also_downscale")
        config = {**{k: v for k, v in stored_config.items() if k not in skip},
                  "transform": "downscale", "size": [wc, hc],
                  "size_of": {"retina": str(self.retina_path), "scale": self.scale}}
        parents = [p for p in parents if p.get("kind") != "retina"]
        labels = self._labels()
        with ArtifactWriter(self.downscale_path, "cortical", config=config,
                            seed=self.config.seed, parents=parents, resumable=True,
                            on_existing=on_existing,
                            check=lambda f: CorticalRows.check(f, labels,
                                                               ("camera/view_matrix",))
                            ) as writer:
            self._downscale_writer = writer
            yield
            self._downscale_writer = None

    def check(self, fh: h5py.File) -> str | None:
        from retinakit.data.collect import _LABELS

        return CorticalRows.check(fh, [name for name, _, _ in _LABELS], ("camera/view_matrix",))

    def open(self, fh: h5py.File, resumed: bool) -> int:
        labels = self._labels()
        resumed = resumed and "cortical" in fh
        self.rows = CorticalRows(fh, self.retina.cortical_shape, labels, retina=self.retina,
                                 resumed=resumed)
        done = self.rows.rows_done if resumed else 0
        self._open_layout(fh, resumed, done, "retina", self.scale)
        self.rows.retina_path = retina_path_of(fh, self.retina, str(self.retina.device),
                                               resumed)
        if self._downscale_writer is not None:
            down = self._downscale_writer.file
            down_resumed = self._downscale_writer.resumed and "cortical" in down
            hc, wc = self.retina.cortical_shape
            self.downscale_rows = CorticalRows(down, (hc, wc), labels, size=(wc, hc),
                                               resumed=down_resumed)
            have = self.downscale_rows.rows_done if down_resumed else 0
            if have < done:
                raise ConfigError(
                    f"{self.downscale_path}: holds {have} rows, {fh.filename} {done}: the "
                    f"two were not written together; delete both partial files and start again")
            if down_resumed:
                truncate_rows(self.downscale_rows.cortical, done)
                for ds in self.downscale_rows.labels.values():
                    truncate_rows(ds, done)
            self._open_layout(down, down_resumed, done, "downscale", 0.0)
            checkpoint(down, rows_done=done)
        return done

    def _open_layout(self, fh: h5py.File, resumed: bool, done: int, transform: str,
                     scale: float) -> None:
        """``/camera`` and the root attributes convert writes (cut back to ``done`` when
        resumed)."""
        from retinakit.data.collect import write_camera_group

        if resumed:
            truncate_rows(fh["camera"]["view_matrix"], done)
            return
        write_camera_group(fh, self.camera)
        hc, wc = self.retina.cortical_shape
        fh.attrs.update({"transform": transform, "image_width": self.config.width,
                         "image_height": self.config.height, "cortical_height": hc,
                         "cortical_width": wc, "cortical_scale": scale})

    def write_block(self, fh: h5py.File, block: Any) -> None:
        assert self.rows is not None
        labels = {name: getattr(block, name) for name in self.rows.labels}
        if self.downscale_rows is not None:
            # first: after a kill it holds the cortical file's rows or more, never fewer
            down = self._downscale_writer.file
            record_renderer(down, block.renderer)
            append_rows(down["camera"]["view_matrix"], block.view_matrix)
            self.downscale_rows.append(block.images, labels)
        record_renderer(fh, block.renderer)
        self.rows.append(block.images, labels)
        append_rows(fh["camera"]["view_matrix"], block.view_matrix)

    def close(self, fh: h5py.File) -> None:  # noqa: ARG002 - nothing left to write
        return None
