"""One source of truth for every default (#54): a stage command's options read their defaults from
the stage's config dataclass (cli/stage_options.field_option, which reads the dataclass's source
so that the CLI starts without importing it). Walks the Typer app: every option made from a
field has exactly that field's default, and no option of a stage command that shares its name
with a field of the stage's config writes a default of its own."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from pathlib import Path
from typing import Any

import pytest
from typer.models import OptionInfo

from retinakit_cli.main import app
from retinakit_cli.stage_options import dataclass_fields

#: Stage command -> the config dataclasses its options fill.
STAGES = {
    "collect": ["retinakit.data.collect:CollectConfig"],
    "convert": ["retinakit.data.convert:ConvertConfig"],
    "merge": [],
    "retina build": ["retinakit.retina.build:RetinaBuildConfig"],
    "retina import": ["retinakit.retina.build:RetinaImportConfig"],
    "train-vision": ["retinakit.vision.train:TrainVisionConfig"],
    "train-agent": ["retinakit.agent.train:TrainAgentConfig"],
    "evaluate": ["retinakit.vision.evaluate:EvaluateVisionConfig",
                 "retinakit.agent.evaluate:EvaluateAgentConfig"],
    "track": ["retinakit.agent.tracking:TrackConfig"],
    "export": ["retinakit.zoo.export:ExportConfig"],
    "export-dataset": ["retinakit.dataset_formats.export:DatasetExportConfig"],
    "scene": ["retinakit.sim.config:HandEyeConfig"],
    "zoo add": ["retinakit.experiments.stages:ZooCardConfig"],
}

#: Options named like a config field whose command-line form differs from the field's type
#: (parsed by the command into the field, so a default of their own would not be the field's):
#: (command, parameter) -> why.
DIFFERENT_FORM = {
    ("collect", "object_"): "default None: --object unset leaves CollectConfig's",
    ("collect", "workers"): "default None: 1 here, one per free CPU with --backend ray",
    ("collect", "colour"): "R,G,B text, parsed into the tuple",
    ("collect", "randomise"): "a comma list, parsed into the tuple",
    ("scene", "colour"): "R,G,B text",
    ("scene", "randomise"): "a comma list",
    ("scene", "object_"): "default None: --object unset leaves HandEyeConfig's",
    ("evaluate", "data"): "a path or none (the field's ''): a vision model's evaluation needs it",
    ("evaluate", "colour"): "R,G,B text",
    ("evaluate", "randomise"): "a comma list",
    ("evaluate", "object_"): "a comma list joined with --object-set",
    ("evaluate", "precision"): "default None: the model's own (the field's '' )",
    ("track", "precision"): "default None: the model's own (the field's '')",
    ("track", "object_"): "default None: --object unset leaves TrackConfig's",
    ("train-agent", "randomise"): "a comma list, parsed into the tuple",
    ("train-agent", "seeds"): "a comma list, parsed into the tuple with --seed",
    ("train-vision", "init_from"): "a path or none (the field's '')",
    ("train-vision", "wandb"): "a project or none (the field's ''), shared with train-agent",
    ("export-dataset", "force"): "the --force every command shares (output_options.py)",
    ("convert", "size"): "WxH text, parsed into the tuple",
    ("convert", "like"): "--like takes any artifact; with --downscale it fills the field",
}


def _commands(typer_app: Any = app, prefix: str = "") -> dict[str, Any]:
    found = {}
    for info in typer_app.registered_commands:
        name = info.name or info.callback.__name__.replace("_", "-")
        found[f"{prefix}{name}"] = info.callback
    for group in typer_app.registered_groups:
        found.update(_commands(group.typer_instance, f"{prefix}{group.name} "))
    return found


def _options(callback: Any) -> dict[str, OptionInfo]:
    return {name: p.default for name, p in inspect.signature(callback).parameters.items()
            if isinstance(p.default, OptionInfo)}


def _field_default(ref: str, name: str) -> Any:
    module, cls_name = ref.split(":")
    cls = getattr(importlib.import_module(module), cls_name)
    field = {f.name: f for f in dataclasses.fields(cls)}[name]
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return None if field.default is dataclasses.MISSING else field.default


def test_every_option_made_from_a_field_has_its_default() -> None:
    checked = 0
    for command, callback in _commands().items():
        for param, option in _options(callback).items():
            if not hasattr(option, "config_field"):
                continue
            ref, name = option.config_field
            expected = _field_default(ref, name)
            default = str(option.default) if isinstance(option.default, Path) else option.default
            assert default == expected and type(default) is type(expected), (
                f"{command} --{param}: default {option.default!r}, {ref}.{name} is {expected!r}")
            checked += 1
    assert checked >= 100  # the stage commands' options are made this way


@pytest.mark.parametrize("command", sorted(STAGES))
def test_no_stage_option_writes_a_default_of_its_own(command: str) -> None:
    callback = _commands()[command]
    # a required field (no default: the command's own, e.g. convert's --out) is not compared
    fields = {name for ref in STAGES[command] for name, (default, _) in
              dataclass_fields(ref).items() if default is not dataclasses.MISSING}
    for param, option in _options(callback).items():
        name = param.rstrip("_")
        if name not in fields or (command, param) in DIFFERENT_FORM:
            continue
        assert hasattr(option, "config_field"), (
            f"{command} --{name.replace('_', '-')}: its default is written in the command; make "
            "it with field_option (cli/stage_options.py) so the dataclass's is the only one")


def test_the_source_reader_agrees_with_the_dataclasses() -> None:
    for refs in STAGES.values():
        for ref in refs:
            for name, (default, _) in dataclass_fields(ref).items():
                expected = _field_default(ref, name)
                if default is dataclasses.MISSING:
                    assert expected is None
                else:
                    assert default == expected, f"{ref}.{name}"
