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


# -- config files -------------------------------------------------------------------------------
# OmegaConf does the loading, merging and typing (structured configs over the dataclasses), so an
# unknown key, a wrong type or a bad interpolation is found before anything runs; we only turn
# its exceptions into one line naming the file and the key.


def _config_error(exc: Exception, origin: str, cls: type) -> ConfigError:
    from omegaconf.errors import ConfigKeyError

    key = getattr(exc, "full_key", None) or ""
    first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if isinstance(exc, ConfigKeyError):
        valid = ", ".join(f.name for f in dataclasses.fields(cls))
        return ConfigError(f"{origin}: {first} (valid keys: {valid})")
    where = f" key {key!r}:" if key else ""
    return ConfigError(f"{origin}:{where} {first}")


def load_config(cls: type[T], *layers: Any, origin: str = "config") -> T:
    """An instance of the config dataclass ``cls`` from ``layers`` merged in order (later wins).

    A layer is a mapping, a dataclass instance, a YAML file path, or a list of ``key=value``
    strings (OmegaConf's dotlist, as ``-p``/``--set`` give them). ``origin`` names the source in
    the one-line :class:`ConfigError` raised for an unknown key (with OmegaConf's "Did you mean"
    and the valid keys), a value of the wrong type, or a missing interpolation.
    """
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        merged = OmegaConf.structured(cls)
        for layer in layers:
            if layer is None:
                continue
            if isinstance(layer, (str, Path)) and not isinstance(layer, list):
                path = Path(layer)
                if not path.is_file():
                    raise ConfigError(f"{path}: no such config file")
                origin = str(path)
                layer = OmegaConf.load(path)
            elif isinstance(layer, list):
                layer = OmegaConf.from_dotlist([str(x) for x in layer])
            elif dataclasses.is_dataclass(layer):
                layer = OmegaConf.structured(layer)
            else:
                layer = OmegaConf.create(dict(layer))
            merged = OmegaConf.merge(merged, layer)
        instance = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        raise _config_error(exc, origin, cls) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{origin}:{at}: not valid YAML ({problem})") from None
    return instance  # type: ignore[return-value]


def config_to_yaml(config: Any) -> str:
    """A config dataclass (or dict) as YAML, in the form :func:`load_config` reads back."""
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(OmegaConf.create(config_to_dict(config)))
