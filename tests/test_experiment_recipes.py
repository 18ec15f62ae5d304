"""The experiment files are true recipes: for every shipped zoo model and every artifact the
report (RESULTS.md) reads, an experiment declares the stage that made it (its ``reference``), and
the config that stage resolves to is the one the artifact records, field by field. Nothing is
run: each artifact's recorded config is read with the project's own reader
(:func:`retinakit.artifacts.read_info`), compared by the planner's own rule
(:func:`retinakit.experiments.plan.config_changes`: run-only keys, paths and how-it-runs fields
aside)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import h5py
import pytest

from retinakit.artifacts import RUN_ONLY_KEYS, read_info
from retinakit.experiments import build_plan, load_experiment
from retinakit.experiments.plan import compared_config, config_changes
from retinakit.sim.centre import LEGACY_LABEL_CENTRE

ROOT = Path(__file__).resolve().parents[1]
#: The experiments behind RESULTS.md and the zoo.
RECIPES = ("table5", "fig8", "paper_camera", "why_retina", "any_object", "tracking", "algos")

#: What the code did before an option existed, where that is not the option's default today:
#: an artifact that records no such key was made so, and its stage must say so (each is said
#: in its experiment file too). Every other option an artifact does not record is one whose
#: default is the behaviour from before it (CONTRIBUTING: an option's "off" value is left out
#: of the stored config).
UNRECORDED = {
    # the label of an object's centre before issue #58: its bounding box's
    "label_centre": LEGACY_LABEL_CENTRE,
    # train-agent before its --update option (ddpg_dynamics): SB3's own DDPG update
    "update": "sb3",
}
#: Files the report reads that no stage kind makes (no config recorded): what makes them.
NOT_STAGES = {
    "results/paper.json": "the paper's own Table V",
    "results/anyobject/centre_probe.json": "a probe (git: scripts/anyobject_centre_probe.py)",
    "results/anyobject/stereo_probe.json": "a probe (git: scripts/anyobject_stereo_probe.py)",
    "results/batchnorm_lag/resnet128_lr0.01.json": "a probe (git: scripts/batchnorm_lag.py)",
    "results/tracking/bench_loop.json": "retinakit bench loop --steps 60 --json",
    "results/why_retina/costs.json": "python -m retinakit.report.why_retina costs",
    "results/why_retina/examples.h5": "python -m retinakit.report.why_retina examples",
}


def _recorded(path: str) -> tuple[dict[str, Any], str]:
    """(config, id) an artifact records; a results/fig8 training record (JSON) keeps the
    agent's config and id (retinakit.report.fig8.extract)."""
    if path.endswith(".json"):
        record = json.loads((ROOT / path).read_text())
        return record["config"], record["id"]
    info = read_info(ROOT / path)
    return info.config, info.id


@pytest.fixture(scope="module")
def plans():
    """Every recipe's plan and, per instance with a reference, (instance, reference)."""
    import os

    cwd = os.getcwd()
    os.chdir(ROOT)  # inputs name repository files (model_cards/...) from the root
    try:
        found = {}
        for name in RECIPES:
            exp = load_experiment(Path("experiments") / f"{name}.yaml")
            plan = build_plan(exp)
            # the planner's own resolution of each stage's reference (grid values filled in)
            refs = [(inst, inst.reference) for inst in plan.instances.values()]
            found[name] = (exp, plan, [(i, r) for i, r in refs if r])
        return found
    finally:
        os.chdir(cwd)


@pytest.mark.parametrize("name", RECIPES)
def test_each_stage_declares_the_config_its_shipped_artifact_records(name, plans):
    _, _, refs = plans[name]
    assert refs, f"{name}: no stage names the shipped artifact it made"
    for inst, ref in refs:
        assert (ROOT / ref).is_file(), f"{name}: {inst.name}: reference {ref}: no such file"
        recorded, _ = _recorded(ref)
        assert config_changes(recorded, inst) == [], f"{name}: {inst.name} vs {ref}"
        # every recorded key still means something today (else the recipe cannot say it)
        fields = {f.name for f in dataclasses.fields(inst.kind.config)}
        stale = sorted(set(recorded) - fields - set(RUN_ONLY_KEYS))
        assert stale == [], f"{name}: {ref} records {stale}, not {inst.kind.config.__name__} fields"
        # a setting the artifact does not record (newer than it) is what the code did before
        # the option existed
        defaults = {**_defaults(inst.kind.config), **UNRECORDED}
        for key, value in compared_config(inst).items():
            if key not in recorded:
                assert value == defaults.get(key), (
                    f"{name}: {inst.name} sets {key}={value!r}; {ref} records no {key}, so it "
                    f"was made with {defaults.get(key)!r}")


def _defaults(cls: type) -> dict[str, Any]:
    """A config dataclass's defaults as its artifacts would record them (JSON values)."""
    found = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            found[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            found[f.name] = f.default_factory()
    return json.loads(json.dumps(found))


def _referenced(plans) -> tuple[set[str], set[str]]:
    paths, ids = set(), set()
    for _, _, refs in plans.values():
        for _, ref in refs:
            paths.add(ref)
            ids.add(_recorded(ref)[1])
    return paths, ids


def test_every_zoo_model_is_an_output_of_an_experiment(plans):
    """Each zoo entry is a card stage of one experiment, its model that stage's artifact (a
    stage whose reference is the zoo's checkpoint), with the zoo's description."""
    zoo = json.loads((ROOT / "model_cards" / "zoo.json").read_text())["models"]
    paths, _ = _referenced(plans)
    cards = {inst.spec.name: inst for _, plan, _ in plans.values()
             for inst in plan.instances.values() if inst.kind.name == "card"}
    for entry in zoo:
        checkpoint = f"model_cards/{entry['checkpoint']}"
        assert checkpoint in paths, f"zoo {entry['name']}: no stage names {checkpoint}"
        card = cards.get(entry["name"])
        assert card is not None, f"zoo {entry['name']}: no card stage of that name"
        assert card.config.description == entry["description"], entry["name"]
        made = {r for _, _, refs in plans.values() for i, r in refs
                if str(i.out) == str(card.inputs["artifact"])}
        assert made == {checkpoint}, f"card {entry['name']} takes another stage's model"
    assert sorted(cards) == sorted(e["name"] for e in zoo)


def test_every_artifact_the_report_reads_is_made_by_an_experiment(plans, monkeypatch):
    """Every file RESULTS.md's tables are printed from is a stage's reference (or the same
    artifact, by id, as one: the zoo's copy of a model, its training record), or one of the
    few files no stage kind makes."""
    from retinakit.report import ReportConfig, report

    read: set[str] = set()
    open_h5, read_text = h5py.File.__init__, Path.read_text

    def note(path: Any) -> None:
        if isinstance(path, (str, Path)):
            resolved = Path(path).resolve()
            if resolved.is_relative_to(ROOT) and resolved.suffix in (".h5", ".json"):
                read.add(str(resolved.relative_to(ROOT)))

    def h5_init(self, name, *args, **kwargs):
        note(name)
        return open_h5(self, name, *args, **kwargs)

    def text(self, *args, **kwargs):
        note(self)
        return read_text(self, *args, **kwargs)

    monkeypatch.setattr(h5py.File, "__init__", h5_init)
    monkeypatch.setattr(Path, "read_text", text)
    report(ReportConfig(mode="print", sections=["summary", "table5", "fig8", "paper_camera",
                                                 "why_retina", "any_object", "tracking"]))
    monkeypatch.undo()
    read.discard("model_cards/zoo.json")
    assert len(read) > 100
    paths, ids = _referenced(plans)
    unmade = []
    for path in sorted(read - paths - set(NOT_STAGES)):
        if _recorded(path)[1] not in ids:
            unmade.append(path)
    assert unmade == [], f"read by the report, made by no experiment stage: {unmade}"
    assert set(NOT_STAGES) <= read, "NOT_STAGES names a file the report no longer reads"
