"""Experiment files: loading, ``-p`` overrides and the checks of their shape.

An experiment file (``experiments/*.yaml``, documented in docs/concepts/experiments.md) holds
``name``, ``description``, ``out_dir``, ``params`` (free values, ``${params.x}``), ``grid``
(named axes of values) and ``stages``; each stage has ``run`` (a kind of
:mod:`retinakit.experiments.stages`), ``inputs`` (slot -> a stage's name or a file), ``config``
(fields of the kind's config dataclass), ``out``, ``grid`` (axes it expands over) and
``reference`` (the shipped artifact it made). OmegaConf reads the file and resolves the
interpolations; every problem is one :class:`ConfigError` line naming the file and the key,
with the valid choices ("did you mean ...").
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retinakit.errors import ConfigError
from retinakit.experiments.stages import KINDS, StageKind

#: The keys of an experiment file, and of each of its stages.
TOP_KEYS = ("name", "description", "out_dir", "params", "grid", "stages")
STAGE_KEYS = ("run", "description", "inputs", "config", "out", "grid", "reference")
#: Where the runs go when a file gives no ``out_dir``: ``runs/<name>``.
DEFAULT_RUNS = Path("runs")


def did_you_mean(what: str, name: str, choices: Iterable[str]) -> str:
    """``unknown stage 'x' (did you mean 'y'?; valid: a, b)``."""
    choices = list(choices)
    close = difflib.get_close_matches(str(name), choices, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    valid = ", ".join(choices) if choices else "none"
    return f"unknown {what} {name!r}{hint}; valid: {valid}"


@dataclass
class StageSpec:
    """One stage of an experiment file, as written (its config still unresolved)."""

    name: str
    kind: StageKind
    #: slot -> the reference as written: a stage name, ``stage:output`` or a file path (or a
    #: list of them for a slot that takes several files)
    inputs: dict[str, Any]
    grid: tuple[str, ...]
    out: str | None
    reference: str | None
    description: str = ""


@dataclass
class Experiment:
    """A loaded experiment file (overrides applied)."""

    path: Path
    name: str
    description: str
    out_dir: Path
    #: The whole file as OmegaConf holds it, interpolations unresolved (what ``config.yaml``
    #: beside the run is).
    conf: Any
    stages: dict[str, StageSpec] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)


def _load_yaml(path: Path) -> Any:
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if not path.is_file():
        raise ConfigError(f"{path}: no such experiment file")
    try:
        conf = OmegaConf.load(path)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" line {mark.line + 1}:" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}:{at} not valid YAML ({problem})") from None
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{path}: {str(exc).splitlines()[0]}") from None
    if not OmegaConf.is_dict(conf):
        raise ConfigError(f"{path}: expected a mapping of {', '.join(TOP_KEYS)}, found a list")
    return conf


def _check_override_key(path: Path, key: str, stages: Sequence[str]) -> None:
    parts = key.split(".")
    if parts[0] not in TOP_KEYS:
        raise ConfigError(f"{path}: -p {key}: {did_you_mean('key', parts[0], TOP_KEYS)}")
    if parts[0] == "stages":
        if len(parts) < 3:
            raise ConfigError(f"{path}: -p {key}: name a stage's key, e.g. "
                              f"stages.{stages[0] if stages else 'NAME'}.config.FIELD=VALUE")
        if parts[1] not in stages:
            raise ConfigError(f"{path}: -p {key}: {did_you_mean('stage', parts[1], stages)}")
        if parts[2] not in STAGE_KEYS:
            raise ConfigError(f"{path}: -p {key}: "
                              f"{did_you_mean('stage key', parts[2], STAGE_KEYS)}")


def apply_overrides(path: Path, conf: Any, overrides: Sequence[str]) -> Any:
    """``conf`` with ``-p key=value`` overrides merged in (OmegaConf dotted keys; the value is
    read as YAML: ``-p params.seeds=[0,1]``)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if not overrides:
        return conf
    stages = list(conf.get("stages") or {}) if OmegaConf.is_dict(conf.get("stages")) else []
    for item in overrides:
        key, eq, _ = str(item).partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"{path}: -p {item!r}: expected key=value, such as "
                              "params.n=100 or stages.vision.config.epochs=2")
        _check_override_key(path, key.strip(), stages)
    try:
        dot = OmegaConf.from_dotlist([str(x) for x in overrides])
        return OmegaConf.merge(conf, dot)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{path}: -p: {str(exc).splitlines()[0]}") from None


def _scalar(path: Path, conf: Any, key: str, default: Any) -> Any:
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        value = OmegaConf.select(conf, key, default=default)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{path}: {key}: {str(exc).splitlines()[0]}") from None
    if value is not None and not isinstance(value, (str, int, float, bool)):
        raise ConfigError(f"{path}: {key}: expected a value, found a "
                          f"{'list' if OmegaConf.is_list(value) else 'mapping'}")
    return value


def _mapping(path: Path, conf: Any, key: str) -> Any:
    from omegaconf import OmegaConf

    value = conf.get(key) if OmegaConf.is_dict(conf) else None
    if value is None:
        return OmegaConf.create({})
    if not OmegaConf.is_dict(value):
        raise ConfigError(f"{path}: {key}: expected a mapping, found {_type_name(value)}")
    return value


def _type_name(value: Any) -> str:
    from omegaconf import OmegaConf

    if OmegaConf.is_list(value):
        return "a list"
    if OmegaConf.is_dict(value):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"


def _stage_spec(path: Path, name: str, node: Any, grid: dict[str, list[Any]]) -> StageSpec:
    from omegaconf import OmegaConf

    where = f"{path}: stages.{name}"
    if not OmegaConf.is_dict(node):
        raise ConfigError(f"{where}: expected a mapping with run: KIND, found {_type_name(node)}")
    for key in node:
        if key not in STAGE_KEYS:
            raise ConfigError(f"{where}: {did_you_mean('key', key, STAGE_KEYS)}")
    kind_name = node.get("run")
    if kind_name is None:
        raise ConfigError(f"{where}: run: missing; the stage kinds: {', '.join(KINDS)}")
    if kind_name not in KINDS:
        raise ConfigError(f"{where}.run: {did_you_mean('stage kind', kind_name, KINDS)}")
    kind = KINDS[kind_name]
    inputs_node = node.get("inputs")
    inputs: dict[str, Any] = {}
    if inputs_node is not None:
        if not OmegaConf.is_dict(inputs_node):
            raise ConfigError(f"{where}.inputs: expected a mapping of input -> stage or file "
                              f"(the inputs of {kind.name}: {', '.join(kind.inputs) or 'none'})"
                              f", found {_type_name(inputs_node)}")
        for slot in inputs_node:
            if slot not in kind.inputs:
                raise ConfigError(f"{where}.inputs: "
                                  f"{did_you_mean(f'input of {kind.name}', slot, kind.inputs)}")
            value = OmegaConf.to_container(inputs_node[slot], resolve=False) \
                if OmegaConf.is_config(inputs_node[slot]) else inputs_node[slot]
            if kind.inputs[slot].many:
                value = value if isinstance(value, list) else [value]
                bad = [v for v in value if not isinstance(v, str)]
            else:
                bad = [value] if not isinstance(value, str) else []
            if bad:
                shape = "a stage name or a file (a list for several)" if \
                    kind.inputs[slot].many else "a stage name or a file"
                raise ConfigError(f"{where}.inputs.{slot}: expected {shape}, found {bad[0]!r}")
            inputs[slot] = value
    for slot, spec in kind.inputs.items():
        if spec.required and slot not in inputs:
            raise ConfigError(f"{where}.inputs.{slot}: missing: {kind.name} reads it (inputs of "
                              f"{kind.name}: {', '.join(kind.inputs)})")
    config_node = node.get("config")
    if config_node is not None and not OmegaConf.is_dict(config_node):
        raise ConfigError(f"{where}.config: expected a mapping of {kind.config.__name__} "
                          f"fields, found {_type_name(config_node)}")
    for key in config_node or ():
        if key in kind.path_fields() and key not in kind.side_outputs:
            raise ConfigError(f"{where}.config.{key}: is a file the planner fills in: name it "
                              f"under inputs{'' if key in kind.inputs else ' or out'}")
    grid_node = node.get("grid")
    axes: tuple[str, ...] = ()
    if grid_node is not None:
        names = OmegaConf.to_container(grid_node) if OmegaConf.is_list(grid_node) \
            else [grid_node]
        for axis in names:
            if axis not in grid:
                raise ConfigError(f"{where}.grid: {did_you_mean('grid axis', axis, grid)}")
        axes = tuple(str(a) for a in names)
    out = _scalar(path, node, "out", None)
    reference = _scalar(path, node, "reference", None)
    return StageSpec(name=name, kind=kind, inputs=inputs, grid=axes,
                     out=None if out is None else str(out),
                     reference=None if reference is None else str(reference),
                     description=str(_scalar(path, node, "description", "") or ""))


def load_experiment(path: str | Path, overrides: Sequence[str] = ()) -> Experiment:
    """Read an experiment file, apply ``-p`` overrides and check its shape (keys, kinds,
    inputs, grid axes). What the stages' configs hold is checked when the plan resolves them
    (:func:`retinakit.experiments.plan.build_plan`)."""
    from omegaconf import OmegaConf

    path = Path(path)
    conf = apply_overrides(path, _load_yaml(path), overrides)
    for key in conf:
        if key not in TOP_KEYS:
            raise ConfigError(f"{path}: {did_you_mean('key', key, TOP_KEYS)}")
    name = str(_scalar(path, conf, "name", None) or path.stem)
    description = str(_scalar(path, conf, "description", "") or "")
    out_dir = Path(str(_scalar(path, conf, "out_dir", None) or DEFAULT_RUNS / name))
    _mapping(path, conf, "params")
    grid: dict[str, list[Any]] = {}
    for axis, values in _mapping(path, conf, "grid").items():
        if not OmegaConf.is_list(values) or len(values) == 0:
            raise ConfigError(f"{path}: grid.{axis}: expected a non-empty list of values, found "
                              f"{_type_name(values)}")
        try:
            grid[str(axis)] = list(OmegaConf.to_container(values, resolve=True))
        except Exception as exc:  # noqa: BLE001 - an interpolation error, one line
            raise ConfigError(f"{path}: grid.{axis}: {str(exc).splitlines()[0]}") from None
    stages_node = _mapping(path, conf, "stages")
    if len(stages_node) == 0:
        raise ConfigError(f"{path}: stages: none; an experiment runs at least one stage (kinds: "
                          f"{', '.join(KINDS)})")
    exp = Experiment(path=path, name=name, description=description, out_dir=out_dir,
                     conf=conf, grid=grid)
    for stage_name, node in stages_node.items():
        exp.stages[str(stage_name)] = _stage_spec(path, str(stage_name), node, grid)
    return exp
