"""The cortical image: retinal samples splatted into a 2-D "cortex" (Ozimek et al.).

Nodes are split into hemifields by ``x < 0``. Each hemifield is mapped to polar cortical
coordinates around a centre shifted away from the vertical meridian by ``alpha`` px (so the
fovea is not a singularity):

- left:  ``theta = atan2(y, x - alpha) - sign(.) * pi``, ``r = |(x - alpha, y)|``
- right: ``theta = atan2(y, x + alpha)``,               ``r = |(x + alpha, y)|``

``theta`` is scaled by ``yd / xd`` (mean pairwise spread of r over that of theta) so the two
axes have balanced spreads; the cortical dist_5 of every node is measured in that space and the
map is scaled so the median is 1.55 cortical px (times ``scale``: 0.7 renders
the paper's 30 % downscaled cortex directly). Every node becomes a Gaussian splat
(``sigma = sigma_factor * dist_5``, width ``max(3, ceil(width_factor * dist_5))``), the splats
are divided by the normalisation image (their sum), and the halves are joined side by side:
the left hemifield on the left with eccentricity growing leftwards, the right one on the right,
the two foveas meeting in the middle, rows following the image's y axis in both halves.

The whole map is one sparse ``(Hc * Wc, N)`` matrix whose rows sum to 1 where covered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from retinakit.config import require, round_up
from retinakit.errors import ConfigError
from retinakit.retina.receptive_fields import gaussian_kernels


@dataclass(frozen=True)
class CorticalRules:
    """Parameters of the cortical mapping (defaults: docs/design.md / Ozimek's RetinaVision)."""

    #: Shift of each hemifield's polar centre away from the vertical meridian, in px.
    alpha: float = 15.0
    #: Size factor of the rendered cortical image (0.7 = the paper's 30 % downscale).
    scale: float = 1.0
    #: Splat sigma = sigma_factor * cortical dist_5.
    sigma_factor: float = 1.0
    #: Splat width = max(min_width, ceil(width_factor * cortical dist_5)).
    width_factor: float = 4.0
    #: Smallest splat width in cortical px.
    min_width: int = 3
    #: Median cortical dist_5 in cortical px (before ``scale``). RetinaVision scales the mean of
    #: the 5 tightest nodes to 1 px; that statistic breaks on its own half-pixel-rounded node
    #: tables, so the (robust) median is used, set to reproduce the same map: 1.55 gives 479 x 252
    #: px for 50k nodes (the paper: ~468 x 246).
    target_dist5: float = 1.55


@dataclass
class CorticalMap:
    """Where every node lands in the cortical image and the splat matrix that renders it.

    ``nodes``: (N, 5) float64 ``[col, row, dist_5, sigma, width]`` in cortical px;
    ``hemifield``: (N,) int8, 0 left and 1 right; ``shape``: (Hc, Wc);
    ``matrix``: (Hc * Wc, N) CSR float32, rows divided by the normalisation image;
    ``coverage``: (Hc, Wc) bool, pixels that any splat reaches.
    """

    nodes: np.ndarray
    hemifield: np.ndarray
    shape: tuple[int, int]
    matrix: sp.csr_matrix
    coverage: np.ndarray


def _mean_abs_pairwise(v: np.ndarray) -> float:
    """mean_{i,j} |v_i - v_j| over all n^2 pairs (as cdist's mean), in O(n log n)."""
    v = np.sort(v)
    n = len(v)
    if n < 2:
        return 0.0
    k = np.arange(n)
    return float(2.0 * np.dot(v, 2 * k - (n - 1)) / (n * n))


def polar_coordinates(x: np.ndarray, y: np.ndarray, alpha: float) -> tuple[np.ndarray, ...]:
    """(theta, r, is_right) of each node in the shifted hemifield polar mapping."""
    right = x >= 0
    theta = np.empty_like(x)
    r = np.empty_like(x)
    xl, yl = x[~right] - alpha, y[~right]
    tl = np.arctan2(yl, xl)
    theta[~right] = tl - np.sign(tl) * np.pi
    r[~right] = np.hypot(xl, yl)
    xr, yr = x[right] + alpha, y[right]
    theta[right] = np.arctan2(yr, xr)
    r[right] = np.hypot(xr, yr)
    return theta, r, right


#: Fewest cortical pixels the nodes of a hemifield may span along each axis (rows, columns).
MIN_CORTICAL_SPAN = 2.0


def cortical_map(
    x: np.ndarray, y: np.ndarray, rules: CorticalRules = CorticalRules(),
    active: np.ndarray | None = None,
) -> CorticalMap:
    """Build the cortical map of nodes at retinal positions ``x``, ``y`` (px from the fixation);
    only ``active`` nodes (those that see the image) are rendered."""
    require(rules.scale > 0, f"cortical scale must be > 0, found {rules.scale}")
    require(rules.alpha >= 0, f"cortical alpha must be >= 0, found {rules.alpha}")
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    theta, r, right = polar_coordinates(x, y, rules.alpha)
    left = ~right
    require(left.sum() >= 6 and right.sum() >= 6,
            f"cortical map: each hemifield needs >= 6 nodes, found {left.sum()} left and "
            f"{right.sum()} right")

    # Balance the spreads of theta and r (mean pairwise distance along each axis).
    xd = (_mean_abs_pairwise(theta[left]) + _mean_abs_pairwise(theta[right])) / 2
    yd = (_mean_abs_pairwise(r[left]) + _mean_abs_pairwise(r[right])) / 2
    theta = theta * (yd / xd)

    # Cortical dist_5 within each hemifield; scale so its median is target_dist5.
    d5 = np.empty_like(x)
    for half in (left, right):
        pts = np.stack([theta[half], r[half]], axis=1)
        d, _ = cKDTree(pts).query(pts, k=6)
        d5[half] = d[:, 1:].mean(axis=1)
    k = rules.target_dist5 / np.median(d5) * rules.scale
    theta, r, d5 = theta * k, r * k, d5 * k
    sigma = rules.sigma_factor * d5
    width = np.maximum(rules.min_width, np.ceil(rules.width_factor * d5 - 1e-9))

    # Layout: rows follow image y in both halves (left theta runs the other way round).
    margin = float(np.ceil(width.max() / 2.0) + 1)
    t = np.where(right, theta, -theta)
    row = t - t.min() + margin
    col = np.empty_like(x)
    rl, rr = r[left], r[right]
    col[left] = (rl.max() - rl) + margin
    width_left = int(np.ceil(rl.max() - rl.min() + 2 * margin))
    col[right] = width_left + (rr - rr.min()) + margin
    width_right = int(np.ceil(rr.max() - rr.min() + 2 * margin))
    # a scale that squeezes the nodes into a pixel or two leaves a cortex of margins only
    # (kernels that underflow give NaN weights): refuse it with the smallest that works
    spans = (float(np.ptp(t)), float(min(np.ptp(rl), np.ptp(rr))))
    if min(spans) < MIN_CORTICAL_SPAN:
        smallest = rules.scale * MIN_CORTICAL_SPAN / min(spans)
        raise ConfigError(
            f"--scale {rules.scale:g}: the retina's nodes span {spans[0]:.2g} x {spans[1]:.2g} "
            f"cortical px per hemifield (at least {MIN_CORTICAL_SPAN:g} px each way: --scale "
            f"{round_up(smallest)} or more)")
    shape = (int(np.ceil(row.max() + margin)), width_left + width_right)

    nodes = np.stack([col, row, d5, sigma, width], axis=1)
    matrix, coverage = matrix_from_nodes(nodes, shape, active)
    return CorticalMap(nodes, right.astype(np.int8), shape, matrix, coverage)


def matrix_from_nodes(
    nodes: np.ndarray, shape: tuple[int, int], active: np.ndarray | None = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """The splat matrix and coverage from cortical node positions and the image shape.

    Only ``active`` nodes (default all) are splatted and normalised over, so a retina whose
    lens overhangs the image (nodes that see nothing) still gives a constant cortical image
    for a constant input wherever the cortex is covered.
    """
    n = len(nodes)
    idx = np.arange(n) if active is None else np.flatnonzero(active)
    col, row, _d5, sigma, width = nodes[idx].T
    kernels = gaussian_kernels(col, row, sigma, width, shape, renormalise=False, dtype=np.float64)
    norm = np.bincount(kernels.cols, weights=kernels.vals, minlength=shape[0] * shape[1])
    vals = (kernels.vals / norm[kernels.cols]).astype(np.float32)
    matrix = sp.csr_matrix((vals, (kernels.cols, idx[kernels.rows])),
                           shape=(shape[0] * shape[1], n))
    matrix.sort_indices()
    return matrix, (norm > 0).reshape(shape)
