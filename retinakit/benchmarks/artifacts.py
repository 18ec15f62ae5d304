"""How fast the artifact layer streams images through each lossless compression.

Collecting 100k full-size frames makes compression the writer's hot path: this measures write
and read rates and the compression ratio of ``gzip`` levels and ``lzf`` on camera-like frames
(or on the first frames of a real images artifact), so the default can be chosen by numbers.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from retinakit.artifacts import append_rows, create_rows, iter_rows, open_artifact


@dataclass
class CompressionResult:
    """Throughput of one compression setting."""

    compression: str
    write_images_per_s: float
    read_images_per_s: float
    ratio: float  # raw bytes / stored bytes


def synthetic_frames(n: int, height: int, width: int, seed: int = 0) -> np.ndarray:
    """Camera-like frames: a shaded table and a blue square, noise-free like a renderer's."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    frames = np.empty((n, height, width, 3), np.uint8)
    for i in range(n):
        shade = 120 + 60 * (xx / width) + 20 * (yy / height)
        frame = np.stack([shade, shade * 0.85, shade * 0.6], axis=-1)
        cy, cx = (
            rng.integers(height // 4, 3 * height // 4),
            rng.integers(width // 4, 3 * width // 4),
        )
        half = height // 12
        frame[cy - half : cy + half, cx - half : cx + half] = (20, 40, 200)
        frames[i] = np.clip(frame, 0, 255).astype(np.uint8)
    return frames


def frames_from_artifact(path: Path, n: int) -> np.ndarray:
    """The first ``n`` frames of an images artifact."""
    with open_artifact(path, "images") as fh:
        return fh["images"][:n]


def bench_compression(
    frames: np.ndarray, settings: list[tuple[str, int | None]]
) -> list[CompressionResult]:
    """Write then read ``frames`` once per (compression, level) setting."""
    results = []
    raw = frames.nbytes
    with tempfile.TemporaryDirectory() as tmp:
        for compression, level in settings:
            path = Path(tmp) / f"{compression}{level}.h5"
            with h5py.File(path, "w") as fh:
                dset = create_rows(
                    fh,
                    "images",
                    frames.shape[1:],
                    np.uint8,
                    rows_per_chunk=1,
                    compression=None if compression == "none" else compression,
                    compression_level=level,
                )
                start = time.perf_counter()
                for i in range(0, len(frames), 8):
                    append_rows(dset, frames[i : i + 8])
                fh.flush()
                write_s = time.perf_counter() - start
                stored = dset.id.get_storage_size()
            with h5py.File(path, "r") as fh:
                start = time.perf_counter()
                for _ in iter_rows(fh["images"], 8):
                    pass
                read_s = time.perf_counter() - start
            name = compression if level is None else f"{compression}-{level}"
            results.append(
                CompressionResult(
                    name, len(frames) / write_s, len(frames) / read_s, raw / max(stored, 1)
                )
            )
    return results


DEFAULT_SETTINGS: list[tuple[str, int | None]] = [
    ("none", None),
    ("lzf", None),
    ("gzip", 1),
    ("gzip", 4),
    ("gzip", 9),
]
