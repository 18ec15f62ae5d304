"""The software retina: sampling, backprojection and the cortical image as sparse products.

:class:`Retina` holds a node table (receptive fields in px around a fixation point), the sparse
``(N, pixels)`` sampling matrix over the lens's bounding box in the image, and the cortical map
(a sparse ``(Hc * Wc, N)`` splat matrix). Every transform is one or two sparse x dense products
run by torch, with the batch and the channels as the dense columns (``(pixels, B * C)``), on
the CPU or on CUDA (``backend="torch"``). On the CPU, :meth:`Retina.sample` and
:meth:`Retina.to_cortical` run by default the native path (``retinakit/retina/fast.py``, a C
extension built at install): each receptive field is a dense square of the image, read in place
from the uint8 frame, and the cortical product is fused behind it; the same values within
float32 rounding, 2-3x faster on one thread (``retinakit bench retina`` times both). Where the
extension is missing they run the torch path. The two paths sum in other orders: a uint8 value
near .5 may land on the neighbouring level (about 1 in 10^5), so a stage writing uint8 cortical
images in several processes makes them all take one path and records it (:data:`PATHS`,
:meth:`Retina.path`, :meth:`Retina.require_path`; ``retina_path`` in a cortical artifact).

The ``retina`` artifact (``Retina.save`` / ``Retina.load``, schema 1) holds:

- ``/nodes`` float64 (N, 5) ``[x, y, dist_5, sigma, width]`` (px, relative to the fixation)
- ``/sampling/{indptr,indices,data}`` the CSR sampling matrix over the lens box
- ``/cortical/nodes`` float64 (N, 5) ``[col, row, dist_5, sigma, width]`` and
  ``/cortical/hemifield`` int8 (N,), from which the splat matrix is rebuilt exactly
- root attributes ``image_width``, ``image_height``, ``fixation_x``, ``fixation_y``,
  ``lens_box`` (JSON [x0, y0, x1, y1], end-exclusive), ``nodes``, ``cortical_height``,
  ``cortical_width``,
  ``cortical_scale``, ``source`` (and ``centres`` for an import, see
  ``RetinaConfig.centres``); the config holds every build parameter.
"""

from __future__ import annotations

import json
import os
import threading
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
import scipy.sparse as sp
import torch

from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    open_artifact,
    read_info,
    require_dataset,
)
from retinakit.config import config_from_dict, require
from retinakit.errors import ArtifactError, ConfigError
from retinakit.integrity import read_verified
from retinakit.retina import fast
from retinakit.retina.cortical import CorticalMap, CorticalRules, cortical_map, matrix_from_nodes
from retinakit.retina.receptive_fields import FieldRules, node_table, sampling_matrix


@dataclass(frozen=True)
class RetinaConfig:
    """Every parameter of a built retina (stored in the artifact's config)."""

    #: Image width in px the retina samples.
    image_width: int = 1280
    #: Image height in px.
    image_height: int = 800
    #: Fixation point (column, row) in px; None = the geometric image centre ((W - 1) / 2,
    #: (H - 1) / 2) (``retina build``; ``retina import`` gives RetinaVision's (W // 2, H // 2)).
    fixation_x: float | None = None
    fixation_y: float | None = None
    #: Where the nodes came from: a shipped name, a file, "array" or "retinavision:<file>".
    source: str = "array"
    #: Seed of the tessellation when known (else None).
    seed: int | None = None
    #: Where an imported RetinaVision retina centres its Gaussians (``retina import
    #: --centres``): "subpixel" (each node's true position) or "rounded" (its table's x, y,
    #: rounded to the kernel grid); None for retinas built from a tessellation (exact
    #: positions) and for imports made before the option (they were "rounded").
    centres: str | None = None
    #: Receptive-field rules (ignored for imported node tables, which carry sigma and width).
    min_dist5: float = 1.0
    central_nodes: int = 20
    sigma_factor: float = 0.5
    width_factor: float = 2.4
    min_width: int = 3
    #: Lens width in px replacing the min_dist5 scaling when set (see FieldRules.lens_width).
    lens_width: float | None = None
    #: Cortical map parameters (see :class:`~retinakit.retina.cortical.CorticalRules`).
    alpha: float = 15.0
    cortical_scale: float = 1.0
    cortical_sigma_factor: float = 1.0
    cortical_width_factor: float = 4.0
    cortical_min_width: int = 3

    @property
    def field_rules(self) -> FieldRules:
        return FieldRules(self.min_dist5, self.central_nodes, self.sigma_factor,
                          self.width_factor, self.min_width, self.lens_width)

    @property
    def cortical_rules(self) -> CorticalRules:
        return CorticalRules(self.alpha, self.cortical_scale, self.cortical_sigma_factor,
                             self.cortical_width_factor, self.cortical_min_width)


def _torch_csr(mat: sp.csr_matrix, device: torch.device) -> torch.Tensor:
    # int32 indices when they fit: less memory traffic, ~20% faster CSR @ dense on the CPU.
    itype = np.int32 if max(mat.nnz, max(mat.shape)) < 2**31 else np.int64
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR is in beta" noise
        return torch.sparse_csr_tensor(
            torch.from_numpy(mat.indptr.astype(itype)),
            torch.from_numpy(mat.indices.astype(itype)),
            torch.from_numpy(mat.data.astype(np.float32)),
            size=mat.shape,
            device=device,
        )


#: Seed of the probe frame of :meth:`Retina.probe_response`.
PROBE_SEED = 20260417
#: Largest difference (grey levels of 0..255) between two probe responses of retinas that
#: compute the same images: far above float32 rounding (~1e-5 at 255), far below one level.
PROBE_TOLERANCE = 1e-3


def rebuild_retina(config: RetinaConfig) -> Retina | None:
    """The retina of ``config`` built again from its recipe (a shipped tessellation and the
    rules of the config), or None when it did not come from a shipped tessellation. Callers
    check :meth:`Retina.computes_same` before trusting it (a library change could move it)."""
    source = config.source
    if not source.startswith("shipped:"):
        return None
    from retinakit.retina.tessellation import SHIPPED, TESSELLATION_DIR

    name = source.split(":", 1)[1]
    if not (TESSELLATION_DIR / SHIPPED.get(name, "-")).exists():
        return None
    return Retina.build(name, (config.image_width, config.image_height),
                        (config.fixation_x, config.fixation_y), rules=config.field_rules,
                        cortical=config.cortical_rules, source=source, seed=config.seed)


def centre_fixation(image_size: tuple[int, int]) -> tuple[float, float]:
    """The geometric centre ((W - 1) / 2, (H - 1) / 2) of a (W, H) image, in px (pixel centres
    at integers): where :meth:`Retina.build` and ``retina build`` fixate by default."""
    w, h = image_size
    return ((w - 1) / 2.0, (h - 1) / 2.0)


def retinavision_fixation(image_size: tuple[int, int]) -> tuple[float, float]:
    """RetinaVision's fixation convention: the integer pixel (W // 2, H // 2) (its
    ``Retina.sample`` takes ``(int(H / 2), int(W / 2))``): (640, 400) for 1280 x 800, half a
    pixel right of and below the geometric centre. Where ``retina import`` fixates by default."""
    w, h = image_size
    return (float(w // 2), float(h // 2))


def fixation_rule(fixation: tuple[float, float], image_size: tuple[int, int]) -> str:
    """Which convention a fixation follows, in words (shown by ``retina show`` and
    ``inspect``)."""
    fixation = (float(fixation[0]), float(fixation[1]))
    centre = fixation == centre_fixation(image_size)
    integer = fixation == retinavision_fixation(image_size)
    if centre and integer:
        return "the image centre (odd size: geometric and RetinaVision's W // 2, H // 2 agree)"
    if centre:
        return "the geometric centre ((W - 1) / 2, (H - 1) / 2)"
    if integer:
        return "RetinaVision's integer centre (W // 2, H // 2)"
    return "given (--fixation-x, --fixation-y)"


_FLOAT_DTYPES = (np.float32, np.float64, np.float16)

#: Channels per cv2.merge call: OpenCV 5 allows at most 128 channels per array (OpenCV 4: 512).
_MERGE_MAX_CHANNELS = 128

#: ``backend=`` of the image transforms: "auto" (native on the CPU where built, else torch),
#: "native" (the C kernels; ConfigError where they cannot run) or "torch" (sparse products).
BACKENDS = ("auto", "native", "torch")

#: What :meth:`Retina.path` names: the C extension's AVX-512 kernels ("native"), its portable C
#: kernels ("native-scalar": no AVX-512 on the CPU, or a channel count without vector kernels)
#: and the torch sparse products ("torch"). Each path computes the same bits wherever it runs
#: (torch's: on any thread count); two paths sum in other orders, so their float32 values differ
#: by rounding and a uint8 value near .5 can land on the neighbouring level (about 1 value in
#: 10^5 of noise images). A stage that writes uint8 cortical images in several processes makes
#: them all take one path (:meth:`Retina.require_path`) and records it (``retina_path``).
PATHS = ("native", "native-scalar", "torch")


def path_backend(path: str) -> str:
    """The ``backend=`` that runs ``path`` (one of :data:`PATHS`)."""
    if path not in PATHS:
        raise ConfigError(f"retina path: expected one of {', '.join(PATHS)}, found {path!r}")
    return "torch" if path == "torch" else "native"


class Retina:
    """A software retina for one image size and fixation.

    Build with :meth:`Retina.build` or read with :meth:`Retina.load`. All transforms accept
    numpy arrays or torch tensors, batched ``(B, H, W, C)`` or single ``(H, W, C)`` images of
    dtype uint8 or float, and return the same kind (numpy float32, or a torch tensor on the
    retina's device). ``backend=`` of :meth:`sample` and :meth:`to_cortical`: see
    :data:`BACKENDS` (the paths agree within float32 rounding).
    """

    def __init__(
        self,
        table: np.ndarray,
        config: RetinaConfig,
        sampling: sp.csr_matrix,
        box: tuple[int, int, int, int],
        cortex: CorticalMap,
    ) -> None:
        self.table = table
        self.config = config
        self.sampling_matrix = sampling
        self.box = tuple(int(b) for b in box)
        self.cortex = cortex
        self.device = torch.device("cpu")
        self._cache: dict[tuple[str, str], torch.Tensor] = {}
        self._local = threading.local()
        self._native: dict[str, Any] = {}  # fast.KernelPlan / CortexPlan, built on first use

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (sent to worker processes, the Ray object store) as its defining data; the
        per-device matrix caches are rebuilt where it is used."""
        state = dict(self.__dict__)
        state.pop("_cache", None)
        state.pop("_local", None)
        state["device"] = str(self.device)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.device = torch.device(state["device"])
        self._cache = {}
        self._local = threading.local()

    # ---------------------------------------------------------------- construction

    @classmethod
    def build(
        cls,
        tessellation: Any,
        image_size: tuple[int, int] = (1280, 800),
        fixation: tuple[float, float] | None = None,
        *,
        rules: FieldRules = FieldRules(),
        cortical: CorticalRules = CorticalRules(),
        source: str | None = None,
        seed: int | None = None,
        centres: str | None = None,
    ) -> Retina:
        """Build a retina from a tessellation for images of ``image_size = (W, H)``.

        ``tessellation``: a shipped name (``"50k"``, ``"8k"``), a file (``.npy``/``.npz``/
        RetinaVision ``.pkl``/``.mat``), an (N, 2) array of unit-disk points (scaled by the
        receptive-field ``rules``), or a node table: (N, 5) ``[x, y, dist_5, sigma, width]`` or
        RetinaVision's (N, 7) ``[x, y, ecc, angle, dist_5, sigma, width]`` in px, used as is.
        ``fixation``: (column, row) in px, default the geometric image centre
        (:func:`centre_fixation`; RetinaVision's own sampling fixates at
        :func:`retinavision_fixation`, as ``retina import`` does).
        ``centres`` (:data:`~retinakit.retina.interop.CENTRES`, recorded in the config): for an
        (N, 7) table, "subpixel" (the default) centres each Gaussian at the node's true
        position (its ecc and angle columns, as RetinaVision's generator does) and "rounded"
        at the table's x, y; for (N, 2) points, "rounded" rounds the scaled positions to the
        kernel grid as RetinaVision's tables are (None or "subpixel": exact positions).
        """
        from retinakit.retina.interop import (
            DEFAULT_CENTRES,
            check_centres,
            retinavision_centres,
            round_to_kernel_grid,
        )
        from retinakit.retina.tessellation import load_tessellation

        if isinstance(tessellation, (str, os.PathLike)):
            name = str(tessellation)
            path = Path(name)
            if path.suffix.lower() == ".pkl":
                from retinakit.retina.interop import import_retinavision

                tessellation = import_retinavision(path)
                source = source or f"retinavision:{path.name}"
            else:
                tessellation = load_tessellation(name)
                source = source or name
        arr = np.asarray(tessellation, dtype=np.float64)
        require(arr.ndim == 2 and arr.shape[1] in (2, 5, 7) and len(arr) >= 8,
                "tessellation: expected (N, 2) points, an (N, 5) node table or an (N, 7) "
                f"RetinaVision table with N >= 8, found shape {arr.shape}")
        if centres is not None:
            check_centres(centres)
        if arr.shape[1] == 2:
            table = node_table(arr, rules)
            if centres == "rounded":
                table[:, :2] = round_to_kernel_grid(table[:, :2], table[:, 4:5])
        elif arr.shape[1] == 7:
            centres = centres or DEFAULT_CENTRES
            table = arr[:, [0, 1, 4, 5, 6]].copy()
            table[:, :2] = retinavision_centres(arr, centres, where=source or "node table")
        else:
            require(centres is None, "centres: only for RetinaVision (N, 7) tables and (N, 2) "
                    f"points, found an (N, 5) node table and centres={centres!r}")
            table = arr.copy()
        require(bool(np.all(table[:, 3] > 0)) and bool(np.all(table[:, 4] >= 1)),
                "node table: sigma must be > 0 and width >= 1 for every node")
        w, h = (int(v) for v in image_size)
        require(w >= 1 and h >= 1, f"image size must be positive, found {w}x{h}")
        if fixation is None:
            fixation = centre_fixation((w, h))
        config = RetinaConfig(
            image_width=w, image_height=h,
            fixation_x=float(fixation[0]), fixation_y=float(fixation[1]),
            source=source or "array", seed=seed, centres=centres,
            min_dist5=rules.min_dist5, central_nodes=rules.central_nodes,
            sigma_factor=rules.sigma_factor, width_factor=rules.width_factor,
            min_width=rules.min_width, lens_width=rules.lens_width,
            alpha=cortical.alpha, cortical_scale=cortical.scale,
            cortical_sigma_factor=cortical.sigma_factor,
            cortical_width_factor=cortical.width_factor, cortical_min_width=cortical.min_width,
        )
        sampling, box, _ = sampling_matrix(table, (config.fixation_x, config.fixation_y), (w, h))
        cortex = cortical_map(table[:, 0], table[:, 1], cortical, np.diff(sampling.indptr) > 0)
        return cls(table, config, sampling, box, cortex)

    def with_cortical_scale(self, scale: float) -> Retina:
        """The same retina rendering its cortical image at another ``scale`` (rebuilt directly,
        not resized). Shares the sampling matrix."""
        if scale == self.config.cortical_scale:
            return self
        config = RetinaConfig(**{**asdict(self.config), "cortical_scale": float(scale)})
        cortex = cortical_map(self.table[:, 0], self.table[:, 1], config.cortical_rules,
                              self.visible)
        other = Retina(self.table, config, self.sampling_matrix, self.box, cortex)
        if "kernels" in self._native:  # same sampling matrix, same raster order
            other._order = self._raster_order()
            other._native["kernels"] = self._native["kernels"]
        return other.to(self.device)

    def to(self, device: str | torch.device) -> Retina:
        """Run the transforms on ``device`` ("cpu", "cuda"); returns self."""
        device = torch.device(device)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ConfigError("device 'cuda' requested but CUDA is not available here")
        self.device = device
        return self

    # ---------------------------------------------------------------- properties

    @property
    def n_nodes(self) -> int:
        """Number of receptive fields."""
        return len(self.table)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in px of the images this retina samples."""
        return (self.config.image_width, self.config.image_height)

    @property
    def fixation(self) -> tuple[float, float]:
        """(column, row) of the fixation point in px."""
        return (float(self.config.fixation_x), float(self.config.fixation_y))

    @property
    def fixation_text(self) -> str:
        """Where the fixation is and by which convention, e.g. "(640, 400): RetinaVision's
        integer centre (W // 2, H // 2)"."""
        fx, fy = self.fixation
        return f"({fx:g}, {fy:g}): {fixation_rule(self.fixation, self.image_size)}"

    @property
    def cortical_shape(self) -> tuple[int, int]:
        """(Hc, Wc) of the cortical image."""
        return self.cortex.shape

    @property
    def visible(self) -> np.ndarray:
        """(N,) bool: nodes whose receptive field overlaps the image. The others (a lens larger
        than the image overhangs it) have empty kernels and sample 0."""
        return np.diff(self.sampling_matrix.indptr) > 0

    @property
    def nnz(self) -> int:
        """Number of receptive-field weights (non-zeros of the sampling matrix)."""
        return int(self.sampling_matrix.nnz)

    def __repr__(self) -> str:
        w, h = self.image_size
        hc, wc = self.cortical_shape
        return (f"Retina({self.n_nodes} nodes, image {w}x{h}, fixation {self.fixation}, "
                f"cortex {wc}x{hc}, {self.nnz:,} weights)")

    # ---------------------------------------------------------------- matrices

    def _raster_order(self) -> np.ndarray:
        """Nodes in image raster order of their centres. The hot products run in this order:
        neighbouring rows of the sampling matrix then read overlapping pixels while they are in
        cache (~2x faster than the eccentricity order of the node table)."""
        if not hasattr(self, "_order"):
            cx = self.fixation[0] + self.table[:, 0]
            cy = np.floor(self.fixation[1] + self.table[:, 1])
            self._order = np.lexsort((cx, cy))
        return self._order

    def _matrix(self, name: str) -> torch.Tensor:
        key = (name, str(self.device))
        if key not in self._cache:
            if name == "S":          # sampling, rows in raster order
                mat = self.sampling_matrix[self._raster_order()]
            elif name == "ST":       # backprojection (node order)
                mat = self.sampling_matrix.T.tocsr()
                mat.sort_indices()
            elif name == "C":        # cortex from node-order values
                mat = self.cortex.matrix
            elif name == "Craster":  # cortex from raster-order values (fused path)
                mat = self.cortex.matrix[:, self._raster_order()].tocsr()
                mat.sort_indices()
            elif name == "unraster":
                inverse = np.empty(self.n_nodes, dtype=np.int64)
                inverse[self._raster_order()] = np.arange(self.n_nodes)
                self._cache[key] = torch.from_numpy(inverse).to(self.device)
                return self._cache[key]
            else:  # pragma: no cover - internal names only
                raise KeyError(name)
            self._cache[key] = _torch_csr(mat, self.device)
        return self._cache[key]

    def _native_plan(self, name: str) -> Any:
        """The native path's ``"kernels"`` (fast.KernelPlan, None when the fields are not
        dense rectangles) or ``"cortex"`` (fast.CortexPlan), built once."""
        if name not in self._native:
            if name == "kernels":
                x0, _y0, x1, _y1 = self.box
                plan = fast.kernel_plan(self.sampling_matrix, x1 - x0, self._raster_order())
            else:
                plan = fast.cortex_plan(self.cortex.matrix, self._raster_order(),
                                        self.cortex.nodes)
            self._native[name] = plan
        return self._native[name]

    def _use_native(self, backend: str, channels: int, device: Any = None) -> bool:
        """Whether this call runs the native path (see :data:`BACKENDS`) on ``device``
        (default the retina's)."""
        if backend not in BACKENDS:
            raise ConfigError(f"backend: expected one of {', '.join(BACKENDS)}, found {backend!r}")
        if backend == "torch":
            return False
        if backend == "auto" and not fast.auto_enabled():
            if fast.demanded():  # a Ray worker whose driver takes native: not silently torch
                raise ConfigError(
                    f"{fast.BACKEND_ENV}=native (the driver's retina path, given to its Ray "
                    f"workers) but the native path cannot run here "
                    f"({fast.unavailable_reason() or 'no AVX-512 on this CPU'}): build the C "
                    f"extension where the workers import retinakit, or run the driver with "
                    f"{fast.BACKEND_ENV}=torch")
            return False
        device = self.device if device is None else torch.device(device)
        why = ""
        if not fast.available():
            why = fast.unavailable_reason()
        elif device.type != "cpu":
            why = f"it runs on the CPU, the retina is on {device}"
        elif not 1 <= channels <= fast.MAX_CHANNELS:
            why = f"it takes 1..{fast.MAX_CHANNELS} channels, found {channels}"
        elif self._native_plan("kernels") is None:
            why = "the sampling matrix's rows are not dense rectangles of pixels"
        if why and backend == "native":
            raise ConfigError(f"backend 'native' cannot run: {why}")
        return not why

    def path(self, channels: int = 3, backend: str = "auto", device: Any = None) -> str:
        """Which kernels :meth:`sample` and :meth:`to_cortical` run in this process for images
        of ``channels`` with ``backend``, on ``device`` (default the retina's): one of
        :data:`PATHS`. ConfigError where ``backend="native"`` cannot run."""
        if not self._use_native(backend, channels, device):
            return "torch"
        return "native" if fast.isa() == "avx512" and channels in (1, 3) else "native-scalar"

    def require_path(self, path: str, channels: int = 3) -> None:
        """Refuse, in one line naming the fix, when this process would not run ``path`` (another
        process's :meth:`path`, or what a partial artifact records) for images of
        ``channels``: the bytes would differ where a value falls near .5."""
        backend = path_backend(path)
        try:
            here = self.path(channels, backend)
            why = f"it would run the {here} path"
        except ConfigError as exc:
            here, why = None, str(exc).split(": ", 1)[-1]
        if here == path:
            return
        raise ConfigError(
            f"the retina's {path} path was chosen (by the driver, or by the rows already "
            f"written) but this process cannot take it ({why}): build the C extension where "
            f"the workers import retinakit (on an AVX-512 CPU for 'native'), or run the driver "
            f"with {fast.BACKEND_ENV}=torch (a partial file made on another path: start it "
            f"again)")

    def _backproject_norm(self) -> torch.Tensor:
        key = ("norm", str(self.device))
        if key not in self._cache:
            norm = np.asarray(self.sampling_matrix.sum(axis=0)).ravel().astype(np.float32)
            self._cache[key] = torch.from_numpy(norm).to(self.device)
        return self._cache[key]

    # ---------------------------------------------------------------- input checks

    def _as_batch(self, images: Any) -> tuple[torch.Tensor, bool, bool]:
        """(B, H, W, C) tensor of the images, whether input was numpy, whether it was single."""
        is_numpy = not isinstance(images, torch.Tensor)
        if is_numpy:
            arr = np.asarray(images)
            if arr.dtype != np.uint8 and arr.dtype not in _FLOAT_DTYPES:
                raise ConfigError(f"images: expected dtype uint8 or float, found {arr.dtype}")
            if not arr.flags.writeable:
                arr = arr.copy()
            t = torch.from_numpy(arr)
        else:
            t = images
            if t.dtype != torch.uint8 and not t.is_floating_point():
                raise ConfigError(f"images: expected dtype uint8 or float, found {t.dtype}")
        single = t.ndim == 3
        if single:
            t = t.unsqueeze(0)
        w, h = self.image_size
        if t.ndim != 4 or tuple(t.shape[1:3]) != (h, w):
            raise ConfigError(
                f"images: expected shape (B, {h}, {w}, C) or ({h}, {w}, C) for this retina "
                f"({w}x{h}), found {tuple(images.shape)}"
            )
        return t, is_numpy, single

    def _workspace(self, shape: tuple[int, ...]) -> torch.Tensor:
        """A float32 CPU buffer of ``shape``, kept per thread and reused while the shape holds
        (the input columns are consumed by the next product, never returned)."""
        local = self._local
        buf = getattr(local, "buf", None)
        if buf is None or tuple(buf.shape) != shape:
            buf = torch.empty(shape, dtype=torch.float32)
            local.buf = buf
        return buf

    def _columns(self, images: torch.Tensor) -> torch.Tensor:
        """Crop to the lens box and lay out as (pixels, B * C) float32 on the device."""
        x0, y0, x1, y1 = self.box
        crop = images[:, y0:y1, x0:x1, :]
        if crop.device != self.device:
            crop = crop.to(self.device)
        b, hh, ww, c = crop.shape
        if b == 1 and self.device.type == "cpu":
            cols = self._workspace((hh * ww, c))
            cols.view(hh, ww, c).copy_(crop[0])
            return cols
        if b == 1:
            return crop[0].to(torch.float32, memory_format=torch.contiguous_format).reshape(-1, c)
        if self.device.type == "cpu" and crop.dtype in (torch.uint8, torch.float32) and c <= 8:
            # Interleave the batch into the channels with OpenCV's SIMD merge (uint8, before
            # the float conversion: 4x less memory traffic), then convert contiguously. ~2x
            # faster than torch's strided permute-copy (see `retinakit bench retina`).
            arr = crop.numpy()
            parts = []
            per_merge = max(1, _MERGE_MAX_CHANNELS // c)
            for start in range(0, b, per_merge):
                stop = min(b, start + per_merge)
                merged = cv2.merge([arr[i] for i in range(start, stop)])
                parts.append(torch.from_numpy(merged.reshape(hh * ww, -1)))
            merged = parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
            # Convert into a reused buffer: a fresh 70 MB float tensor per batch costs more in
            # page faults than the conversion itself (3x slower measured here).
            cols = self._workspace(tuple(merged.shape))
            cols.copy_(merged)
            return cols
        cols = torch.empty((hh, ww, b, c), dtype=torch.float32, device=self.device)
        cols.copy_(crop.permute(1, 2, 0, 3))  # conversion and batch transpose in one pass
        return cols.view(hh * ww, b * c)

    @staticmethod
    def _finish(out: torch.Tensor, is_numpy: bool, single: bool) -> Any:
        if single:
            out = out[0]
        if is_numpy:
            return out.cpu().numpy()
        return out

    # ---------------------------------------------------------------- transforms

    @torch.no_grad()
    def sample(self, images: Any, *, backend: str = "auto") -> Any:
        """Retinal samples ``(B, N, C)`` of images ``(B, H, W, C)`` (``(N, C)`` for one image).

        ``backend``: "auto" (the native kernels on the CPU where built, else torch), "native"
        or "torch" (:data:`BACKENDS`); the values agree within float32 rounding."""
        t, is_numpy, single = self._as_batch(images)
        b, c = t.shape[0], t.shape[3]
        if self._use_native(backend, c):
            out = fast.run(self._native_plan("kernels"), t, self.box)
            return self._finish(out, is_numpy, single)
        values = self._matrix("S") @ self._columns(t)              # (N, B * C), raster order
        values = values.index_select(0, self._matrix("unraster"))  # back to node order
        out = values.view(self.n_nodes, b, c).permute(1, 0, 2).contiguous()
        return self._finish(out, is_numpy, single)

    def _values_columns(self, values: Any) -> tuple[torch.Tensor, bool, bool, int, int]:
        is_numpy = not isinstance(values, torch.Tensor)
        t = torch.from_numpy(np.ascontiguousarray(values, dtype=np.float32)) if is_numpy else values
        single = t.ndim == 2
        if single:
            t = t.unsqueeze(0)
        if t.ndim != 3 or t.shape[1] != self.n_nodes:
            raise ConfigError(
                f"values: expected shape (B, {self.n_nodes}, C) or ({self.n_nodes}, C), "
                f"found {tuple(values.shape)}"
            )
        b, _, c = t.shape
        cols = t.to(self.device, torch.float32).permute(1, 0, 2).reshape(self.n_nodes, b * c)
        return cols, is_numpy, single, b, c

    @torch.no_grad()
    def backproject(self, values: Any) -> Any:
        """The blurred retinal image ``(B, H, W, C)`` float32 of samples ``(B, N, C)``:
        the transpose product divided by the normalisation image (0 outside the lens)."""
        cols, is_numpy, single, b, c = self._values_columns(values)
        x0, y0, x1, y1 = self.box
        w, h = self.image_size
        acc = self._matrix("ST") @ cols                             # (pixels, B * C)
        norm = self._backproject_norm()
        acc = torch.where(norm[:, None] > 0, acc / norm.clamp_min(1e-30)[:, None], 0.0)
        crop = acc.view(y1 - y0, x1 - x0, b, c).permute(2, 0, 1, 3)
        out = torch.zeros((b, h, w, c), dtype=torch.float32, device=self.device)
        out[:, y0:y1, x0:x1, :] = crop
        return self._finish(out, is_numpy, single)

    def _cortex_from_columns(
        self, cols: torch.Tensor, b: int, c: int, matrix: str = "C", dtype: Any = None
    ) -> torch.Tensor:
        hc, wc = self.cortical_shape
        img = self._matrix(matrix) @ cols                           # (Hc * Wc, B * C)
        if dtype is not None and np.dtype(dtype) == np.uint8:
            # Round in the product's contiguous layout; transpose the 4x smaller uint8 result.
            img = img.clamp_(0, 255).round_().to(torch.uint8)
        return img.view(hc, wc, b, c).permute(2, 0, 1, 3).contiguous()

    @torch.no_grad()
    def cortical(self, values: Any, *, dtype: Any = None) -> Any:
        """The cortical image ``(B, Hc, Wc, C)`` of retinal samples ``(B, N, C)``.

        ``dtype=np.uint8`` rounds and clips to 0..255.
        """
        cols, is_numpy, single, b, c = self._values_columns(values)
        return self._finish(self._cortex_from_columns(cols, b, c, "C", dtype), is_numpy, single)

    @torch.no_grad()
    def to_cortical(self, images: Any, *, dtype: Any = None, backend: str = "auto") -> Any:
        """Images ``(B, H, W, C)`` straight to cortical images ``(B, Hc, Wc, C)``, fused: the
        native path computes a few frames' node values into a cache-resident buffer and renders
        their cortical images from it at once; the torch path runs two sparse products with no
        intermediate reshuffle. ``dtype=np.uint8`` rounds/clips. ``backend``: as
        :meth:`sample` (a value at .5 may round to a neighbouring uint8 level on the other)."""
        t, is_numpy, single = self._as_batch(images)
        b, c = t.shape[0], t.shape[3]
        if self._use_native(backend, c):
            hc, wc = self.cortical_shape
            img = fast.run(self._native_plan("kernels"), t, self.box, self._native_plan("cortex"))
            if dtype is not None and np.dtype(dtype) == np.uint8:
                img = img.clamp_(0, 255).round_().to(torch.uint8)
            return self._finish(img.view(b, hc, wc, c), is_numpy, single)
        values = self._matrix("S") @ self._columns(t)              # (N, B * C), raster order
        cort = self._cortex_from_columns(values, b, c, "Craster", dtype)
        return self._finish(cort, is_numpy, single)

    # ---------------------------------------------------------------- persistence

    def save(self, path: str | os.PathLike, *, parents: list[dict] | None = None,
             on_existing: OnExisting | str = OnExisting.REFUSE) -> Path:
        """Write the ``retina`` artifact (see the module docstring); returns its path. An
        existing ``path`` is refused unless ``on_existing`` is ``force``."""
        path = Path(path)
        with ArtifactWriter(path, "retina", config=self.config, seed=self.config.seed,
                            parents=parents or [], on_existing=on_existing) as writer:
            self.write_group(writer.file)
        return path

    def write_group(self, group: h5py.Group) -> None:
        """Write the retina's datasets and attributes into ``group`` (a file's root for the
        artifact; ``/retina`` of a vision model that carries its retina)."""
        ds = group.create_dataset("nodes", data=self.table, compression="gzip",
                                  compression_opts=4)
        ds.attrs["columns"] = ",".join(("x", "y", "dist_5", "sigma", "width"))
        g = group.create_group("sampling")
        m = self.sampling_matrix
        for name, arr in (("indptr", m.indptr), ("indices", m.indices), ("data", m.data)):
            g.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)
        g.attrs["shape"] = np.asarray(m.shape, dtype=np.int64)
        cg = group.create_group("cortical")
        ds = cg.create_dataset("nodes", data=self.cortex.nodes, compression="gzip",
                               compression_opts=4)
        ds.attrs["columns"] = "col,row,dist_5,sigma,width"
        cg.create_dataset("hemifield", data=self.cortex.hemifield, compression="gzip")
        for key, value in self.attributes().items():
            group.attrs[key] = value

    def fingerprint(self) -> str:
        """SHA-256 of everything that decides what the retina computes (node table, sampling
        matrix, lens box, cortical map): two retinas with the same fingerprint give the same
        cortical images, whatever their artifact ids (e.g. one rebuilt from the same shipped
        tessellation)."""
        import hashlib

        digest = hashlib.sha256()
        m = self.sampling_matrix
        for arr in (self.table, m.indptr, m.indices, m.data, np.asarray(self.box),
                    np.asarray(m.shape), self.cortex.nodes, self.cortex.hemifield,
                    np.asarray(self.cortical_shape)):
            arr = np.ascontiguousarray(arr)
            digest.update(f"{arr.dtype.str}{arr.shape}".encode())
            digest.update(arr.tobytes())
        return digest.hexdigest()

    def probe_response(self) -> np.ndarray:
        """The cortical image, float32 (Hc, Wc), of this retina's probe frame: a fixed
        pseudo-random grey image (:data:`PROBE_SEED`), drawn the same on every machine. What
        :meth:`computes_same` compares, and what a vision model carrying its retina as a recipe
        stores to check a rebuild against (``/retina/probe``)."""
        w, h = self.image_size
        frame = np.random.default_rng(PROBE_SEED).integers(0, 256, (1, h, w, 1), dtype=np.uint8)
        return np.asarray(self.to_cortical(frame, backend="torch"), np.float32)[0, :, :, 0]

    def computes_same(self, other: Retina | np.ndarray) -> bool:
        """Whether this retina computes the same cortical images as ``other`` (a retina, or
        the :meth:`probe_response` of one): the same fingerprint, or the same probe response
        within :data:`PROBE_TOLERANCE`. The second is for one recipe built on another CPU:
        numpy's SIMD sums and transcendental functions differ there by a few ulps, so the
        cortical node positions move by ~1e-13 px and the fingerprint changes, the images do
        not (measured: two builds of the shipped 8k retina on two machines)."""
        if isinstance(other, Retina):
            if other.fingerprint() == self.fingerprint():
                return True
            other = other.probe_response()
        mine = self.probe_response()
        return mine.shape == other.shape and float(np.max(np.abs(mine - other))) <= PROBE_TOLERANCE

    def rebuilt(self) -> Retina | None:
        """This retina built again from its recipe (:func:`rebuild_retina`), or None."""
        return rebuild_retina(self.config)

    def attributes(self) -> dict[str, Any]:
        """The root attributes a retina artifact carries (besides the common ones)."""
        w, h = self.image_size
        hc, wc = self.cortical_shape
        return {
            "image_width": w, "image_height": h,
            "fixation_x": self.fixation[0], "fixation_y": self.fixation[1],
            "fixation_rule": fixation_rule(self.fixation, self.image_size),
            "lens_box": json.dumps(list(self.box)),  # JSON: read_info takes scalar attrs only
            "nodes": self.n_nodes, "nnz": self.nnz,
            "cortical_height": hc, "cortical_width": wc,
            "cortical_scale": float(self.config.cortical_scale), "source": self.config.source,
            **({"centres": self.config.centres} if self.config.centres else {}),
        }

    @classmethod
    def load(cls, path: str | os.PathLike) -> Retina:
        """Read a ``retina`` artifact written by :meth:`save` (validated; exact round trip), or
        the retina a vision model carries (``convert --retina MODEL``: its own retina)."""
        path = Path(path)
        if read_info(path).kind == "vision_model":
            from retinakit.vision.store import read_retina

            with open_artifact(path, "vision_model") as fh:
                carried = read_retina(fh)
            if carried is None:
                raise ArtifactError(f"{path}: a vision model that carries no retina (a "
                                    "downscale model, or one not from the zoo); pass its "
                                    "retina artifact")
            return carried
        info = read_info(path, "retina")
        with open_artifact(path, "retina") as f:
            return cls.read_group(f, info.config)

    @classmethod
    def read_group(cls, group: h5py.Group, config: dict[str, Any]) -> Retina:
        """The retina written by :meth:`write_group` into ``group``; ``config`` is its
        RetinaConfig as a dict (the artifact's config)."""
        where = f"{group.file.filename}:{group.name}"
        table = read_verified(require_dataset(group, "nodes"))
        indptr = read_verified(require_dataset(group, "sampling/indptr"))
        indices = read_verified(require_dataset(group, "sampling/indices"))
        data = read_verified(require_dataset(group, "sampling/data"))
        shape = tuple(int(s) for s in group["sampling"].attrs["shape"])
        cnodes = read_verified(require_dataset(group, "cortical/nodes"))
        hemifield = read_verified(require_dataset(group, "cortical/hemifield"))
        attrs = dict(group.attrs)
        box = tuple(int(v) for v in json.loads(attrs["lens_box"]))
        if table.ndim != 2 or table.shape[1] != 5 or shape[0] != len(table):
            raise ArtifactError(f"{where}: node table and sampling matrix disagree "
                                f"(nodes {table.shape}, matrix {shape})")
        sampling = sp.csr_matrix((data, indices, indptr), shape=shape)
        cshape = (int(attrs["cortical_height"]), int(attrs["cortical_width"]))
        matrix, coverage = matrix_from_nodes(cnodes, cshape, np.diff(sampling.indptr) > 0)
        cortex = CorticalMap(cnodes, hemifield, cshape, matrix, coverage)
        return cls(table, config_from_dict(RetinaConfig, config), sampling, box, cortex)


def retina_parent_record(path: str | os.PathLike) -> dict[str, str]:
    """The ``parents`` entry of the retina at ``path`` (:meth:`Retina.load`'s file): a retina
    artifact's own record, or for a vision model that carries its retina a record of kind
    ``retina`` with the carried retina's id (so a model trained on the data it converts is
    known to share the zoo model's retina) and the model's path and sha256."""
    from retinakit.artifacts import parent_record

    record = parent_record(path)
    if record["kind"] == "vision_model":
        with open_artifact(path, "vision_model") as fh:
            if "retina" in fh:
                record.update(kind="retina", id=str(fh["retina"].attrs["retina_id"]),
                              carried_by="vision_model")
    return record

