"""The retina's native CPU path: images straight from uint8 (or float32) frames to samples or
cortical images, one thread, by the C extension ``retinakit.retina._fastretina``.

Every row of the sampling matrix is a receptive field: a Gaussian square clipped to the image,
i.e. a dense ``kh x kw`` rectangle of lens-box pixels. :func:`kernel_plan` turns the CSR rows
(in raster order) into rectangles ``(v0, u0, kh, kw)`` and their row-major weights;
:func:`cortex_plan` takes the cortical matrix's columns (nodes) in the same raster order.
:func:`run` calls the kernels (see ``_fastretina.c``), which read the pixels in place (no
crop, no float copy of the frame, no batch interleave).

The results equal the torch sparse products (:class:`~retinakit.retina.retina.Retina` with
``backend="torch"``) up to float32 rounding: the same weights, the same products, summed in
another order (so a uint8 value near .5 may round to the neighbouring level: stages that write
uint8 in several processes make them take one path, ``Retina.require_path``).

When the extension is missing (not built: no compiler at install, a checkout run without
``python setup.py build_ext --inplace``) :func:`available` is False and the retina runs its
torch path; under ``RETINAKIT_REQUIRE_NATIVE=1`` (CI) a failed compile fails the install.
``RETINAKIT_RETINA_BACKEND=torch`` in the environment turns the native path off; ``=native``
demands it (a Ray worker of a driver that takes it: refused where it cannot run).
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch

try:  # the optional extension (setup.py)
    from retinakit.retina import _fastretina as _native
except ImportError:  # pragma: no cover - depends on the install
    _native = None

#: The environment variable that turns the native path off ("torch") for ``backend="auto"``.
BACKEND_ENV = "RETINAKIT_RETINA_BACKEND"
#: The environment variable ("1") under which a failed compile of the extension fails the
#: install (setup.py) and the native tests fail instead of skipping: set by CI (``.ci/run``).
REQUIRE_ENV = "RETINAKIT_REQUIRE_NATIVE"


def required() -> bool:
    """Whether this environment demands the extension (:data:`REQUIRE_ENV` is "1")."""
    return os.environ.get(REQUIRE_ENV, "") == "1"

#: Most channels the kernels take (more go to the torch path).
MAX_CHANNELS = 64


def available() -> bool:
    """Whether the C extension is importable here."""
    return _native is not None


def isa() -> str | None:
    """Which kernels run here: "avx512", "scalar" (portable C), or None (no extension)."""
    return None if _native is None else str(_native.isa())


def unavailable_reason() -> str:
    """Why the native path is missing, in words ("" when it is there)."""
    if _native is not None:
        return ""
    return ("the C extension retinakit.retina._fastretina is not built (reinstall with a C "
            "compiler: pip install -e ., or python setup.py build_ext --inplace in a checkout)")


def auto_enabled() -> bool:
    """Whether ``backend="auto"`` may pick the native path (extension present, vector kernels
    on this CPU, not turned off by ``RETINAKIT_RETINA_BACKEND=torch``)."""
    return isa() == "avx512" and os.environ.get(BACKEND_ENV, "auto").lower() != "torch"


def demanded() -> bool:
    """Whether ``RETINAKIT_RETINA_BACKEND=native`` demands the native path of
    ``backend="auto"``: where it cannot run, the retina refuses rather than take torch. Set in
    every Ray worker whose driver takes it (:func:`auto_choice`, ``retinakit.backends``)."""
    return os.environ.get(BACKEND_ENV, "auto").lower() == "native"


def auto_choice() -> str:
    """What ``backend="auto"`` takes in this process on the CPU (for 1 or 3 channels and dense
    fields): "native" or "torch"; given to a Ray driver's workers as ``BACKEND_ENV``."""
    return "native" if auto_enabled() else "torch"


@dataclass(frozen=True)
class KernelPlan:
    """Receptive fields as rectangles, in raster order (index ``i``)."""

    v0: np.ndarray       # (n,) int32 first row, lens-box pixels
    u0: np.ndarray       # (n,) int32 first column
    kh: np.ndarray       # (n,) int32 rows (0: the field is off the image)
    kw: np.ndarray       # (n,) int32 columns
    woff: np.ndarray     # (n,) int64 offset of the field's weights
    weights: np.ndarray  # float32, kh * kw per field, row-major
    node_id: np.ndarray  # (n,) int32 node-table index of raster node i


@dataclass(frozen=True)
class CortexPlan:
    """The cortical matrix, CSR by cortical pixel, over a buffer of node values: raster node
    ``i``'s values go to ``slot[i]``; pixel ``p`` (row * Wc + col) is the sum of
    ``w * value[s]`` over ``s, w`` in ``idx[ptr[p]:ptr[p + 1]], w[...]``. Slots follow the
    nodes' cortical positions (row by row), so a run of cortical pixels reads neighbouring
    slots."""

    ptr: np.ndarray      # (P + 1,) int64
    idx: np.ndarray      # int32 slot, ascending in a row
    w: np.ndarray        # float32
    slot: np.ndarray     # (n,) int32 slot of each raster node

    @property
    def pixels(self) -> int:
        return len(self.ptr) - 1


def kernel_plan(
    sampling: sp.csr_matrix, box_width: int, order: np.ndarray, max_fill: float = 2.0
) -> KernelPlan | None:
    """The rectangles of ``sampling`` (N, lens-box pixels, row-major over a box ``box_width``
    wide) with rows taken in ``order``. Pixels of a rectangle that the row lacks get weight 0
    (adding 0 changes no sum). None when the rectangles would hold more than ``max_fill``
    times the non-zeros (rows that are not dense squares: the torch path suits them better)."""
    m = sampling[order].tocsr()
    m.sum_duplicates()  # also sorts the indices
    n = m.shape[0]
    counts = np.diff(m.indptr)
    v, u = np.divmod(m.indices.astype(np.int64), int(box_width))
    v0 = np.zeros(n, np.int64)
    u0 = np.zeros(n, np.int64)
    kh = np.zeros(n, np.int64)
    kw = np.zeros(n, np.int64)
    full = counts > 0
    if full.any():
        starts = m.indptr[:-1][full]
        v0[full] = np.minimum.reduceat(v, starts)
        u0[full] = np.minimum.reduceat(u, starts)
        kh[full] = np.maximum.reduceat(v, starts) - v0[full] + 1
        kw[full] = np.maximum.reduceat(u, starts) - u0[full] + 1
    area = kh * kw
    if area.sum() > max_fill * m.nnz + 1024:
        return None
    woff = np.zeros(n, np.int64)
    np.cumsum(area[:-1], out=woff[1:])
    rows = np.repeat(np.arange(n), counts)
    weights = np.zeros(int(area.sum()), np.float32)
    weights[woff[rows] + (v - v0[rows]) * kw[rows] + (u - u0[rows])] = m.data
    as32 = lambda a: np.ascontiguousarray(a, dtype=np.int32)  # noqa: E731
    return KernelPlan(as32(v0), as32(u0), as32(kh), as32(kw), woff, weights, as32(order))


def cortex_plan(cortex: sp.csr_matrix, order: np.ndarray, nodes: np.ndarray) -> CortexPlan:
    """The cortical matrix (Hc * Wc, N) for node values computed in ``order``; ``nodes``:
    the cortical node table (N, >= 2) ``[col, row, ...]``."""
    col, row = nodes[order, 0], np.floor(nodes[order, 1])
    by_position = np.lexsort((col, row))       # raster index of each slot
    slot = np.empty(len(order), np.int32)
    slot[by_position] = np.arange(len(order), dtype=np.int32)
    m = cortex[:, np.asarray(order)[by_position]].tocsr()
    m.sum_duplicates()  # also sorts the indices
    return CortexPlan(m.indptr.astype(np.int64), m.indices.astype(np.int32),
                      m.data.astype(np.float32), slot)


_local = threading.local()


def _scratch(nbytes: int) -> np.ndarray:
    """A 64-byte aligned buffer of at least ``nbytes``, kept per thread and reused (a fresh
    one each call costs page faults: ~3 MB of node values for four 50k frames)."""
    buf = getattr(_local, "buf", None)
    if buf is None or buf.nbytes - 64 < nbytes:
        buf = np.empty(nbytes + 64, np.uint8)
        _local.buf = buf
    start = -buf.ctypes.data % 64
    return buf[start : start + nbytes]


def _frames(images: torch.Tensor, box: tuple[int, int, int, int]) -> tuple[torch.Tensor, int, int,
                                                                          int]:
    """(tensor to keep alive, address of the lens box's pixel (0, 0) in frame 0, elements
    between frames, elements between rows) of CPU images (B, H, W, C)."""
    x0, y0, x1, y1 = box
    _b, _h, w, c = images.shape
    if images.device.type != "cpu":
        images = images.cpu()
    if images.dtype in (torch.uint8, torch.float32):
        # in place: each frame must be row-major (H, W, C); any stride between frames
        if images.stride()[1:] != (w * c, c, 1):
            images = images.contiguous()
        offset = (y0 * w + x0) * c * images.element_size()
        return images, images.data_ptr() + offset, images.stride(0), w * c
    # other floats: the lens box as float32 (what the torch path multiplies too)
    crop = images[:, y0:y1, x0:x1, :].to(torch.float32).contiguous()
    return crop, crop.data_ptr(), crop.stride(0), (x1 - x0) * c


def run(
    kernels: KernelPlan,
    images: torch.Tensor,
    box: tuple[int, int, int, int],
    cortex: CortexPlan | None = None,
    *,
    simd: bool = True,
) -> torch.Tensor:
    """Samples (B, N, C) in node order, or with ``cortex`` the cortical images
    (B, Hc * Wc, C), float32, of CPU images (B, H, W, C) uint8 or float.
    ``simd=False`` runs the portable C kernels (the tests compare the two)."""
    if _native is None:
        raise RuntimeError(unavailable_reason())
    b, _h, _w, c = images.shape
    if not 1 <= c <= MAX_CHANNELS:
        raise ValueError(f"images: the native path takes 1..{MAX_CHANNELS} channels, found {c}")
    keep, origin, frame_stride, row_stride = _frames(images, box)
    n = len(kernels.kh)
    if cortex is None:
        out = torch.empty((b, n, c), dtype=torch.float32)
        pixels = cptr = cidx = cw = 0
        target = kernels.node_id
        vals, vals_bytes = 0, 0
    else:
        target = cortex.slot
        vals_bytes = len(kernels.kh) * max(16, c) * 4  # the most the kernels take
        vals = _scratch(vals_bytes).ctypes.data
        out = torch.empty((b, cortex.pixels, c), dtype=torch.float32)
        pixels = cortex.pixels
        cptr, cidx, cw = (a.ctypes.data for a in (cortex.ptr, cortex.idx, cortex.w))
    k = kernels
    _native.run(
        n, k.v0.ctypes.data, k.u0.ctypes.data, k.kh.ctypes.data, k.kw.ctypes.data,
        k.woff.ctypes.data, k.weights.ctypes.data, target.ctypes.data, pixels, cptr, cidx, cw,
        origin, b, c, frame_stride, row_stride, int(keep.dtype == torch.float32),
        out.data_ptr(), out.shape[1] * c, bool(simd), vals, vals_bytes,
    )
    del keep
    return out
