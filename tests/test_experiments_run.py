"""`retinakit run` on a tiny experiment, end to end from its YAML: what runs and what is skipped
(by artifact id), the resolved config.yaml that repeats the run, a grid, SIGKILL at any moment
then run again (the same contents as the uninterrupted run), and the Ray fan-out."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from retinakit.artifacts import read_info
from retinakit_cli.main import app
from tests.kill_harness import agent_weights, assert_same_artifact, run_cli

runner = CliRunner()

#: The settings of the suite's tiny runs (tests/test_convert.py, test_agent_train.py): a
#: 300-node retina for 64x40 frames, a few dozen images, one epoch, 150 agent steps.
TINY = """
name: tiny
description: The whole pipeline at a toy size.
params:
  width: 64
  height: 40
grid:
  eval_seed: [7, 8]
stages:
  retina:
    run: retina-build
    config: {nodes: 300, iterations: 60, width: "${params.width}", height: "${params.height}"}
  images:
    run: collect
    config: {n: 24, width: "${params.width}", height: "${params.height}", renderer: tiny,
             episode_length: 3}
  cortical:
    run: convert
    inputs: {images: images, retina: retina}
    config: {scale: 1.0}
  vision:
    run: train-vision
    inputs: {data: cortical}
    config: {epochs: 1, batch_size: 8, num_threads: 1, checkpoint_minutes: 0}
  vision_eval:
    run: evaluate-vision
    inputs: {model: vision, data: cortical}
    config: {num_threads: 1}
  agent:
    run: train-agent
    config: {steps: 150, learning_starts: 100, eval_every: 150, eval_episodes: 2,
             batch_size: 16, buffer_size: 500, torch_threads: 1}
  agent_eval:
    run: evaluate-agent
    grid: [eval_seed]
    inputs: {agent: agent}
    config: {episodes: 2, seed: "${grid.eval_seed}"}
  card:
    run: card
    inputs: {artifact: agent, evaluations: [agent_eval]}
    config: {description: a tiny agent}
"""

#: What differs between two runs of the same stages besides ids and clocks: the ids of their
#: inputs (the parents' records, the data and retina ids a vision model records), a ResNet's
#: epoch times (and their sum in a vision evaluation's metrics: compared without it), an
#: agent's SB3 zip (its bytes hold clocks: its weights are compared instead).
SKIP = ("@parents", "split@data_id", "retina@retina_id", "history/seconds",
        "@training_seconds", "@metrics", "agents/seed_0@wall_s", "agents/seed_0/model",
        "agents/seed_0/best/model")


def _metrics(path: Path) -> dict:
    import h5py

    with h5py.File(path, "r") as fh:
        metrics = json.loads(fh.attrs.get("metrics", "{}"))
    metrics.pop("training_seconds", None)
    return metrics


def _ids(out_dir: Path) -> dict[str, str]:
    return {p.name: read_info(p).id for p in sorted(out_dir.glob("*.h5"))}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny experiment's file and a finished, uninterrupted run of it."""
    folder = tmp_path_factory.mktemp("tiny")
    exp = folder / "tiny.yaml"
    exp.write_text(TINY)
    out = folder / "run"
    res = runner.invoke(app, ["run", str(exp), "-p", f"out_dir={out}"])
    assert res.exit_code == 0, res.output
    return exp, out, res.output


def test_runs_end_to_end_from_its_yaml(tiny):
    _, out, output = tiny
    names = {"retina.h5", "images.h5", "cortical.h5", "vision.h5", "vision_eval.h5",
             "agent.h5", "agent_eval_eval_seed7.h5", "agent_eval_eval_seed8.h5"}
    assert names <= set(_ids(out))
    assert (out / "card" / "card" / "README.md").is_file()  # the zoo entry with its card
    assert read_info(out / "agent_eval_eval_seed8.h5").config["seed"] == 8  # the grid
    assert "9 stages run" in output and "agent_eval[eval_seed=7]" in output
    assert "reward" in output and "mean error" in output  # the evaluations, at the end


@pytest.mark.integration  # a whole experiment killed and rerun many times: make test-integration
def test_sigkill_at_any_moment_then_run_again_gives_the_uninterrupted_contents(tiny, tmp_path):
    exp, reference, _ = tiny
    out = tmp_path / "run"
    argv = ["run", str(exp), "-p", f"out_dir={out}"]
    # killed in collect's blocks, as a finished file is closed and not yet renamed, and in the
    # agent's checkpoint swap, each run going on from where the one before stopped
    for point in ("checkpoint:2", "rename:3", "agent-checkpoint:1"):
        run = run_cli(argv, kill_at=point, cwd=tmp_path)
        assert run.exitcode == -9, f"{point}: {run.exitcode}\n{run.output}"
    run = run_cli(argv, cwd=tmp_path)
    assert run.exitcode == 0, run.output
    finished = _ids(out)
    assert set(finished) == set(_ids(reference))
    for name in finished:
        assert_same_artifact(reference / name, reference, out / name, out, SKIP)
        assert _metrics(reference / name) == _metrics(out / name)
    assert agent_weights(reference / "agent.h5") == agent_weights(out / "agent.h5")


# last: it changes the module's run
def test_its_config_yaml_repeats_the_run_and_one_change_reruns_only_what_depends(tiny):
    _, out, _ = tiny
    before = _ids(out)
    res = runner.invoke(app, ["run", str(out / "config.yaml")])
    assert res.exit_code == 0, res.output
    assert "0 stages run" in res.output and _ids(out) == before

    change = ["-p", "stages.vision.config.epochs=2"]
    res = runner.invoke(app, ["run", str(out / "config.yaml"), *change, "--dry-run"])
    assert res.exit_code == 0, res.output
    assert "config changed: epochs: 1 -> 2" in res.output
    assert "parent vision runs" in res.output and _ids(out) == before  # dry: nothing ran
    res = runner.invoke(app, ["run", str(out / "config.yaml"), *change, "--dry-run",
                              "--only", "agent_eval"])
    lines = {line.split()[1]: line.split()[0] for line in res.output.splitlines()[1:]}
    assert lines["vision"] == "skip" and lines["agent_eval[eval_seed=7]"] == "skip"
    res = runner.invoke(app, ["run", str(out / "config.yaml"), *change])
    assert res.exit_code == 0, res.output
    after = _ids(out)
    changed = {name for name in before if before[name] != after[name]}
    assert changed == {"vision.h5", "vision_eval.h5"}
    assert read_info(out / "vision.h5").config["epochs"] == 2
    # the resolved file now holds the change: run again, nothing to do
    res = runner.invoke(app, ["run", str(out / "config.yaml")])
    assert "0 stages run" in res.output and _ids(out) == after


def test_a_partial_run_of_other_options_is_started_again(tmp_path):
    exp = tmp_path / "images.yaml"
    exp.write_text(textwrap.dedent("""
        description: images only
        stages:
          images:
            run: collect
            config: {n: 12, width: 64, height: 40, renderer: tiny, episode_length: 3}
        """))
    argv = ["run", str(exp), "-p", f"out_dir={tmp_path / 'run'}"]
    run = run_cli([*argv, "-p", "stages.images.config.seed=1"], kill_at="checkpoint:3",
                  cwd=tmp_path)
    assert run.exitcode == -9 and (tmp_path / "run" / "images.h5.partial").exists()
    run = run_cli([*argv, "-p", "stages.images.config.seed=2"], cwd=tmp_path)
    assert run.exitcode == 0, run.output
    assert "started with other options; starting again" in run.output
    assert read_info(tmp_path / "run" / "images.h5").config["seed"] == 2
