"""The model zoo: model cards generated from artifacts, exports, and the shipped reference models.

- :func:`model_card` writes a Hugging Face-style card from a model artifact and its evaluations.
- :func:`export_model` exports a vision model or an agent's actor to TorchScript or ONNX, checked
  against the PyTorch model before anything is written.
- :func:`list_models` / :func:`get_model` read the zoo shipped in ``model_cards/``.
"""

from retinakit.zoo.cards import model_card, reproduce_command
from retinakit.zoo.export import ExportConfig, ExportResult, export_model
from retinakit.zoo.registry import ZooEntry, get_model, list_models

__all__ = [
    "ExportConfig",
    "ExportResult",
    "ZooEntry",
    "export_model",
    "get_model",
    "list_models",
    "model_card",
    "reproduce_command",
]
