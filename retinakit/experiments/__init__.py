"""Experiments as config files: ``retinakit run EXP.yaml`` runs only what is missing or stale.

The layout reads stages -> experiments -> CLI: :mod:`~retinakit.experiments.stages` maps each
stage kind to its config dataclass and library function, :mod:`~retinakit.experiments.schema`
loads and checks an experiment file, :mod:`~retinakit.experiments.plan` builds the graph over
artifacts and decides what runs from the lineage every artifact records, and
:mod:`~retinakit.experiments.runner` runs it (locally, or fanned out over Ray).

    exp = load_experiment("experiments/demo.yaml", ["params.n=100"])
    plan = build_plan(exp)
    steps = decide(plan)
    run_plan(plan, steps)
"""

from retinakit.experiments.plan import Plan, Step, build_plan, decide
from retinakit.experiments.runner import run_plan
from retinakit.experiments.schema import Experiment, load_experiment

__all__ = ["Experiment", "Plan", "Step", "build_plan", "decide", "load_experiment", "run_plan"]
