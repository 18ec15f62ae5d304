"""Import RetinaVision (Glasgow) node tables and tessellations, safely.

RetinaVision ships Python 2 pickles of numpy arrays (``ret50k_loc.pkl``, ``8k_loc.pkl``: float64
N x 7 ``[x, y, ecc, angle, dist_5, sigma, width]`` sorted by eccentricity; the cortical
``8k_cort_{left,right}loc.pkl``) and MATLAB files (``50k_tessellation.mat``, variable
``sorted``, N x 2 in the unit disk). Pickles can run arbitrary code, so they are read with a
restricted unpickler that admits only what rebuilding a numpy array needs; anything else is
refused with an :class:`~retinakit.errors.ArtifactError`.
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import numpy as np

from retinakit.errors import ArtifactError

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
