"""`retinakit run --backend ray`: the stages whose inputs are ready run at once, each a Ray task
on the suite's local cluster, and write what a local run writes."""

from __future__ import annotations

import textwrap

import pytest

from retinakit.artifacts import read_info
from retinakit.experiments import build_plan, decide, load_experiment, run_plan
from tests.kill_harness import assert_same_artifact

pytestmark = pytest.mark.integration  # make test-integration (.ci/run's second step)

#: Two independent stages (the retina, the images), then one that reads both.
EXPERIMENT = """
description: a retina and images at once, then their cortical images
stages:
  retina:
    run: retina-build
    config: {nodes: 300, iterations: 60, width: 64, height: 40}
  images:
    run: collect
    config: {n: 6, width: 64, height: 40, renderer: tiny, episode_length: 3}
  cortical:
    run: convert
    inputs: {images: images, retina: retina}
"""


def _run(tmp_path, name, backend):
    path = tmp_path / "exp.yaml"
    path.write_text(textwrap.dedent(EXPERIMENT))
    plan = build_plan(load_experiment(path, [f"out_dir={tmp_path / name}"]))
    ran = run_plan(plan, decide(plan), backend=backend)
    return plan, ran


def test_independent_stages_fan_out_over_ray(ray_cluster, tmp_path):
    plan, ran = _run(tmp_path, "ray", "ray")
    assert [s.instance.name for s in ran] == ["retina", "images", "cortical"]
    _, _ = _run(tmp_path, "local", "local")
    out = plan.experiment.out_dir
    assert read_info(out / "cortical.h5").config["backend"] == "local"  # its own work, in a task
    for name in ("retina.h5", "images.h5", "cortical.h5"):
        assert_same_artifact(tmp_path / "local" / name, tmp_path / "local", out / name, out,
                             ("@parents",))
    assert not any(s.run for s in decide(build_plan(plan.experiment)))  # all up to date
