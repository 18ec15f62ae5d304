"""The "Why a retina" report reads every locator seed's files where experiments/why_retina.yaml
writes them, and says a margin is within the seeds' spread only when their ranges overlap."""

from __future__ import annotations

from pathlib import Path

from retinakit.experiments import build_plan, load_experiment
from retinakit.report import why_retina

ROOT = Path(__file__).resolve().parents[1]


def test_each_seeds_file_is_the_one_its_stage_writes(monkeypatch):
    monkeypatch.chdir(ROOT)  # inputs name repository files (model_cards/...) from the root
    exp = load_experiment(Path("experiments") / "why_retina.yaml")
    plan = build_plan(exp)
    checked = 0
    for inst in plan.instances.values():
        stage, _, kind = inst.spec.name.partition("_")
        kind = kind.removesuffix("_seed")
        if stage not in ("vision", "tablev") or not inst.reference:
            continue
        expected = why_retina.seed_file(inst.grid["task"], stage, kind,
                                        inst.grid.get("seed", 0)).relative_to(ROOT)
        assert inst.reference == str(expected), inst.name
        checked += 1
    # each task's vision and Table V (3 front ends and the retina's looks) at 3 seeds
    assert checked == 3 * 3 * (3 + 4)


def test_a_margin_is_apart_only_when_the_seeds_ranges_do_not_overlap():
    apart = why_retina._apart
    assert apart({0: 0.07, 1: 0.08}, {0: 0.10, 1: 0.11}) == "every seed apart"
    assert apart({0: -0.5, 1: -0.6}, {0: -0.9, 1: -0.8}, lower=False) == "every seed apart"
    # overlapping ranges, but ahead seed by seed (each seed: the same held-out episodes)
    paired = apart({0: 0.07, 1: 0.10}, {0: 0.09, 1: 0.12})
    assert "overlap" in paired and "ahead at each of the 2 seeds" in paired
    assert "ahead at 1 of 2 seeds" in apart({0: 0.07, 1: 0.12}, {0: 0.09, 1: 0.10})
    assert apart({0: 0.07}, {0: 0.10, 1: 0.11}) == ""  # one seed: nothing to compare
    assert why_retina.spread([1.0, 2.0, 3.0]) == "2.0000 ± 0.8165"
