"""Import RetinaVision (Glasgow) node tables and tessellations, safely.

RetinaVision ships Python 2 pickles of numpy arrays (``ret50k_loc.pkl``, ``8k_loc.pkl``: float64
N x 7 ``[x, y, ecc, angle, dist_5, sigma, width]`` sorted by eccentricity; the cortical
``8k_cort_{left,right}loc.pkl``) and MATLAB files (``50k_tessellation.mat``, variable
``sorted``, N x 2 in the unit disk). Pickles can run arbitrary code, so they are read with a
restricted unpickler that admits only what rebuilding a numpy array needs; anything else is
refused with an :class:`~retinakit.errors.ArtifactError`.

Kernel centres. RetinaVision's generator (``rf_ozimek``) scales the tessellation to px, writes
each node's eccentricity and angle from that true position, then rounds x, y to the kernel
grid (an integer for odd widths, the nearest half-integer on the node's side for even ones) and
puts the remaining sub-pixel offset into the kernel's coefficients: each Gaussian is centred at
the node's true position, ``ecc * (cos angle, sin angle)``, inside the w x w patch of the
rounded one. :func:`retinavision_centres` gives either form (:data:`CENTRES`);
``retina import`` takes the sub-pixel one by default (:data:`DEFAULT_CENTRES`).
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import numpy as np

from retinakit.errors import ArtifactError

#: Where ``retina import`` centres a RetinaVision table's Gaussians: "subpixel" (at each node's
#: true position, from the table's ecc and angle columns, as RetinaVision's generator and its
#: shipped coefficients do) or "rounded" (at the table's x, y, rounded to the kernel grid).
CENTRES = ("subpixel", "rounded")
#: The default of ``retina import`` and :meth:`Retina.build` for RetinaVision tables.
DEFAULT_CENTRES = "subpixel"

#: The only globals a pickled numpy array may reference.
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    # Python 3 protocol-2 pickles encode the array's raw bytes with it (a pure function).
    ("_codecs", "encode"),
}


class _ArrayUnpickler(pickle.Unpickler):
    """An Unpickler that resolves only numpy-array reconstruction globals."""

    def __init__(self, file, path: Path) -> None:
        super().__init__(file, encoding="latin1")
        self._path = path

    def find_class(self, module: str, name: str):  # noqa: D401 - pickle API
        if (module, name) in _ALLOWED:
            return super().find_class(module, name)
        raise ArtifactError(
            f"{self._path}: refused to unpickle '{module}.{name}' (expected a pickle holding only "
            "numpy arrays)"
        )

    def persistent_load(self, pid):  # pragma: no cover - numpy pickles never use it
        raise ArtifactError(
            f"{self._path}: refused a persistent id in the pickle (expected numpy arrays)"
        )


def load_array_pickle(path: str | os.PathLike) -> np.ndarray:
    """Read a pickle that holds one numpy array, admitting nothing else."""
    path = Path(path)
    if not path.exists():
        raise ArtifactError(f"{path}: no such file (expected a RetinaVision .pkl)")
    data = path.read_bytes()
    try:
        obj = _ArrayUnpickler(io.BytesIO(data), path).load()
    except ArtifactError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoding failure is a damaged file
        raise ArtifactError(
            f"{path}: not a readable pickle of numpy arrays ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(obj, np.ndarray):
        raise ArtifactError(
            f"{path}: expected a numpy array in the pickle, found {type(obj).__name__}"
        )
    if obj.dtype == object:
        raise ArtifactError(f"{path}: expected a numeric array in the pickle, found dtype object")
    return obj


def import_retinavision(path: str | os.PathLike) -> np.ndarray:
    """A RetinaVision file as a float64 array.

    ``.pkl`` node tables give (N, 7) ``[x, y, ecc, angle, dist_5, sigma, width]`` (px);
    ``.mat`` tessellations give (N, 2) unit-disk points (variable ``sorted``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pkl":
        arr = load_array_pickle(path)
        if arr.ndim != 2 or arr.shape[1] != 7:
            raise ArtifactError(
                f"{path}: expected a RetinaVision node table of shape (N, 7), found {arr.shape}"
            )
        return np.asarray(arr, dtype=np.float64)
    if suffix == ".mat":
        import scipy.io

        if not path.exists():
            raise ArtifactError(f"{path}: no such file (expected a RetinaVision .mat)")
        try:
            mat = scipy.io.loadmat(path)
        except Exception as exc:  # noqa: BLE001
            raise ArtifactError(f"{path}: not a readable MATLAB file ({exc})") from None
        if "sorted" not in mat:
            names = sorted(k for k in mat if not k.startswith("__"))
            raise ArtifactError(f"{path}: expected a variable 'sorted' in the .mat, found {names}")
        arr = np.asarray(mat["sorted"], dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ArtifactError(f"{path}: expected 'sorted' of shape (N, 2), found {arr.shape}")
        return arr
    raise ArtifactError(f"{path}: unknown RetinaVision file type (expected .pkl or .mat)")


def check_centres(centres: str) -> str:
    """``centres`` if it is one of :data:`CENTRES`, else a one-line ConfigError."""
    from retinakit.config import require

    require(centres in CENTRES,
            f"--centres: expected one of {', '.join(CENTRES)}, found {centres!r}")
    return centres


def round_to_kernel_grid(v: np.ndarray, width: np.ndarray) -> np.ndarray:
    """RetinaVision's rounding of node coordinates ``v`` (px) to the grid of kernels of
    ``width`` (its ``xy_sumitha``): the nearest integer for odd widths; for even widths the
    half-integer between the nearest integer and ``v``. The kernel's w x w patch is centred
    there; ``v`` lies within half a pixel of it."""
    v = np.asarray(v, dtype=np.float64)
    r = np.sign(v) * np.floor(np.abs(v) + 0.5)  # its (Python 2) round: halves away from zero
    odd = np.asarray(width).astype(np.int64) % 2 == 1
    return np.where(odd, r, r + np.sign(v - r) * 0.5)


def retinavision_centres(table: np.ndarray, centres: str = DEFAULT_CENTRES, *,
                         where: str = "node table") -> np.ndarray:
    """Kernel centres (N, 2) ``[x, y]`` px of a RetinaVision (N, 7) node table.

    "rounded": the table's x, y columns as they are. "subpixel": the true positions
    ``ecc * (cos angle, sin angle)``, each checked to lie inside the w x w patch of its rounded
    centre (the patch RetinaVision cuts for that node); a table whose ecc/angle columns do not
    give such positions (e.g. zeros) is refused in one line naming ``--centres rounded``."""
    from retinakit.retina.receptive_fields import kernel_origin

    check_centres(centres)
    table = np.asarray(table, dtype=np.float64)
    rounded = table[:, :2].copy()
    if centres == "rounded":
        return rounded
    ecc, angle, width = table[:, 2], table[:, 3], table[:, 6]
    true = np.c_[ecc * np.cos(angle), ecc * np.sin(angle)]
    off = np.abs(true - rounded).max(axis=1)
    bad = np.flatnonzero(~(off <= 0.5 + 1e-6))
    if len(bad):
        i = int(bad[0])
        raise ArtifactError(
            f"{where}: its ecc/angle columns do not give sub-pixel centres within half a pixel "
            f"of x, y ({len(bad)} nodes, e.g. node {i}: ({true[i, 0]:.3f}, {true[i, 1]:.3f}) vs "
            f"({rounded[i, 0]:g}, {rounded[i, 1]:g})); import it with --centres rounded")
    # A true position exactly half a pixel off its rounded centre would start its patch on the
    # other side (our placement rounds .5 up): keep it inside RetinaVision's patch, 1e-9 px in.
    for k in range(2):
        other = kernel_origin(true[:, k], width) != kernel_origin(rounded[:, k], width)
        true[other, k] -= np.sign(true[other, k] - rounded[other, k]) * 1e-9
    return true
