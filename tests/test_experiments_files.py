"""Every experiment file in experiments/ is a valid plan: its keys, stage kinds, inputs and each
stage's config (checked against the kind's config dataclass) resolve without running anything.
Files other helpers add are covered as they land."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from retinakit.errors import ConfigError
from retinakit.experiments import build_plan, decide, load_experiment

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "experiments").glob("*.yaml"))


def test_the_folder_holds_the_demo():
    assert ROOT / "experiments" / "demo.yaml" in FILES


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_experiment_file_validates_without_running(path, monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT)  # inputs name repository files (model_cards/...) from the root
    exp = load_experiment(path.relative_to(ROOT), [f"out_dir={tmp_path / 'run'}"])
    assert exp.description, f"{path.name}: say in description what it reproduces"
    plan = build_plan(exp)
    assert plan.instances
    steps = decide(plan)  # reads nothing but what is in out_dir: all missing
    assert all(s.run and s.reason == "missing" for s in steps)
    assert not (tmp_path / "run").exists()  # nothing was written


def test_the_docs_example_validates(tmp_path):
    page = (ROOT / "docs" / "concepts" / "experiments.md").read_text()
    example = page.split("```yaml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "tiny.yaml"
    path.write_text(example)
    plan = build_plan(load_experiment(path, [f"out_dir={tmp_path / 'run'}"]))
    assert "agent_eval[eval_seed=8]" in plan.instances


PINNED = """
out_dir: {out}
grid:
  seed: [0, 1, 2]
stages:
  agent:
    run: train-agent
    grid: [seed]
    config: {{seeds: ["${{grid.seed}}"], steps: 300}}
  tablev:
    run: evaluate-agent
    grid: [seed]
    inputs: {{agent: agent}}
  card:
    run: card
    inputs: {{artifact: "agent[seed=1]", evaluations: ["tablev[seed=1]"]}}
"""


def test_an_input_can_name_one_instance_of_a_gridded_stage(tmp_path):
    path = tmp_path / "pinned.yaml"
    path.write_text(PINNED.format(out=tmp_path / "run"))
    plan = build_plan(load_experiment(path))
    card = plan.instances["card"]
    one = plan.instances["agent[seed=1]"]
    assert card.inputs["artifact"] == one.out
    assert card.inputs["evaluations"] == [plan.instances["tablev[seed=1]"].out]
    assert sorted(card.deps) == ["agent[seed=1]", "tablev[seed=1]"]
    for bad, message in (("agent[seed=7]", "no instance of 'agent'"),
                         ("agent[algo=sac]", "does not expand over 'algo'"),
                         ("agent[seed]", "expected stage[axis=value")):
        path.write_text(PINNED.format(out=tmp_path / "run").replace('"agent[seed=1]"',
                                                                    f'"{bad}"'))
        with pytest.raises(ConfigError, match=re.escape(message)):
            build_plan(load_experiment(path))
