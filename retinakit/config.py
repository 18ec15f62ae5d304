"""Helpers shared by every stage's config dataclass: JSON round trips and validation."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, TypeVar

from retinakit.errors import ConfigError

T = TypeVar("T")


def _jsonable(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return value.item()
    return value


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config dataclass (or a plain dict) as a JSON-ready dict."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {f.name: _jsonable(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, dict):
        return _jsonable(config)
    raise TypeError(f"expected a dataclass instance or dict, got {type(config).__name__}")


def config_to_json(config: Any) -> str:
    """Canonical JSON (sorted keys) of a config, as stored in artifacts."""
    return json.dumps(config_to_dict(config), sort_keys=True)


def config_from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Rebuild a config dataclass from a stored dict, ignoring keys it no longer has.

    Tuples are restored where the field's default is a tuple, so round trips compare equal.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        if name not in fields:
            continue
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def round_up(value: float) -> str:
    """``value`` (> 0) rounded up to 2 significant digits, as text: the smallest setting a
    range check names ("--object-scale 0.061 or more") must itself pass."""
    digits = 1 - int(math.floor(math.log10(value)))
    step = 10.0 ** -digits
    return f"{math.ceil(value / step - 1e-9) * step:.{max(digits, 0)}f}"


def require(condition: bool, message: str) -> None:
    """Raise a one-line ConfigError unless ``condition`` holds."""
    if not condition:
        raise ConfigError(message)
