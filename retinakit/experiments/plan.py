"""The plan of an experiment: its stages expanded over their grid, as a graph over artifacts, and
for each one whether it must run and why.

:func:`build_plan` resolves every stage (interpolations, inputs -> files, the config checked
against the kind's dataclass with :func:`retinakit.config.load_config`) and orders them by their
inputs; an unknown stage, a missing file or a cycle is one :class:`ConfigError` line, before
anything runs. :func:`decide` then reads what is on disk: a stage runs when its output is
missing, when an interrupted run left a partial one (it is resumed), or when it is stale: the
config its artifact records, or the id of a parent it records, is not what the plan would give
now. Artifacts carry that lineage themselves (:mod:`retinakit.artifacts`); the few outputs that
are not artifacts (exports, cards, figures) get the same record in ``<out_dir>/.lineage/``.
"""

from __future__ import annotations

import copy
import itertools
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retinakit.artifacts import (
    RUN_ONLY_KEYS,
    OnExisting,
    config_differences,
    file_sha256,
    read_info,
)
from retinakit.config import config_to_dict, load_config
from retinakit.errors import ConfigError, RetinakitError
from retinakit.experiments.schema import Experiment, StageSpec, did_you_mean
from retinakit.experiments.stages import StageKind

#: Where the record of outputs that are not artifacts goes, inside ``out_dir``.
LINEAGE_DIR = ".lineage"
#: The resolved experiment, beside the run: ``retinakit run <out_dir>/config.yaml`` repeats it.
RESOLVED_NAME = "config.yaml"


@dataclass
class Instance:
    """One stage of the plan (a stage of the file at one point of its grid)."""

    name: str  #: "vision", or "agent[seed=1]" for a gridded stage
    spec: StageSpec
    grid: dict[str, Any]
    config: Any  #: the kind's config dataclass, input and output paths filled in
    out: Path
    #: slot -> file (a list for a slot that takes several), None where not given
    inputs: dict[str, Any]
    #: the instances whose outputs it reads
    deps: list[str] = field(default_factory=list)
    #: named files it writes besides ``out`` (``stage:name`` in an input)
    extra: dict[str, Path] = field(default_factory=dict)
    #: the shipped artifact it made (the stage's ``reference``, grid values filled in)
    reference: str | None = None

    @property
    def kind(self) -> StageKind:
        return self.spec.kind

    def side_outputs(self) -> list[Path]:
        paths = [getattr(self.config, name) for name in self.kind.side_outputs]
        return [Path(p) for p in paths if p] + list(self.extra.values())


@dataclass
class Step:
    """What the plan does with one instance: run it (``on_existing`` says how) or skip it."""

    instance: Instance
    run: bool
    reason: str
    on_existing: OnExisting = OnExisting.RESUME


@dataclass
class Plan:
    experiment: Experiment
    instances: dict[str, Instance]  #: in an order where every input comes first

    def of_stage(self, stage: str) -> list[Instance]:
        return [i for i in self.instances.values() if i.spec.name == stage]


# ------------------------------------------------------------------------------------------
# Building the graph
# ------------------------------------------------------------------------------------------


def _instance_name(stage: str, values: dict[str, Any]) -> str:
    if not values:
        return stage
    return f"{stage}[{','.join(f'{k}={v}' for k, v in values.items())}]"


def _default_out(spec: StageSpec, values: dict[str, Any]) -> str:
    tail = "".join(f"_{k}{v}" for k, v in values.items())
    return f"{spec.name}{tail}{spec.kind.suffix}"


class _Resolver:
    """Each stage's node with every interpolation resolved, ``${grid.AXIS}`` being one
    instance's value. Nodes without grid values resolve against the file itself (resolving
    does not change it); gridded ones against one copy of it, its ``grid`` swapped per point:
    a copy of the whole file per instance was most of a large plan's building time."""

    def __init__(self, exp: Experiment) -> None:
        self.exp = exp
        self._gridded: Any = None

    def __call__(self, spec: StageSpec, values: dict[str, Any]) -> dict[str, Any]:
        from omegaconf import OmegaConf
        from omegaconf.errors import OmegaConfBaseException

        exp = self.exp
        conf = exp.conf
        if values:
            if self._gridded is None:
                self._gridded = copy.deepcopy(exp.conf)
            conf = self._gridded
            conf.grid = {**exp.grid, **values}
        try:
            node = OmegaConf.to_container(conf.stages[spec.name], resolve=True)
        except OmegaConfBaseException as exc:
            key = getattr(exc, "full_key", None) or f"stages.{spec.name}"
            raise ConfigError(f"{exp.path}: {key}: {str(exc).splitlines()[0]}") from None
        return node


def _grid_points(exp: Experiment, spec: StageSpec) -> list[dict[str, Any]]:
    axes = [exp.grid[a] for a in spec.grid]
    return [dict(zip(spec.grid, point, strict=True)) for point in itertools.product(*axes)]


def _split_ref(ref: str) -> tuple[str, dict[str, str], str]:
    """An input's reference: ``stage``, ``stage:extra`` or ``stage[axis=value,...]`` (one
    instance of a gridded stage, optionally ``:extra``) as (stage, pinned axes, extra)."""
    head, _, output = ref.partition(":")
    name, bracket, rest = head.partition("[")
    pins: dict[str, str] = {}
    if bracket:
        for pair in rest.removesuffix("]").split(","):
            axis, eq, value = pair.partition("=")
            if not eq:
                raise ConfigError(f"{ref}: expected stage[axis=value,...]")
            pins[axis.strip()] = value.strip()
    return name, pins, output


def _stage_refs(exp: Experiment, spec: StageSpec, inputs: dict[str, Any]) -> set[str]:
    refs = set()
    for value in inputs.values():
        for ref in value if isinstance(value, list) else [value]:
            name = _split_ref(str(ref))[0]
            if name in exp.stages:
                refs.add(name)
    return refs


def _order(exp: Experiment, deps: dict[str, set[str]]) -> list[str]:
    """The stages in an order where inputs come first (the file's order otherwise); a cycle is
    one line naming it."""
    order: list[str] = []
    state: dict[str, str] = {}

    def visit(name: str, path: list[str]) -> None:
        if state.get(name) == "done":
            return
        if state.get(name) == "visiting":
            cycle = path[path.index(name):] + [name]
            raise ConfigError(f"{exp.path}: stages.{name}.inputs: a cycle: "
                              f"{' -> '.join(cycle)} (a stage cannot read its own output)")
        state[name] = "visiting"
        for dep in sorted(deps[name], key=list(exp.stages).index):
            visit(dep, [*path, name])
        state[name] = "done"
        order.append(name)

    for name in exp.stages:
        visit(name, [])
    return order


def _input_files(exp: Experiment, inst_name: str, spec: StageSpec, slot: str, value: Any,
                 values: dict[str, Any], built: dict[str, list[Instance]]
                 ) -> tuple[Any, list[str]]:
    """The file(s) an input names, and the instances that write them."""
    kind_slot = spec.kind.inputs[slot]
    key = f"stages.{spec.name}.inputs.{slot}"
    files: list[Path] = []
    deps: list[str] = []
    for ref in value if isinstance(value, list) else [value]:
        ref = str(ref)
        name, pins, output = _split_ref(ref)
        colon = bool(output)
        if name in exp.stages:
            producer = exp.stages[name]
            for axis in pins:
                if axis not in producer.grid:
                    raise ConfigError(f"{exp.path}: {key}: {ref}: stage {name!r} does not "
                                      f"expand over {axis!r} (its grid: "
                                      f"{', '.join(producer.grid) or 'none'})")
            free = [a for a in producer.grid if a not in values and a not in pins]
            if free and not kind_slot.many:
                raise ConfigError(
                    f"{exp.path}: {key}: stage {name!r} expands over {', '.join(free)}, which "
                    f"{spec.name!r} does not: add {free[0]!r} to {spec.name}'s grid (this input "
                    "takes one file)")
            chosen = [inst for inst in built[name]
                      if all(str(inst.grid[a]) == v for a, v in pins.items())
                      and not any(inst.grid[a] != values[a] for a in producer.grid
                                  if a in values and a not in pins)]
            if pins and not chosen:
                axes = ", ".join(f"{a}={exp.grid[a]}" for a in producer.grid)
                raise ConfigError(f"{exp.path}: {key}: {ref}: no instance of {name!r} there "
                                  f"(its grid: {axes})")
            for inst in chosen:
                if colon:
                    if output not in inst.extra:
                        writes = ", ".join(inst.extra) or "no other file"
                        raise ConfigError(f"{exp.path}: {key}: stage {name!r} writes no "
                                          f"{output!r} (besides its out it writes: {writes})")
                    files.append(inst.extra[output])
                else:
                    files.append(inst.out)
                deps.append(inst.name)
            continue
        path = Path(ref)
        if not path.exists():
            if "/" in ref or "." in ref:
                raise ConfigError(f"{exp.path}: {key}: {ref}: no such file, and no stage of "
                                  f"that name (stages: {', '.join(exp.stages)})")
            raise ConfigError(f"{exp.path}: {key}: {did_you_mean('stage', ref, exp.stages)} "
                              "(or a file path)")
        files.append(path)
    if kind_slot.many:
        return files, deps
    return files[0], deps


def build_plan(exp: Experiment) -> Plan:
    """Resolve and check every stage of ``exp`` and order them (nothing is read or run)."""
    nodes: dict[str, list[tuple[dict[str, Any], dict[str, Any]]]] = {}
    deps: dict[str, set[str]] = {}
    resolve = _Resolver(exp)
    for name, spec in exp.stages.items():
        points = _grid_points(exp, spec)
        nodes[name] = [(values, resolve(spec, values)) for values in points]
        deps[name] = set()
        for _, node in nodes[name]:
            deps[name] |= _stage_refs(exp, spec, node.get("inputs") or {})
    built: dict[str, list[Instance]] = {}
    instances: dict[str, Instance] = {}
    outs: dict[Path, str] = {}
    for name in _order(exp, deps):
        spec = exp.stages[name]
        built[name] = []
        for values, node in nodes[name]:
            inst_name = _instance_name(name, values)
            out = exp.out_dir / str(node.get("out") or _default_out(spec, values))
            inputs: dict[str, Any] = {slot: None for slot in spec.kind.inputs}
            inst_deps: list[str] = []
            for slot, value in (node.get("inputs") or {}).items():
                inputs[slot], found = _input_files(exp, inst_name, spec, slot, value, values,
                                                   built)
                inst_deps += found
            config = dict(node.get("config") or {})
            for side in spec.kind.side_outputs:  # relative to out_dir, like out
                if config.get(side):
                    config[side] = str(exp.out_dir / str(config[side]))
            for slot, s in spec.kind.inputs.items():
                if s.field and inputs[slot] is not None:
                    config[s.field] = str(inputs[slot])
            if spec.kind.out_field:
                config[spec.kind.out_field] = str(out)
            if spec.kind.name == "card" and not config.get("name"):
                config["name"] = name
            cfg = load_config(spec.kind.config, config,
                              origin=f"{exp.path}: stages.{name}.config")
            extra = spec.kind.extra_outputs(cfg, out) if spec.kind.extra_outputs else {}
            reference = node.get("reference")
            inst = Instance(inst_name, spec, values, cfg, out, inputs, inst_deps, extra,
                            None if reference is None else str(reference))
            if spec.kind.writes_artifact:
                for path in [out, *extra.values()]:
                    if path in outs:
                        raise ConfigError(f"{exp.path}: stages.{name}.out: {path} is written "
                                          f"by {outs[path]!r} too: give each its own out")
                    outs[path] = inst_name
            built[name].append(inst)
            instances[inst_name] = inst
    return Plan(exp, instances)


# ------------------------------------------------------------------------------------------
# What must run
# ------------------------------------------------------------------------------------------


def compared_config(inst: Instance) -> dict[str, Any]:
    """The part of an instance's config that says what it makes: paths (compared through the
    parents), how it runs (threads, devices) and fields left None (the stage derives them, e.g.
    the camera size from an agent) left out."""
    kind = inst.kind
    skip = kind.path_fields() | set(kind.not_compared) | set(RUN_ONLY_KEYS)
    data = json.loads(json.dumps(config_to_dict(inst.config)))
    return {k: v for k, v in data.items() if k not in skip and v is not None}


def config_changes(recorded: dict[str, Any], inst: Instance) -> list[str]:
    """Each field on which a recorded config differs from the instance's ("epochs: 4 -> 2"),
    over the fields both have (a field a stage does not record is not its to compare)."""
    expected = compared_config(inst)
    common = [k for k in expected if k in recorded]
    return config_differences({k: recorded[k] for k in common},
                              {k: expected[k] for k in common})


def reference_changes(inst: Instance) -> list[str]:
    """How the instance's config differs from what its ``reference`` artifact records (a
    recipe must declare what the shipped artifact was made with)."""
    if inst.reference is None:
        return []
    return config_changes(read_info(inst.reference).config, inst)


def lineage_path(plan: Plan, inst: Instance) -> Path:
    return plan.experiment.out_dir / LINEAGE_DIR / f"{inst.name}.json"


class _Idents:
    """The id (artifacts) or sha256 (other files) of inputs, read once per plan."""

    def __init__(self) -> None:
        self._seen: dict[Path, str | None] = {}

    def __call__(self, path: Path, artifact: bool) -> str | None:
        path = Path(path)
        if path not in self._seen:
            ident = None
            if artifact or path.suffix == ".h5":  # e.g. a figure's image: a PNG or images.h5
                try:
                    ident = read_info(path).id
                except (RetinakitError, OSError):
                    ident = None
            if ident is None and not artifact and path.is_file():
                ident = file_sha256(path)
            self._seen[path] = ident
        return self._seen[path]


def _input_items(inst: Instance) -> list[tuple[str, Path, bool]]:
    items = []
    for slot, value in inst.inputs.items():
        for path in value if isinstance(value, list) else ([] if value is None else [value]):
            items.append((slot, Path(path), inst.kind.inputs[slot].artifact))
    return items


def lineage_record(inst: Instance, idents: _Idents | None = None) -> dict[str, Any]:
    """What the planner records for an output that is not an artifact."""
    idents = idents or _Idents()
    return {"stage": inst.name, "kind": inst.kind.name, "config": compared_config(inst),
            "parents": [{"slot": slot, "path": str(path), "id": idents(path, artifact)}
                        for slot, path, artifact in _input_items(inst)]}


def _artifact_reason(inst: Instance, idents: _Idents) -> str | None:
    """Why a finished artifact output is stale, or None when it is up to date."""
    try:
        info = read_info(inst.out)
    except RetinakitError as exc:
        return f"unreadable ({exc})"
    if not info.complete:
        return "incomplete"
    changes = config_changes(info.config, inst)
    if changes:
        more = f" (+{len(changes) - 3} more)" if len(changes) > 3 else ""
        return "config changed: " + "; ".join(changes[:3]) + more
    by_path = {str(p.get("path")): p for p in info.parents}
    for slot, path, artifact in _input_items(inst):
        if not artifact:
            if path.stat().st_mtime > inst.out.stat().st_mtime:
                return f"input {slot} ({path.name}) is newer"
            continue
        record = by_path.get(str(path.resolve()))
        if record is None:
            kind = read_info(path).kind
            same = [p for p in info.parents if p.get("kind") == kind]
            record = same[0] if len(same) == 1 else None
        if record is not None:
            if record.get("id") != idents(path, True):
                return f"parent {slot} changed ({path.name})"
        elif path.stat().st_mtime > inst.out.stat().st_mtime:
            return f"input {slot} ({path.name}) is newer"
    return None


def _lineage_reason(plan: Plan, inst: Instance, idents: _Idents) -> str | None:
    record_path = lineage_path(plan, inst)
    if not record_path.is_file():
        return "no record of how it was made"
    try:
        record = json.loads(record_path.read_text())
    except (OSError, ValueError):
        return "its record is unreadable"
    changes = config_differences(record.get("config", {}), compared_config(inst))
    if changes:
        return "config changed: " + "; ".join(changes[:3])
    now = lineage_record(inst, idents)["parents"]
    before = {(p.get("slot"), p.get("path")): p.get("id") for p in record.get("parents", [])}
    for parent in now:
        if before.get((parent["slot"], parent["path"]), "?") != parent["id"]:
            return f"parent {parent['slot']} changed ({Path(parent['path']).name})"
    return None


def _exists(path: Path) -> bool:
    return path.is_file() or (path.is_dir() and any(path.iterdir()))


def _decide_one(plan: Plan, inst: Instance, runs: set[str], idents: _Idents) -> Step:
    kind = inst.kind
    partial = kind.partial(inst.out)
    fresh = OnExisting.RESUME if kind.resumable else OnExisting.FORCE
    product = kind.product(inst.config, inst.out) if kind.product else inst.out
    if not _exists(product):
        if kind.resumable and partial.exists():
            return Step(inst, True, "interrupted: resume its partial run", OnExisting.RESUME)
        return Step(inst, True, "missing", fresh)
    redo = OnExisting.RESUME if kind.resumable and partial.exists() else OnExisting.FORCE
    ran = [d for d in inst.deps if d in runs]
    if ran:  # its inputs will be new files (some may not be there now): nothing to compare
        return Step(inst, True, f"parent {ran[0]} runs", redo)
    if kind.writes_artifact:
        reason = _artifact_reason(inst, idents)
    else:
        reason = _lineage_reason(plan, inst, idents)
    if reason is None:
        missing = [p for p in inst.side_outputs() if not p.exists()]
        if missing:
            reason = f"missing {missing[0]}"
    if reason is None:
        return Step(inst, False, "up to date")
    return Step(inst, True, reason, redo)


def decide(plan: Plan, only: Sequence[str] = ()) -> list[Step]:
    """For every instance of the plan, in order: run or skip, and why. ``only``: stage names;
    those and what they need (what is missing or stale upstream) are considered, the rest is
    skipped."""
    exp = plan.experiment
    for name in only:
        if name not in exp.stages:
            raise ConfigError(f"{exp.path}: --only: {did_you_mean('stage', name, exp.stages)}")
    wanted: set[str] | None = None
    if only:
        wanted = set()
        todo = [i.name for i in plan.instances.values() if i.spec.name in only]
        while todo:
            name = todo.pop()
            if name not in wanted:
                wanted.add(name)
                todo += plan.instances[name].deps
    idents = _Idents()
    runs: set[str] = set()
    steps = []
    for inst in plan.instances.values():
        if wanted is not None and inst.name not in wanted:
            steps.append(Step(inst, False, "not in --only"))
            continue
        step = _decide_one(plan, inst, runs, idents)
        if step.run:
            runs.add(inst.name)
        steps.append(step)
    return steps


def write_lineage(plan: Plan, inst: Instance) -> None:
    """Record how a non-artifact output was made (after it was), atomically."""
    path = lineage_path(plan, inst)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(lineage_record(inst), indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)
