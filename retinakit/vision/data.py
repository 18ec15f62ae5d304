"""Streaming cortical-image batches from a ``cortical`` artifact, with a seeded train/test split.

Memory cache rule: when the rows used (``limit`` or all) take at most ``cache_max_mb`` MiB
(default 1024) they are read once into memory, and a training epoch is a full row-level
permutation of the split (true SGD sampling). Otherwise each epoch streams from the file in
contiguous blocks (``block_rows`` rows, never one scattered row at a time): it visits the
blocks in a shuffled order, pools ``blocks_per_buffer`` of them, shuffles the rows of that pool
and cuts it into batches, so at most ``block_rows * blocks_per_buffer`` images are in memory at
once. Either way the order depends only on the seed and the epoch; the vision_model artifact
records which mode a run used (``shuffle``). Block shuffling feeds the network a few hundred
episodes at a time; row shuffling is the plain SGD the recipe assumes. (Neither calms the
epoch-to-epoch jumps of the validation loss at lr 0.01 on cortical images: those end when the
learning rate drops.)

Split: 20% of the *episodes* (``/labels/episode``) are held out by a seeded permutation, so the
near-duplicate images of one episode never straddle train and test; ``split_by="row"`` (or a file
without episode labels) holds out 20% of the rows instead.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import h5py
import numpy as np

from retinakit.artifacts import info_of, open_artifact, read_rows, require_dataset
from retinakit.errors import ArtifactError, ConfigError


@dataclass(frozen=True)
class CorticalMeta:
    """What a consumer needs to know about a cortical artifact."""

    path: str
    id: str
    transform: str
    n_rows: int
    height: int
    width: int
    image_width: int
    image_height: int
    cortical_scale: float
    parents: list[dict[str, Any]]
    config: dict[str, Any]


def read_cortical_meta(fh: h5py.File) -> CorticalMeta:
    """Validate the layout of an open cortical artifact and describe it."""
    info = info_of(fh)
    images = require_dataset(fh, "cortical")
    targets = require_dataset(fh, "labels/target_uv")
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ArtifactError(
            f"{fh.filename}: /cortical must be uint8 (N, H, W, 3), found {images.dtype} "
            f"{images.shape}"
        )
    if targets.shape != (images.shape[0], 2):
        raise ArtifactError(
            f"{fh.filename}: /labels/target_uv must be ({images.shape[0]}, 2), "
            f"found {targets.shape}"
        )
    transform = str(info.attrs.get("transform", "retina"))
    if transform not in ("retina", "downscale", "crop"):
        raise ArtifactError(
            f"{fh.filename}: attribute 'transform' must be 'retina', 'downscale' or 'crop', "
            f"found {transform!r}"
        )
    n_rows = images.shape[0]
    if "rows_done" in fh.attrs:
        n_rows = min(n_rows, int(fh.attrs["rows_done"]))
    return CorticalMeta(
        path=str(fh.filename),
        id=info.id,
        transform=transform,
        n_rows=n_rows,
        height=int(images.shape[1]),
        width=int(images.shape[2]),
        image_width=int(info.attrs.get("image_width", 0)),
        image_height=int(info.attrs.get("image_height", 0)),
        cortical_scale=float(info.attrs.get("cortical_scale", 0.0)),
        parents=list(info.parents),
        config=dict(info.config),
    )


def split_indices(
    n_rows: int, val_fraction: float, seed: int, episodes: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded (train, test) row indices, each sorted.

    With ``episodes`` (one id per row) whole episodes are held out: a seeded permutation of the
    distinct ids, the first ``round(val_fraction * n_episodes)`` (at least one) go to test.
    """
    if not 0.0 < val_fraction < 1.0:
        raise ConfigError(f"val_fraction must be in (0, 1), found {val_fraction}")
    rng = np.random.default_rng([seed, 0x5B1])
    rows = np.arange(n_rows)
    if episodes is not None and len(np.unique(episodes)) >= 2:
        ids = np.unique(episodes)
        n_val = min(len(ids) - 1, max(1, round(val_fraction * len(ids))))
        held = rng.permutation(ids)[:n_val]
        is_val = np.isin(episodes, held)
    else:
        if n_rows < 2:
            raise ConfigError(
                f"need at least 2 images to split into train and test, found {n_rows}"
            )
        n_val = min(n_rows - 1, max(1, round(val_fraction * n_rows)))
        is_val = np.zeros(n_rows, dtype=bool)
        is_val[rng.permutation(n_rows)[:n_val]] = True
    return rows[~is_val].astype(np.int64), rows[is_val].astype(np.int64)


#: Largest differences a dataset collected again may show and still be "the same data", row by
#: row (:func:`rebuilt_differences`): the mean pixel value (of 255; another CPU's rounding moves
#: a few pixels by a level or two, other frames move it by whole levels) and the target (u, v).
REBUILT_MEAN_TOLERANCE, REBUILT_TARGET_TOLERANCE = 0.5, 1e-4


def rebuilt_differences(before: np.ndarray, now: np.ndarray) -> dict[str, float] | None:
    """How far the rows ``now`` are from ``before`` (two :meth:`CorticalData.row_fingerprint`
    arrays): ``{"max_mean_pixel", "max_target"}`` when they are the same episodes (up to the
    offset a merge adds to a later input's numbers), None when they are not."""
    if before.shape != now.shape or not len(before):
        return None
    if not np.array_equal(before[:, 3] - before[0, 3], now[:, 3] - now[0, 3]):
        return None
    return {"max_mean_pixel": float(np.abs(before[:, 0] - now[:, 0]).max()),
            "max_target": float(np.abs(before[:, 1:3] - now[:, 1:3]).max())}


def same_data_collected_again(differences: dict[str, float] | None) -> bool:
    """Whether :func:`rebuilt_differences` found the same data (within the REBUILT_ tolerances)."""
    return (differences is not None
            and differences["max_mean_pixel"] <= REBUILT_MEAN_TOLERANCE
            and differences["max_target"] <= REBUILT_TARGET_TOLERANCE)


class CorticalData:
    """An open cortical artifact that serves (images, targets) batches of row subsets.

    ``with CorticalData(path, limit=0, cache_max_mb=1024) as data: data.batches(idx, 32, rng)``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        limit: int = 0,
        cache_max_mb: float = 1024,
        block_rows: int = 256,
        blocks_per_buffer: int = 4,
    ) -> None:
        self.path = path
        self.limit = limit
        self.cache_max_mb = cache_max_mb
        self.block_rows = max(1, int(block_rows))
        self.blocks_per_buffer = max(1, int(blocks_per_buffer))
        self._stack = ExitStack()
        self._cache: tuple[np.ndarray, np.ndarray] | None = None

    def __enter__(self) -> CorticalData:
        fh = self._stack.enter_context(open_artifact(self.path, "cortical"))
        self.file = fh
        self.meta = read_cortical_meta(fh)
        self.n_rows = self.meta.n_rows if self.limit <= 0 else min(self.limit, self.meta.n_rows)
        self._images = fh["cortical"]
        self._targets = fh["labels/target_uv"]
        row_bytes = self.meta.height * self.meta.width * 3
        self.cached = self.n_rows * row_bytes <= self.cache_max_mb * (1 << 20)
        if self.cached:
            images = np.empty((self.n_rows, self.meta.height, self.meta.width, 3), np.uint8)
            for first in range(0, self.n_rows, self.block_rows):
                last = min(first + self.block_rows, self.n_rows)
                images[first:last] = read_rows(self._images, first, last)
            targets = np.asarray(read_rows(self._targets, 0, self.n_rows), dtype=np.float32)
            self._cache = (images, targets)
        return self

    def __exit__(self, *exc: object) -> None:
        self._cache = None
        self._stack.close()

    def episodes(self) -> np.ndarray | None:
        """Episode id of each used row, or None when the file has no episode labels."""
        if "labels/episode" not in self.file:
            return None
        return np.asarray(self.file["labels/episode"][: self.n_rows])

    def row_fingerprint(self) -> np.ndarray:
        """(n_rows, 4) float32, one row per used row: its mean pixel value, its target (u, v)
        and its episode (-1 without episode labels). What train-vision compares when it resumes
        on this data collected again on another CPU, whose images may differ by rounding (the
        retina's sums, the renderer) while their episodes and targets are the same."""
        out = np.empty((self.n_rows, 4), np.float32)
        for first in range(0, self.n_rows, self.block_rows):
            last = min(first + self.block_rows, self.n_rows)
            images, targets = self.read(first, last)
            out[first:last, 0] = images.reshape(last - first, -1).mean(axis=1, dtype=np.float64)
            out[first:last, 1:3] = targets
        episodes = self.episodes()
        out[:, 3] = -1 if episodes is None else episodes
        return out

    def read(self, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``first:last`` (contiguous) as (uint8 images, float32 targets)."""
        if self._cache is not None:
            return self._cache[0][first:last], self._cache[1][first:last]
        return (read_rows(self._images, first, last),
                np.asarray(read_rows(self._targets, first, last), dtype=np.float32))

    def batches(
        self,
        indices: np.ndarray,
        batch_size: int,
        rng: np.random.Generator | None = None,
        *,
        min_batch: int = 1,
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Batches of the rows ``indices``, shuffled when ``rng`` is given.

        Cached data is shuffled row by row (every batch draws from the whole split). Streamed
        data is shuffled by blocks of ``block_rows`` contiguous rows, pooled
        ``blocks_per_buffer`` at a time and shuffled within the pool: an approximation that
        keeps reads contiguous, at the cost of batches that come from few episodes for a while
        (see :attr:`shuffle_mode`). Without ``rng`` the rows come in file order (evaluation). A last
        batch smaller than ``min_batch`` is dropped (training uses 2: batch norm needs more
        than one image).
        """
        indices = np.sort(np.asarray(indices, dtype=np.int64))
        if rng is not None and self._cache is not None:
            yield from self._row_shuffled_batches(indices, batch_size, rng, min_batch)
            return
        blocks = np.unique(indices // self.block_rows)
        if rng is not None:
            blocks = rng.permutation(blocks)
        carry_img: list[np.ndarray] = []
        carry_tgt: list[np.ndarray] = []
        carried = 0
        for start in range(0, len(blocks), self.blocks_per_buffer):
            pool_img, pool_tgt = [], []
            for block in blocks[start : start + self.blocks_per_buffer]:
                first = int(block) * self.block_rows
                last = min(first + self.block_rows, self.n_rows)
                lo, hi = np.searchsorted(indices, [first, last])
                rows = indices[lo:hi]
                if len(rows) == 0:
                    continue
                img, tgt = self.read(first, int(rows[-1]) + 1)
                pool_img.append(img[rows - first])
                pool_tgt.append(tgt[rows - first])
            if not pool_img:
                continue
            img = np.concatenate(carry_img + pool_img)
            tgt = np.concatenate(carry_tgt + pool_tgt)
            if rng is not None:
                # shuffle only the new pool: the carried rows were already shuffled
                perm = np.concatenate(
                    [np.arange(carried), carried + rng.permutation(len(img) - carried)]
                )
                img, tgt = img[perm], tgt[perm]
            n_full = len(img) // batch_size * batch_size
            for b in range(0, n_full, batch_size):
                yield img[b : b + batch_size], tgt[b : b + batch_size]
            carry_img, carry_tgt = [img[n_full:]], [tgt[n_full:]]
            carried = len(img) - n_full
        if carried >= max(1, min_batch):
            yield carry_img[0], carry_tgt[0]

    @property
    def shuffle_mode(self) -> str:
        """How :meth:`batches` shuffles training rows: "rows" (cached) or "blocks" (streamed)."""
        return "rows" if self._cache is not None else "blocks"

    def _row_shuffled_batches(
        self, indices: np.ndarray, batch_size: int, rng: np.random.Generator, min_batch: int
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        images, targets = self._cache
        order = rng.permutation(indices)
        for first in range(0, len(order), batch_size):
            rows = order[first : first + batch_size]
            if len(rows) < max(1, min_batch):
                break
            yield images[rows], targets[rows]

    def channel_stats(
        self, indices: np.ndarray, max_rows: int = 2048
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-channel mean and std of raw pixels over up to ``max_rows`` evenly spaced rows."""
        indices = np.sort(np.asarray(indices, dtype=np.int64))
        if len(indices) > max_rows:
            indices = indices[np.linspace(0, len(indices) - 1, max_rows).round().astype(np.int64)]
        total = np.zeros(3)
        total_sq = np.zeros(3)
        count = 0
        for img, _ in self.batches(indices, 256):
            pix = img.reshape(-1, 3).astype(np.float64)
            total += pix.sum(0)
            total_sq += (pix * pix).sum(0)
            count += len(pix)
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean * mean, 0.0))
        return mean.astype(np.float32), std.astype(np.float32)
