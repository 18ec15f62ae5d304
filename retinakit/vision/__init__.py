"""Vision: ResNet64 / ResNet128 (the paper's Tables I and II) predicting the object's (u, v).

- :func:`resnet64`, :func:`resnet128`: fresh networks (torchvision-style factories);
- :func:`train_vision` with :class:`TrainVisionConfig`: ``retinakit train-vision``;
- :func:`evaluate_vision` with :class:`EvaluateVisionConfig`: ``retinakit evaluate`` of a model;
- :func:`load` -> :class:`VisionModel`: predict (u, v) or features from cortical or camera images;
- :class:`VisionLocator`: the environment's ``vision`` locator.
"""

from retinakit.vision.api import VisionModel, load
from retinakit.vision.data import CorticalData, split_indices
from retinakit.vision.evaluate import EvaluateVisionConfig, VisionEvaluation, evaluate_vision
from retinakit.vision.locator import VisionLocator
from retinakit.vision.models import (
    ARCHITECTURES,
    CorticalResNet,
    ResNet64,
    ResNet128,
    count_parameters,
    resnet64,
    resnet128,
    to_input,
)
from retinakit.vision.train import TrainVisionConfig, TrainVisionResult, train_vision

__all__ = [
    "ARCHITECTURES",
    "CorticalData",
    "CorticalResNet",
    "EvaluateVisionConfig",
    "ResNet64",
    "ResNet128",
    "TrainVisionConfig",
    "TrainVisionResult",
    "VisionEvaluation",
    "VisionLocator",
    "VisionModel",
    "count_parameters",
    "evaluate_vision",
    "load",
    "resnet64",
    "resnet128",
    "split_indices",
    "to_input",
    "train_vision",
]
