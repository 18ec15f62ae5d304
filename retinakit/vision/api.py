"""Load a trained ``vision_model`` artifact and predict (u, v) or features, in batches.

``model = retinakit.vision.load("vision.h5")`` gives a :class:`VisionModel`:

- ``predict_cortical(cortical)`` / ``features_cortical(cortical)``: from cortical images
  (uint8, ``(B, Hc, Wc, 3)`` or one ``(Hc, Wc, 3)``), as stored in a ``cortical`` artifact;
- ``predict_images(images)`` / ``features_images(images)``: from camera images (uint8
  ``(B, H, W, 3)``), first turned into cortical images the way the training data was made: through
  the retina recorded among the artifact's parents (transform "retina"), by an area resize to the
  cortical size (transform "downscale") or as the centre window of that size at full resolution
  (transform "crop"; ``retinakit.data.convert.plain_frames``).

The retina is the one the model carries (``/retina``: zoo copies are self-contained), else the
retina artifact recorded among its parents (at its recorded path, or beside the model);
``load(..., retina=PATH)`` overrides both.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from retinakit.artifacts import info_of, locate_parent, open_artifact
from retinakit.errors import ArtifactError, ConfigError
from retinakit.vision.models import CONV3_STRIDE, CorticalResNet, build_model, to_input
from retinakit.vision.precision import PRECISIONS, autocast
from retinakit.vision.store import read_retina, read_weights

if TYPE_CHECKING:
    from retinakit.retina.retina import Retina


@dataclass
class VisionModel:
    """A trained network with what is needed to feed it (see the module docstring)."""

    net: CorticalResNet = field(repr=False)
    architecture: str
    transform: str
    cortical_shape: tuple[int, int]
    image_size: tuple[int, int]
    path: Path
    best_epoch: int = -1
    epochs_done: int = -1
    stop_reason: str = ""
    """How the training ended: "converged" (at its min_lr), "epochs", or "" (not recorded)."""
    cortical_scale: float = 0.0
    parents: list[dict[str, Any]] = field(default_factory=list)
    cortical_config: dict[str, Any] = field(default_factory=dict)
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    retina_override: str | None = None
    #: The artifact carries its retina (``/retina``, see ``vision/store.py``).
    carries_retina: bool = False
    precision: str = "fp32"
    """Numerics of inference: those the model was trained in. A bf16-trained network computes
    another function in fp32 (measured: (u, v) shifted by ~0.01, test MSE 0.00054 vs 0.00044),
    and its validation, hence its best epoch, was in bf16."""
    _camera_to_cortical: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)

    @property
    def feature_dim(self) -> int:
        """Length of the feature vector (64 or 128)."""
        return self.net.feature_dim

    @property
    def retina_path(self) -> str | None:
        """Path of the retina artifact the training data was converted with (None: downscale).

        The recorded path, or the same retina (same name and id) beside the model when the run
        folder was moved.

        ``load(..., retina=PATH)`` overrides the recorded path, e.g. for a model whose retina was
        rebuilt with ``retinakit retina build`` on another machine.
        """
        if self.retina_override is not None:
            return self.retina_override
        for parent in self.parents:
            if parent.get("kind") == "retina":
                found = locate_parent(parent, self.path.parent)
                return str(found) if found is not None else parent.get("path")
        return None

    def _check_cortical(self, cortical: np.ndarray) -> np.ndarray:
        cortical = np.asarray(cortical)
        if cortical.ndim == 3:
            cortical = cortical[None]
        if cortical.ndim != 4 or cortical.shape[-1] != 3 or cortical.dtype != np.uint8:
            raise ConfigError(
                "cortical images must be uint8 (B, H, W, 3), "
                f"found {cortical.dtype} {cortical.shape}"
            )
        if tuple(cortical.shape[1:3]) != self.cortical_shape:
            raise ConfigError(
                f"cortical images must be {self.cortical_shape[0]}x{self.cortical_shape[1]} "
                f"(the model's training size), found {cortical.shape[1]}x{cortical.shape[2]}"
            )
        return cortical

    @torch.no_grad()
    def _run(self, cortical: np.ndarray, batch_size: int, fn: Callable[[torch.Tensor],
             torch.Tensor], shape: tuple[int, ...]) -> np.ndarray:
        """``fn`` of the network on cortical images in batches: float32 ``(B, *shape)``."""
        cortical = self._check_cortical(cortical)
        self.net.eval()
        out = np.empty((len(cortical), *shape), np.float32)
        for first in range(0, len(cortical), batch_size):
            x = to_input(cortical[first : first + batch_size], self.device)
            with autocast(self.device, self.precision, inference=True):
                out[first : first + batch_size] = fn(x).float().cpu().numpy()
        return out

    def predict_cortical(self, cortical: np.ndarray, batch_size: int = 64) -> np.ndarray:
        """(u, v) in [-1, 1], float32 (B, 2), from cortical images."""
        return self._run(cortical, batch_size, self.net, (2,))

    def features_cortical(self, cortical: np.ndarray, batch_size: int = 64) -> np.ndarray:
        """The pooled feature vectors, float32 (B, feature_dim), from cortical images."""
        return self._run(cortical, batch_size, self.net.features, (self.feature_dim,))

    def heatmap_cortical(self, cortical: np.ndarray, batch_size: int = 64) -> np.ndarray:
        """Where a spatial network looks: its probability over the conv3 cells, float32
        (B, ceil(Hc / 2), ceil(Wc / 2)), from cortical images; ConfigError for a pooled head."""
        if not getattr(self.net, "spatial", False):
            raise ConfigError(f"{self.path}: a {self.architecture} has no spatial head (no map)")
        cells = tuple(-(-n // CONV3_STRIDE) for n in self.cortical_shape)
        return self._run(cortical, batch_size, self.net.heatmap, cells)

    def to_cortical(self, images: np.ndarray, batch_size: int = 16) -> np.ndarray:
        """Camera images uint8 (B, H, W, 3) -> cortical images as the training data was made."""
        images = np.asarray(images)
        if images.ndim == 3:
            images = images[None]
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise ConfigError(
                f"camera images must be uint8 (B, H, W, 3), found {images.dtype} {images.shape}"
            )
        if self.image_size[0] and tuple(images.shape[2:0:-1]) != self.image_size:
            raise ConfigError(
                f"camera images must be {self.image_size[0]}x{self.image_size[1]} (width x height "
                f"of the training data), found {images.shape[2]}x{images.shape[1]}"
            )
        if self._camera_to_cortical is None:
            self._camera_to_cortical = camera_transform(self)
        parts = [
            self._camera_to_cortical(images[i : i + batch_size])
            for i in range(0, len(images), batch_size)
        ]
        return np.concatenate(parts)

    def _from_images(self, images: np.ndarray, batch_size: int, features: bool) -> np.ndarray:
        images = np.asarray(images)
        if images.ndim == 3:
            images = images[None]
        run = self.features_cortical if features else self.predict_cortical
        return np.concatenate(
            [
                run(self.to_cortical(images[i : i + batch_size], batch_size), batch_size)
                for i in range(0, len(images), batch_size)
            ]
        )

    def predict_images(self, images: np.ndarray, batch_size: int = 16) -> np.ndarray:
        """(u, v) in [-1, 1], float32 (B, 2), from camera images (through the retina)."""
        return self._from_images(images, batch_size, features=False)

    def features_images(self, images: np.ndarray, batch_size: int = 16) -> np.ndarray:
        """Feature vectors, float32 (B, feature_dim), from camera images (through the retina)."""
        return self._from_images(images, batch_size, features=True)


def camera_transform(model: VisionModel) -> Callable[[np.ndarray], np.ndarray]:
    """The camera image -> cortical image function the model's training data was made with."""
    height, width = model.cortical_shape
    if model.transform != "retina":  # a plain front end: downscale or crop
        from retinakit.data.convert import plain_frames

        def plain(images: np.ndarray) -> np.ndarray:
            return plain_frames(images, model.transform, (width, height))

        return plain
    return _retina_transform(model)


def model_retina(model: VisionModel) -> Retina:
    """The retina the model's training data was converted with (at its training image size,
    before the cortical scale): the ``retina=`` override, the one the model carries, or its
    recorded parent; ArtifactError (one line) when none is available."""
    from retinakit.retina.retina import Retina

    if model.retina_override is None and model.carries_retina:
        with open_artifact(model.path, "vision_model") as fh:
            carried = read_retina(fh)
        assert carried is not None
        return carried
    path = model.retina_path
    if path is None or not Path(path).exists():
        raise ArtifactError(
            f"{model.path}: the retina its training data was converted with "
            f"({path or 'not recorded'}) is not available; predict from cortical images instead, "
            "or pass the retina (load(..., retina=PATH))"
        )
    return Retina.load(path)


def network_retina(model: VisionModel) -> Retina:
    """:func:`model_retina` rendering the cortical images at the scale the network reads them
    (the one ``convert`` used: the data's attribute, else its config)."""
    retina = model_retina(model)
    scale = model.cortical_scale or model.cortical_config.get("scale")
    if scale:
        retina = retina.with_cortical_scale(float(scale))
    return retina


def _retina_transform(model: VisionModel) -> Callable[[np.ndarray], np.ndarray]:
    retina = network_retina(model)
    path = model.retina_path or model.path

    def through_retina(images: np.ndarray) -> np.ndarray:
        out = np.asarray(retina.to_cortical(images, dtype=np.uint8))
        if tuple(out.shape[1:3]) != model.cortical_shape:
            raise ArtifactError(
                f"{path}: gives cortical images of {out.shape[1]}x{out.shape[2]}, but the model "
                f"expects {model.cortical_shape[0]}x{model.cortical_shape[1]}"
            )
        return out

    return through_retina


def load(
    path: str | os.PathLike,
    device: str | torch.device = "cpu",
    retina: str | os.PathLike | None = None,
    precision: str | None = None,
) -> VisionModel:
    """Load a ``vision_model`` artifact (its best weights) onto ``device``.

    ``retina``: the retina artifact to use for camera images instead of the recorded parent.
    ``precision``: "fp32" or "bf16" numerics for inference instead of those it was trained in.
    """
    path = Path(path)
    device = torch.device(device)
    with open_artifact(path, "vision_model") as fh:
        info = info_of(fh)
        if "weights" not in fh:
            raise ArtifactError(f"{path}: has no weights (training did not finish an epoch)")
        attrs = fh.attrs
        net = build_model(str(attrs["architecture"]))
        net.load_state_dict(read_weights(fh["weights"]))
        model = VisionModel(
            net=net.to(device).eval(),
            architecture=str(attrs["architecture"]),
            transform=str(attrs["transform"]),
            cortical_shape=(int(attrs["cortical_height"]), int(attrs["cortical_width"])),
            image_size=(int(attrs.get("image_width", 0)), int(attrs.get("image_height", 0))),
            path=path,
            best_epoch=int(attrs.get("best_epoch", -1)),
            epochs_done=int(attrs.get("epochs_done", -1)),
            stop_reason=str(attrs.get("stop_reason", "")),
            cortical_scale=float(attrs.get("cortical_scale", 0.0)),
            parents=list(info.parents),
            cortical_config=json.loads(attrs.get("cortical_config", "{}")),
            device=device,
            retina_override=None if retina is None else str(retina),
            carries_retina="retina" in fh,
            precision=precision or str(info.config.get("precision", "fp32")),
        )
    if model.precision not in PRECISIONS:
        raise ConfigError(
            f"precision must be one of {', '.join(PRECISIONS)}, found {model.precision!r}"
        )
    return model
