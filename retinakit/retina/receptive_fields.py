"""Gaussian receptive fields: from a tessellation to a node table and a sparse sampling matrix.

Rules (docs/design.md, after Ozimek et al.): ``dist_5`` is the mean distance of a node to its 5
nearest neighbours; the tessellation is scaled so that the smallest ``dist_5`` among the ~20
most central nodes is 1 px; ``sigma = 0.5 * dist_5``; kernel width
``max(3, ceil(2.4 * dist_5))``; each Gaussian is normalised to sum 1, and near the image edge
it is renormalised by the weight that falls inside the image (so in-image weights sum to 1).

Kernel placement (shared by the retina and the cortical splats): a kernel of width ``w`` centred
at ``(cx, cy)`` (pixel centres at integer coordinates) covers columns
``u0 .. u0 + w - 1`` with ``u0 = floor(cx - (w - 1) / 2 + 0.5)`` (and the same for rows); the
Gaussian is evaluated at the pixel centres, so sub-pixel node positions are exact.

A node table is ``(N, 5)`` float64: ``[x, y, dist_5, sigma, width]`` in pixels, relative to the
fixation point (x to the right, y down the image rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from retinakit.config import require

#: Column names of a node table.
NODE_COLUMNS = ("x", "y", "dist_5", "sigma", "width")


@dataclass(frozen=True)
class FieldRules:
    """How receptive fields follow from a tessellation (defaults: docs/design.md)."""

    #: Smallest dist_5 (px) among the most central nodes after scaling.
    min_dist5: float = 1.0
    #: How many of the most central nodes define that smallest dist_5.
    central_nodes: int = 20
    #: sigma = sigma_factor * dist_5.
    sigma_factor: float = 0.5
    #: width = max(min_width, ceil(width_factor * dist_5)).
    width_factor: float = 2.4
    #: Smallest kernel width in px.
    min_width: int = 3
    #: If set, scale instead so the lens (twice the largest eccentricity) is this many px wide
    #: (926 reproduces the paper's 50k lens on any tessellation).
    lens_width: float | None = None


def dist5(points: np.ndarray) -> np.ndarray:
    """Mean distance of each point to its 5 nearest neighbours (KD-tree)."""
    d, _ = cKDTree(points).query(points, k=6)
    return d[:, 1:].mean(axis=1)


def node_table(points: np.ndarray, rules: FieldRules = FieldRules()) -> np.ndarray:
    """Node table ``(N, 5)`` [x, y, dist_5, sigma, width] in px from unit-disk ``points`` (N, 2)."""
    points = np.asarray(points, dtype=np.float64)
    require(points.ndim == 2 and points.shape[1] == 2 and len(points) >= 8,
            f"tessellation: expected an (N, 2) array with N >= 8, found {points.shape}")
    d5 = dist5(points)
    ecc = np.hypot(points[:, 0], points[:, 1])
    central = np.argsort(ecc, kind="stable")[: min(rules.central_nodes, len(points))]
    if rules.lens_width is not None:
        require(rules.lens_width > 0, f"lens width must be > 0, found {rules.lens_width}")
        scale = rules.lens_width / (2 * ecc.max())
    else:
        scale = rules.min_dist5 / d5[central].min()
    table = np.empty((len(points), 5), dtype=np.float64)
    table[:, :2] = points * scale
    table[:, 2] = d5 * scale
    return apply_rules(table, rules)


def apply_rules(table: np.ndarray, rules: FieldRules = FieldRules()) -> np.ndarray:
    """Fill sigma and width of a node table from its dist_5 column (in place; returned)."""
    table[:, 3] = rules.sigma_factor * table[:, 2]
    table[:, 4] = np.maximum(rules.min_width, np.ceil(rules.width_factor * table[:, 2] - 1e-9))
    return table


def kernel_origin(centre: np.ndarray, width: np.ndarray) -> np.ndarray:
    """First pixel index covered by kernels of ``width`` centred at ``centre`` (placement rule)."""
    return np.floor(centre - (width - 1) / 2.0 + 0.5).astype(np.int64)


@dataclass
class KernelSet:
    """Gaussian kernels as COO triplets on a pixel grid: ``rows`` (kernel index), ``cols``
    (flat pixel index ``v * grid_width + u``) and ``vals``; ``inside_sum`` is each kernel's
    weight inside the grid after unit normalisation (1 where the kernel lies fully inside)."""

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    inside_sum: np.ndarray


def gaussian_kernels(
    cx: np.ndarray,
    cy: np.ndarray,
    sigma: np.ndarray,
    width: np.ndarray,
    grid: tuple[int, int],
    *,
    renormalise: bool = True,
    dtype=np.float32,
) -> KernelSet:
    """All kernels on a ``grid = (height, width)`` pixel grid, vectorised per kernel width.

    Each kernel is normalised to sum 1 over its full ``width x width`` support; pixels off the
    grid are dropped and, with ``renormalise``, the rest is divided by the weight left inside.
    Entries are ordered by kernel, then by flat pixel index (ready for CSR).
    """
    gh, gw = grid
    n = len(cx)
    width = width.astype(np.int64)
    rows_parts, cols_parts, vals_parts = [], [], []
    inside = np.ones(n, dtype=np.float64)
    order_parts = []
    for w in np.unique(width):
        idx = np.flatnonzero(width == w)
        u0 = kernel_origin(cx[idx], w)
        v0 = kernel_origin(cy[idx], w)
        off = np.arange(w)
        us = u0[:, None] + off[None, :]                      # (k, w) columns
        vs = v0[:, None] + off[None, :]                      # (k, w) rows
        gx = np.exp(-((us - cx[idx, None]) ** 2) / (2 * sigma[idx, None] ** 2))
        gy = np.exp(-((vs - cy[idx, None]) ** 2) / (2 * sigma[idx, None] ** 2))
        g = gy[:, :, None] * gx[:, None, :]                  # separable Gaussian (k, w, w)
        g /= g.sum(axis=(1, 2), keepdims=True)
        ok = ((vs >= 0) & (vs < gh))[:, :, None] & ((us >= 0) & (us < gw))[:, None, :]
        g_in = np.where(ok, g, 0.0)
        s = g_in.sum(axis=(1, 2))
        inside[idx] = s
        if renormalise:
            g_in /= np.where(s > 0, s, 1.0)[:, None, None]
        flat = vs[:, :, None] * gw + us[:, None, :]
        k_ids = np.broadcast_to(idx[:, None, None], g.shape)
        rows_parts.append(k_ids[ok])
        cols_parts.append(flat[ok])
        vals_parts.append(g_in[ok])
        order_parts.append(idx)
    rows = np.concatenate(rows_parts) if rows_parts else np.zeros(0, np.int64)
    cols = np.concatenate(cols_parts) if cols_parts else np.zeros(0, np.int64)
    vals = np.concatenate(vals_parts) if vals_parts else np.zeros(0)
    # Group by kernel (stable keeps the row-major pixel order inside each kernel).
    order = np.argsort(rows, kind="stable")
    return KernelSet(rows[order], cols[order], vals[order].astype(dtype), inside)


def kernels_to_csr(kernels: KernelSet, n_rows: int, n_cols: int) -> sp.csr_matrix:
    """A KernelSet as an (n_rows, n_cols) CSR matrix (kernel index = row)."""
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(np.bincount(kernels.rows, minlength=n_rows), out=indptr[1:])
    index_dtype = np.int32 if max(n_cols, len(kernels.vals)) < 2**31 else np.int64
    return sp.csr_matrix(
        (kernels.vals, kernels.cols.astype(index_dtype), indptr.astype(index_dtype)),
        shape=(n_rows, n_cols),
    )


def lens_box(
    table: np.ndarray, fixation: tuple[float, float], image_size: tuple[int, int]
) -> tuple[int, int, int, int]:
    """Pixel box ``(x0, y0, x1, y1)`` (end-exclusive) covering every kernel, clipped to the
    image."""
    w_img, h_img = image_size
    cx = fixation[0] + table[:, 0]
    cy = fixation[1] + table[:, 1]
    w = table[:, 4]
    u0, v0 = kernel_origin(cx, w), kernel_origin(cy, w)
    x0 = int(max(0, u0.min()))
    y0 = int(max(0, v0.min()))
    x1 = int(min(w_img, (u0 + w).max()))
    y1 = int(min(h_img, (v0 + w).max()))
    if x1 <= x0 or y1 <= y0:  # lens entirely off the image: keep a 1-pixel box
        x0, y0, x1, y1 = 0, 0, 1, 1
    return x0, y0, x1, y1


def sampling_matrix(
    table: np.ndarray, fixation: tuple[float, float], image_size: tuple[int, int]
) -> tuple[sp.csr_matrix, tuple[int, int, int, int], np.ndarray]:
    """The (N, pixels of the lens box) CSR sampling matrix, the box and each kernel's in-image
    weight before renormalisation (1 for kernels fully inside the image)."""
    w_img, h_img = image_size
    box = lens_box(table, fixation, image_size)
    x0, y0, x1, y1 = box
    # Kernel positions relative to the box; off-image pixels are those outside the box's image
    # part, so clip against the full image first, expressed in box coordinates.
    cx = fixation[0] + table[:, 0]
    cy = fixation[1] + table[:, 1]
    k = gaussian_kernels(cx, cy, table[:, 3], table[:, 4], (h_img, w_img))
    # Re-index flat image pixels to flat box pixels (every kept pixel lies inside the box).
    v, u = np.divmod(k.cols, w_img)
    k.cols = (v - y0) * (x1 - x0) + (u - x0)
    mat = kernels_to_csr(k, len(table), (x1 - x0) * (y1 - y0))
    return mat, box, k.inside_sum


def sample_reference(
    image: np.ndarray, table: np.ndarray, fixation: tuple[float, float]
) -> np.ndarray:
    """Per-node reference loop: sample one (H, W, C) image by the node table, one node at a time.

    The way RetinaVision's Python retina samples (a kernel per node, patch x kernel, edge
    renormalisation), written independently of the vectorised path so tests can compare the
    two and ``bench retina`` can measure the speed-up. Returns (N, C) float64.
    """
    image = np.asarray(image, dtype=np.float64)
    if image.ndim == 2:
        image = image[:, :, None]
    h, w = image.shape[:2]
    out = np.zeros((len(table), image.shape[2]), dtype=np.float64)
    for i, (x, y, _d5, sigma, width) in enumerate(table):
        width = int(width)
        cx, cy = fixation[0] + x, fixation[1] + y
        u0 = int(np.floor(cx - (width - 1) / 2.0 + 0.5))
        v0 = int(np.floor(cy - (width - 1) / 2.0 + 0.5))
        us = np.arange(u0, u0 + width)
        vs = np.arange(v0, v0 + width)
        kernel = np.exp(-((us[None, :] - cx) ** 2 + (vs[:, None] - cy) ** 2) / (2 * sigma * sigma))
        kernel /= kernel.sum()
        # Keep the part of the kernel inside the image; renormalise by its weight.
        a, b = max(0, -v0), min(width, h - v0)
        c, d = max(0, -u0), min(width, w - u0)
        if a >= b or c >= d:
            continue
        k = kernel[a:b, c:d]
        patch = image[v0 + a : v0 + b, u0 + c : u0 + d]
        out[i] = (patch * k[:, :, None]).sum(axis=(0, 1)) / k.sum()
    return out
