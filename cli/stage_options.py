"""What every stage command shares: options made from its config dataclass (the one place a
default is written), ``--config FILE.yaml``, ``--print-config`` and ``--like ARTIFACT``, and
:func:`resolve_config`, which merges them (#54).

Defaults: :func:`field_option` reads a field's default and its ``#:`` doc comment from the
dataclass's *source* (a few lines parsed with :mod:`ast`), because the stage modules import
torch, PyBullet or h5py and ``retinakit --help`` must not (tests/test_cli_startup.py);
tests/test_cli_defaults.py imports the real dataclasses and checks every option against them.

Precedence, lowest first: the dataclass's defaults, what ``--like`` takes from an artifact
(:func:`retinakit.like.like_settings`), the ``--config`` file, then the flags given on the
command line (a flag left at its default does not override the file:
``ctx.get_parameter_source``).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import re
import textwrap
from pathlib import Path
from typing import Any

import typer

import retinakit
from retinakit_cli.panels import (  # noqa: F401  (re-exported for the commands)
    CONFIG_PANEL,
    LOCATOR_PANEL,
    LOG_PANEL,
    OUTPUT_PANEL,
    RUNTIME_PANEL,
    SCENE_PANEL,
    TRAINING_PANEL,
)

_MISSING = dataclasses.MISSING
_PACKAGE = Path(retinakit.__file__).parent


def _module_file(module: str) -> Path:
    parts = module.split(".")[1:]
    path = _PACKAGE.joinpath(*parts)
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _constant(name: str, source: str, depth: int = 0) -> Any:
    """A module-level ``NAME = literal`` of ``source``, or of the module it imports NAME from."""
    found = re.search(rf"^{name}(?:\s*:[^=\n]+)?\s*=\s*(.+)$", source, re.M)
    if found is not None:
        return _literal(ast.parse(found.group(1).strip(), mode="eval").body, source, depth + 1)
    for module, names in re.findall(r"^from\s+(retinakit[\w.]*)\s+import\s+(\([^)]*\)|.*)$",
                                    source, re.M):
        if depth < 3 and re.search(rf"\b{name}\b", names):
            return _constant(name, _module_file(module).read_text(encoding="utf-8"), depth + 1)
    raise ValueError(f"{name} is not a module-level literal")


def _literal(node: ast.expr, source: str, depth: int = 0) -> Any:
    """The value of a default: a literal, a module-level ``NAME = literal`` (here or where it is
    imported from), or ``NAME[i]`` of one."""
    if isinstance(node, ast.Name):
        return _constant(node.id, source, depth)
    if isinstance(node, ast.Subscript):
        return _literal(node.value, source, depth)[_literal(node.slice, source, depth)]
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in ("tuple", "list", "dict") and not node.args):
        return {"tuple": (), "list": [], "dict": {}}[node.func.id]
    return ast.literal_eval(node)


@functools.cache
def dataclass_fields(ref: str) -> dict[str, tuple[Any, str]]:
    """``{field: (default, doc)}`` of the dataclass ``ref`` ("package.module:Class"), read from
    its source without importing it; a required field's default is ``dataclasses.MISSING``."""
    module, name = ref.split(":")
    source = _module_file(module).read_text(encoding="utf-8")
    lines = source.splitlines()
    at = source.find(f"\nclass {name}")  # (str.find: a regex per line costs ms at start-up)
    while at >= 0 and source[at + 7 + len(name)] not in "(:":
        at = source.find(f"\nclass {name}", at + 1)
    start = source.count("\n", 0, at + 1)
    end = next((j for j in range(start + 1, len(lines))
                if lines[j][:1] not in ("", " ", "#", ")")), len(lines))
    tree = ast.parse(textwrap.dedent("\n".join(lines[start:end])))
    fields: dict[str, tuple[Any, str]] = {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    for i, node in enumerate(body):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        value = node.value
        if isinstance(value, ast.Call) and getattr(value.func, "id", "") == "field":
            keywords = {k.arg: k.value for k in value.keywords}
            value = keywords.get("default") or keywords.get("default_factory")
            if isinstance(value, ast.Name) and value.id in ("tuple", "list", "dict"):
                value = ast.Call(func=value, args=[], keywords=[])
        try:
            default = _MISSING if value is None else _literal(value, source)
        except (ValueError, TypeError, KeyError, IndexError, SyntaxError):
            default = _Unreadable(ast.unparse(value))  # an error only where an option needs it
        doc: list[str] = []
        row = start + node.lineno - 2  # the line above the field, in the file
        while row > start and lines[row].strip().startswith("#:"):
            doc.insert(0, lines[row].strip()[2:].strip())
            row -= 1
        after = body[i + 1] if i + 1 < len(body) else None  # a docstring under the field
        if (not doc and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)):
            doc = [" ".join(after.value.value.split())]
        fields[node.target.id] = (default, " ".join(doc))
    return fields


class _Unreadable:
    """A default :func:`dataclass_fields` cannot read without running code (a factory)."""

    def __init__(self, text: str) -> None:
        self.text = text


def field_default(ref: str, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``ref`` (see :func:`dataclass_fields`)."""
    default = dataclass_fields(ref)[name][0]
    if isinstance(default, _Unreadable):
        raise ValueError(f"{ref}.{name}: its default ({default.text}) is not a literal, so an "
                         "option cannot show it without importing the stage module")
    return default


def field_option(ref: str, name: str, *decls: str, help: str | None = None,
                 **kwargs: Any) -> Any:
    """A Typer option whose default is field ``name``'s of the dataclass ``ref`` and whose help
    is its ``#:`` comment unless ``help`` is given. The option records which field it is
    (``config_field``), for tests/test_cli_defaults.py."""
    doc = dataclass_fields(ref)[name][1]
    default = field_default(ref, name)
    as_path = kwargs.pop("path", False)  # a str field the command takes as a Path
    if default is _MISSING:
        default = None
    if as_path and isinstance(default, str):
        default = Path(default)
    info = typer.Option(default, *decls, help=doc if help is None else help, **kwargs)
    info.config_field = (ref, name)  # type: ignore[attr-defined]
    return info


def config_option() -> Any:
    return typer.Option(
        None, "--config", metavar="FILE.yaml", rich_help_panel=CONFIG_PANEL, show_default=False,
        help="Settings from a YAML file: an experiment's stage block (run, inputs, out, config) "
             "or the config's fields alone; flags given here override it.")


def print_config_option() -> Any:
    return typer.Option(
        False, "--print-config", rich_help_panel=CONFIG_PANEL,
        help="Print the resolved config as YAML (a stage block --config reads) and exit.")


def like_option(what: str = "camera size, retina, cortical scale and scene") -> Any:
    return typer.Option(
        None, "--like", metavar="ARTIFACT", rich_help_panel=CONFIG_PANEL, show_default=False,
        help=f"Take the {what} from what this artifact records (a zoo model or any artifact); "
             "flags override.")


def given(ctx: typer.Context, name: str) -> bool:
    """Whether the parameter ``name`` was given on the command line (or by its environment
    variable), not left at its default."""
    source = ctx.get_parameter_source(name)  # by name: Typer may carry its own click
    return getattr(source, "name", None) in ("COMMANDLINE", "ENVIRONMENT")


def file_stage(config_file: Path, kind: str) -> dict[str, Any]:
    """A ``--config`` file as a stage block (a bare mapping is its ``config``), checked to be
    a ``kind`` stage: for a stage with no config dataclass (merge)."""
    from omegaconf import OmegaConf

    from retinakit.config import require

    path = Path(config_file)
    _stage_layers(path, kind)  # the checks: a file, YAML, a mapping, this kind's block
    loaded = OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    require(isinstance(loaded, dict), f"{path}: expected a mapping")
    if not ({"run", "config", "inputs", "out"} & set(loaded)):
        return {"config": loaded}
    return loaded


def _stage_layers(path: Path, kind: str, cls: type | None = None
                  ) -> tuple[dict[str, Any], str | None]:
    """The config mapping of a ``--config`` file and its ``out:``: a stage block's ``config``
    with its ``inputs`` (field -> path), or the bare mapping."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from retinakit.config import require
    from retinakit.errors import ConfigError

    require(path.is_file(), f"--config {path}: no such config file")
    try:
        loaded = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{path}: {str(exc).splitlines()[0]}") from None
    except Exception:  # a YAML syntax error: load_config words it (line, problem) in one line
        from retinakit.config import load_config

        if cls is not None:
            load_config(cls, path)
        raise
    if loaded is None:
        return {}, None
    require(isinstance(loaded, dict), f"{path}: expected a mapping of settings, found "
                                      f"{type(loaded).__name__}")
    if not ({"run", "config", "inputs", "out"} & set(loaded)):
        return loaded, None
    extra = set(loaded) - {"run", "config", "inputs", "out", "grid", "reference"}
    require(not extra, f"{path}: a stage block holds run, inputs, out and config; found "
                       f"{', '.join(sorted(extra))}")
    run = loaded.get("run")
    require(not kind or run in (None, kind), f"{path}: a '{run}' stage, not {kind}'s (run: {kind})")
    mapping = dict(loaded.get("config") or {})
    for field, source in (loaded.get("inputs") or {}).items():
        mapping[field] = source
    out = loaded.get("out")
    return mapping, None if out is None else str(out)


def file_mapping(config_file: Path) -> dict[str, Any]:
    """The settings of a ``--config`` file (a stage block's config and inputs, or the mapping),
    before any are checked: for a command that needs one to know what it runs."""
    return _stage_layers(Path(config_file), "")[0]


def chosen(ctx: typer.Context, name: str, value: Any, config_file: Path | None,
           kind: str) -> Any:
    """What a setting will be before the config is resolved: the flag when given, else the
    ``--config`` file's, else the flag's default (for a layer that depends on it)."""
    if given(ctx, name) or config_file is None:
        return value
    return _stage_layers(Path(config_file), kind)[0].get(name, value)


def _spelling(ctx: typer.Context, name: str) -> str:
    """How the command line spells parameter ``name`` (--scale, IMAGES)."""
    for param in ctx.command.params:
        if param.name == name:
            return param.opts[0] if param.param_type_name == "option" else name.upper()
    return name


def like_layer(path: Path | None, *keep: str) -> dict[str, Any]:
    """The settings ``--like ARTIFACT`` takes (:func:`retinakit.like.like_settings`), only
    those named in ``keep`` when some are."""
    if path is None:
        return {}
    from retinakit.like import like_settings

    settings = like_settings(path)
    return {k: v for k, v in settings.items() if not keep or k in keep}


def retina_layer(path: Path | None) -> dict[str, Any]:
    """What ``--retina PATH`` implies unless given: its image size, and for a vision model (it
    carries the retina it was trained through) the cortical scale it was trained at."""
    if path is None:
        return {}
    settings = like_layer(path, "width", "height", "scale", "vision")
    if "vision" not in settings:  # a retina artifact: convert's --scale, not the stored one
        settings.pop("scale", None)
    settings.pop("vision", None)
    return settings


def resolve_config(ctx: typer.Context, cls: type, kind: str, flags: dict[str, Any], *,
                   config_file: Path | None = None, like: dict[str, Any] | None = None,
                   params: dict[str, str] | None = None, out: Any = None,
                   out_param: str = "out",
                   extras: dict[str, Any] | None = None) -> tuple[Any, Any]:
    """The stage's config (and, for a stage whose output is not a config field, its ``out``)
    from the layers: the dataclass defaults, ``like`` (what ``--like`` took from an artifact),
    the ``config_file`` and the ``flags`` that were given on the command line.

    ``flags``: field -> the value the command's flags make of it (given or not); ``params``:
    field -> the name of its parameter where the two differ. A required field that no layer
    gives is a one-line ConfigError naming its flag. ``extras``: settings of the stage block
    that are not fields of ``cls`` (collect's ``scale`` and ``retina`` input): each key found
    in the file is moved into it."""
    from retinakit.config import load_config
    from retinakit.errors import ConfigError

    fields = {f.name: f for f in dataclasses.fields(cls)}
    params = params or {}
    file_layer: dict[str, Any] = {}
    file_out = None
    if config_file is not None:
        file_layer, file_out = _stage_layers(Path(config_file), kind, cls)
        if file_out is not None and "out" in fields:
            file_layer.setdefault("out", file_out)
        for key in extras or {}:
            if key in file_layer:
                extras[key] = file_layer.pop(key)  # type: ignore[index]
    explicit = {field: value for field, value in flags.items()
                if field in fields and given(ctx, params.get(field, field))}
    required = [name for name, f in fields.items()
                if f.default is _MISSING and f.default_factory is _MISSING]
    # a required field's value from the command's own default (convert's --out cortical.h5)
    base = {name: flags[name] for name in required
            if flags.get(name) is not None and name not in explicit}
    taken = {k: v for k, v in (like or {}).items() if k in fields}
    for name in required:
        if not any(name in layer for layer in (base, taken, file_layer, explicit)):
            raise ConfigError(f"{kind}: missing {_spelling(ctx, params.get(name, name))} (give "
                              f"it on the command line, or as {name}: in --config)")
    if taken:
        from retinakit_cli.app import err_console

        shown = ", ".join(f"{k} {v}" for k, v in taken.items() if k not in explicit)
        source = ctx.params.get("like") or ctx.params.get("retina")
        if shown and source is not None:  # (a command's own lower layer is not news)
            err_console.print(f"from {source}: {shown}")
    origin = str(config_file) if config_file is not None else "the command line"
    config = load_config(cls, base, taken, file_layer, explicit, origin=origin)
    if "out" not in fields and file_out is not None and not given(ctx, out_param):
        out = type(out)(file_out) if out is not None else file_out
    return config, out


def _input_fields(kind: str) -> dict[str, str]:
    """The input slots of an experiment's stage kind and the config field each fills
    (retinakit.experiments.stages), e.g. convert: images -> images, retina -> retina."""
    try:
        from retinakit.experiments.stages import KINDS
    except ImportError:  # pragma: no cover - the planner is part of the package
        return {}
    stage = KINDS.get(kind)
    if stage is None:
        return {}
    return {name: slot.field for name, slot in stage.inputs.items() if slot.field}


def print_stage(kind: str, config: Any, out: Any = None, *,
                extra: dict[str, Any] | None = None,
                inputs: dict[str, Any] | None = None) -> None:
    """``--print-config``: the resolved config as the stage block ``--config`` reads back
    (``extra``: settings beside the config's fields; ``inputs``: input files not in it)."""
    from omegaconf import OmegaConf

    from retinakit.config import config_to_dict

    fields = {**config_to_dict(config), **(extra or {})}
    if out is None:
        out = fields.pop("out", None)
    inputs = dict(inputs or {})
    for slot, field in _input_fields(kind).items():  # as an experiment names them
        if field in fields:
            inputs[slot] = fields.pop(field)
    block: dict[str, Any] = {"run": kind}
    inputs = {k: str(v) for k, v in inputs.items() if v not in (None, "")}
    if inputs:
        block["inputs"] = inputs
    if out is not None:
        block["out"] = str(out)
    block["config"] = fields
    typer.echo(OmegaConf.to_yaml(OmegaConf.create(block)).rstrip("\n"))


def register_stage(app: typer.Typer, name: str, func: Any, *,
                   common: tuple[str, ...] | None = None, panel: str = "More options") -> None:
    """Register a command: its docstring up to ``\f`` is the help (a summary and an example
    line), the rest the epilog after the option panels, its lines joined into paragraphs (a
    terminal wraps them). ``common``: the parameters that stay in the first panel; every other
    option without a panel of its own goes into ``panel``."""
    import inspect

    from typer.models import OptionInfo

    if common is not None:
        for param in inspect.signature(func).parameters.values():
            info = param.default
            if (isinstance(info, OptionInfo) and param.name not in common
                    and not info.rich_help_panel):
                info.rich_help_panel = panel
    head, _, rest = (inspect.getdoc(func) or "").partition("\f")
    paragraphs = [" ".join(p.split()) for p in rest.strip().split("\n\n") if p.strip()]
    app.command(name, help=head.strip(), epilog="\n\n".join(paragraphs) or None)(func)
