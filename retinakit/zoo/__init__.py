"""The model zoo: model cards generated from artifacts, exports, and the shipped reference models.

- :func:`model_card` writes a Hugging Face-style card from a model artifact and its evaluations.
- :func:`export_model` exports a vision model or an agent's actor to TorchScript or ONNX, checked
  against the PyTorch model before anything is written.
- :func:`list_models` / :func:`get_model` read the zoo shipped in ``model_cards/``.
- :func:`push_model` / :func:`fetch_model` write and read Hugging Face model repository folders
  (and Hub repos at a pinned revision).

The names are loaded on first use: ``retinakit zoo list`` reads the registry without the
torch that exports need (#55).
"""

from __future__ import annotations

import importlib
from typing import Any

#: Each public name and the submodule that defines it.
_WHERE = {
    "model_card": "cards",
    "reproduce_command": "cards",
    "ExportConfig": "export",
    "ExportResult": "export",
    "export_model": "export",
    "ZooEntry": "registry",
    "get_model": "registry",
    "list_models": "registry",
    "fetch_model": "hub",
    "push_model": "hub",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
