"""Every experiment file in experiments/ is a valid plan: its keys, stage kinds, inputs and each
stage's config (checked against the kind's config dataclass) resolve without running anything.
Files other helpers add are covered as they land."""

from __future__ import annotations

from pathlib import Path

import pytest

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
