"""Retina tessellations: the self-similar neural network (SSNN) of Balasuriya (2006).

A tessellation is an ``(N, 2)`` float array of node positions in the unit disk, sorted by
eccentricity (distance from the centre), like RetinaVision's node tables.

The SSNN starts from N random points in the disk (radius uniform in [0, 1)). Each iteration
makes an input stimulus from a copy of the nodes: dilated by ``exp(U(-1, 1) * ln 8)``,
translated by ``U(0, fov)`` in a random direction, rotated by a random angle, and culled to the
unit disk. Every input is assigned to its nearest node (a KD-tree), and each node moves towards
the mean of the inputs it won (the batch form of the per-input update), with a learning rate
that is 0.1 for the first 25% of iterations and then falls linearly to 0.0005. The result is
self-similar: a dense fovea, node spacing growing with eccentricity (about 7x from the centre
to the rim, as in RetinaVision's 50k tessellation) and a locally regular, hexagon-like packing.

Generating 50k nodes takes a while, so generated tessellations are shipped in
``datasets/tessellations/`` and read with :func:`load_tessellation`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from retinakit.config import require
from retinakit.errors import ArtifactError

#: Where the shipped tessellations live (``datasets/tessellations`` at the project root).
TESSELLATION_DIR = Path(__file__).resolve().parents[2] / "datasets" / "tessellations"

#: Names of the shipped tessellations and their files.
SHIPPED = {"50k": "ssnn_50000_seed0.npy", "8k": "ssnn_8000_seed0.npy"}


@dataclass(frozen=True)
class SSNNConfig:
    """Parameters of the SSNN tessellation generator (defaults: docs/design.md / Balasuriya)."""

    #: Number of nodes.
    nodes: int = 50000
    #: Number of training iterations (~20000 in the reference implementation).
    iterations: int = 20000
    #: Seed of the generator; same seed, same tessellation.
    seed: int = 0
    #: Maximum random translation of the input stimulus (fraction of the disk radius).
    fov: float = 0.1
    #: Learning rate of the first 25% of iterations.
    alpha_start: float = 0.1
    #: Learning rate reached linearly at the last iteration.
    alpha_end: float = 0.0005
    #: Fraction of the iterations at the constant start rate.
    constant_fraction: float = 0.25
    #: Largest dilation factor: dilation = exp(U(-1, 1) * ln(max_dilation)).
    max_dilation: float = 8.0


def learning_rate(iteration: int, config: SSNNConfig) -> float:
    """The SSNN learning rate at ``iteration`` (0-based): constant, then linear to the end value."""
    n = config.iterations
    knee = int(config.constant_fraction * n)
    if iteration < knee or n - 1 <= knee:
        return config.alpha_start
    t = (iteration - knee) / (n - 1 - knee)
    return config.alpha_start + t * (config.alpha_end - config.alpha_start)


def _initial_nodes(rng: np.random.Generator, n: int) -> np.ndarray:
    # Radius uniform in [0, 1) (not sqrt-uniform): density ~ 1/r, the foveated start that the
    # reference implementations use; the SSNN then regularises it locally.
    r = rng.uniform(0.0, 1.0, n)
    t = rng.uniform(0.0, 2 * np.pi, n)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def sort_by_eccentricity(points: np.ndarray) -> np.ndarray:
    """Nodes ordered by distance from the centre (stable, so ties keep their order)."""
    order = np.argsort(np.hypot(points[:, 0], points[:, 1]), kind="stable")
    return points[order]


def ssnn_step(
    nodes: np.ndarray, rng: np.random.Generator, alpha: float, config: SSNNConfig
) -> np.ndarray:
    """One SSNN iteration on ``nodes`` (N, 2), in place; returns ``nodes``."""
    # Random composite transform of a copy of the nodes = the input stimulus.
    dilation = np.exp(rng.uniform(-1.0, 1.0) * np.log(config.max_dilation))
    shift_angle = rng.uniform(0.0, 2 * np.pi)
    shift = rng.uniform(0.0, config.fov) * np.array([np.cos(shift_angle), np.sin(shift_angle)])
    rot = rng.uniform(0.0, 2 * np.pi)
    c, s = np.cos(rot), np.sin(rot)
    rotation = np.array([[c, s], [-s, c]])
    inputs = (nodes * dilation + shift) @ rotation
    inputs = inputs[np.einsum("ij,ij->i", inputs, inputs) <= 1.0]
    if len(inputs) == 0:
        return nodes
    # Each input goes to its nearest node; each node moves towards the mean of what it won.
    tree = cKDTree(nodes, balanced_tree=False, compact_nodes=False)
    _, winner = tree.query(inputs, k=1)
    n = len(nodes)
    counts = np.bincount(winner, minlength=n)
    sx = np.bincount(winner, weights=inputs[:, 0], minlength=n)
    sy = np.bincount(winner, weights=inputs[:, 1], minlength=n)
    won = counts > 0
    mean = np.stack([sx[won], sy[won]], axis=1) / counts[won, None]
    nodes[won] += alpha * (mean - nodes[won])
    return nodes


def generate_ssnn(
    config: SSNNConfig = SSNNConfig(),
    *,
    progress: Callable[[int], None] | None = None,
    show_progress: bool = False,
) -> np.ndarray:
    """Generate an SSNN tessellation: (nodes, 2) float64 in the unit disk, sorted by eccentricity.

    Deterministic for a given config (seed included). ``progress(i)`` is called after each
    iteration; ``show_progress=True`` draws a progress bar on stderr instead.
    """
    require(config.nodes >= 8, f"SSNN: nodes must be >= 8, got {config.nodes}")
    require(config.iterations >= 1, f"SSNN: iterations must be >= 1, got {config.iterations}")
    require(0 < config.fov < 1, f"SSNN: fov must be in (0, 1), got {config.fov}")
    rng = np.random.default_rng(config.seed)
    nodes = _initial_nodes(rng, config.nodes)
    if show_progress and progress is None:
        from retinakit.progress import progress_bar

        with progress_bar(config.iterations, "SSNN", unit="it") as bar:
            for i in range(config.iterations):
                ssnn_step(nodes, rng, learning_rate(i, config), config)
                bar.advance(1)
    else:
        for i in range(config.iterations):
            ssnn_step(nodes, rng, learning_rate(i, config), config)
            if progress is not None:
                progress(i)
    return sort_by_eccentricity(nodes)


def save_tessellation(path: str | os.PathLike, nodes: np.ndarray) -> None:
    """Store a tessellation as a float32 ``.npy`` file (compact, exact enough for pixels)."""
    np.save(Path(path), np.asarray(nodes, dtype=np.float32))


def load_tessellation(name_or_path: str | os.PathLike) -> np.ndarray:
    """A tessellation as (N, 2) float64: ``"50k"`` / ``"8k"`` (shipped) or a ``.npy``/``.npz``/
    ``.mat``/``.pkl`` file (RetinaVision files go through the safe importer).
    """
    key = str(name_or_path)
    if key in SHIPPED:
        path = TESSELLATION_DIR / SHIPPED[key]
        if not path.exists():
            raise ArtifactError(
                f"{path}: shipped tessellation '{key}' is missing (expected the file in "
                f"{TESSELLATION_DIR}; regenerate it with `retinakit retina tessellate`)"
            )
    else:
        path = Path(name_or_path)
        if not path.exists():
            raise ArtifactError(
                f"{path}: no such tessellation (expected {', '.join(SHIPPED)} or a file path)"
            )
    suffix = path.suffix.lower()
    if suffix == ".npy":
        data = np.load(path, allow_pickle=False)
    elif suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            if "nodes" not in z:
                raise ArtifactError(
                    f"{path}: expected an array 'nodes' in the .npz, found {list(z)}"
                )
            data = z["nodes"]
    elif suffix in (".mat", ".pkl"):
        from retinakit.retina.interop import import_retinavision

        table = import_retinavision(path)
        data = table[:, :2]
    else:
        raise ArtifactError(
            f"{path}: unknown tessellation format (expected .npy, .npz, .mat or .pkl)"
        )
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] < 2 or len(data) < 8:
        raise ArtifactError(
            f"{path}: expected an (N, 2) array of node positions, found {data.shape}"
        )
    return data[:, :2].copy()


def shipped_card() -> dict:
    """The card describing how the shipped tessellations were generated (empty if none)."""
    path = TESSELLATION_DIR / "card.json"
    if not path.exists():
        return {}
    return json.loads(path.read_text())
