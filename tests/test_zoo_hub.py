"""``zoo push`` writes a Hugging Face model folder that ``zoo get`` loads back, offline."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
import torch
import yaml
from huggingface_hub import ModelCard, metadata_load
from safetensors.torch import load_file
from typer.testing import CliRunner

from retinakit.agent import EvaluateAgentConfig, evaluate_agent
from retinakit.agent import load as load_agent
from retinakit.agent.actor import actor_module
from retinakit.artifacts import file_sha256, read_info
from retinakit.errors import ConfigError
from retinakit.zoo.hub import fetch_model, push_model
from retinakit.zoo.registry import list_models, zoo_dir
from retinakit_cli.main import app
from tests.cli_entry import COMMAND

torch.set_num_threads(1)
runner = CliRunner()
ENTRIES = {e.name: e for e in list_models()}


def test_push_get_evaluate_round_trip(tmp_path):
    pushed = tmp_path / "hub" / "ddpg_dynamics"
    result = runner.invoke(app, ["zoo", "push", "ddpg_dynamics", "--to", str(pushed)])
    assert result.exit_code == 0, result.output
    for name in ("README.md", "results.json", "config.yml", "model.safetensors",
                 "ddpg_dynamics.h5"):
        assert (pushed / name).is_file(), name
    entry = ENTRIES["ddpg_dynamics"]

    # README.md: huggingface_hub reads its metadata and model-index back
    meta = metadata_load(pushed / "README.md")
    assert meta["library_name"] == "retinakit" and "reinforcement-learning" in meta["tags"]
    assert meta["retinakit"]["sha256"] == file_sha256(pushed / "ddpg_dynamics.h5")
    (index,) = meta["model-index"]
    assert index["name"] == "ddpg_dynamics"
    metrics = {m["type"]: m["value"] for m in index["results"][0]["metrics"]}
    mean, std = entry.metrics["mean_reward"], entry.metrics["mean_reward_std"]
    assert metrics["mean_reward"] == f"{mean:.4g} +/- {std:.4g}"  # the RL zoo's form
    assert metrics["success_rate"] == entry.metrics["success_rate"]
    card = ModelCard.load(pushed / "README.md")
    assert card.data.eval_results[0].metric_value == f"{mean:.4g} +/- {std:.4g}"
    assert card.data.eval_results[0].task_type == "reinforcement-learning"
    assert "# ddpg_dynamics" in card.text and "## How to reproduce" in card.text

    results = json.loads((pushed / "results.json").read_text())
    assert results["mean_reward"] == entry.metrics["mean_reward"]
    assert results["std_reward"] == entry.metrics["mean_reward_std"]
    assert results["is_deterministic"] is True and results["n_eval_episodes"] == 100
    assert results["eval_datetime"].startswith("2026-")
    shipped = zoo_dir() / entry.checkpoint
    assert yaml.safe_load((pushed / "config.yml").read_text()) == read_info(shipped).config
    # the safetensors weights are the exported actor's (normaliser folded in)
    tensors = load_file(pushed / "model.safetensors")
    module, _ = actor_module(shipped)
    for key, value in module.state_dict().items():
        assert torch.equal(tensors[key], value), key
    # written with the user's usual permissions (the umask's), not a temporary file's 0600
    mask = os.umask(0)
    os.umask(mask)
    assert (pushed / "model.safetensors").stat().st_mode & 0o777 == 0o666 & ~mask

    # zoo get from the folder, then evaluate: the same episodes as the shipped file
    got = tmp_path / "models"
    result = runner.invoke(app, ["zoo", "get", str(pushed), "--out", str(got)])
    assert result.exit_code == 0, result.output
    assert (got / "ddpg_dynamics.h5").read_bytes() == shipped.read_bytes()
    assert (got / "ddpg_dynamics.md").is_file()
    runs = [evaluate_agent(EvaluateAgentConfig(agent=str(p), episodes=3), show_progress=False)
            for p in (got / "ddpg_dynamics.h5", shipped)]
    np.testing.assert_array_equal(runs[0].episode_rewards, runs[1].episode_rewards)


def test_a_vision_model_pushes_its_network(tmp_path):
    from retinakit.vision import load

    entry = ENTRIES["resnet64_downscale"]
    result = push_model("resnet64_downscale", tmp_path / "v")
    meta = metadata_load(result.folder / "README.md")
    metrics = {m["type"]: m["value"] for m in meta["model-index"][0]["results"][0]["metrics"]}
    assert metrics["mae"] == entry.metrics["mae"]
    results = json.loads((result.folder / "results.json").read_text())
    assert results["mae"] == entry.metrics["mae"] and results["n_eval_images"] == 600
    net = load(result.folder / "resnet64_downscale.h5").net
    tensors = load_file(result.folder / "model.safetensors")
    assert set(tensors) == set(net.state_dict())


def test_get_checks_the_sha256_and_says_what_is_wrong_in_one_line(tmp_path):
    pushed = push_model("ddpg_dynamics", tmp_path / "p").folder
    with open(pushed / "ddpg_dynamics.h5", "r+b") as fh:
        fh.seek(-1, os.SEEK_END)
        last = fh.read(1)
        fh.seek(-1, os.SEEK_END)
        fh.write(bytes([last[0] ^ 1]))
    with pytest.raises(ConfigError, match="differs from the .* its card records"):
        fetch_model(str(pushed), tmp_path / "out")
    with pytest.raises(ConfigError, match="needs --revision"):
        fetch_model("someone/some-model", tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no README.md"):
        fetch_model(str(tmp_path / "empty"), tmp_path / "out")


def test_get_of_a_hub_repo_with_no_network_fails_in_one_line(tmp_path):
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf")}
    proc = subprocess.run(
        [*COMMAND, "zoo", "get", "someone/some-model", "--revision", "0" * 40, "--out",
         str(tmp_path / "m")], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "cannot fetch README.md of someone/some-model@" in proc.stderr + proc.stdout
    # the shipped zoo works the same with no network
    proc = subprocess.run([*COMMAND, "zoo", "get", "ddpg_dynamics", "--out", str(tmp_path / "m")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert load_agent(tmp_path / "m" / "ddpg_dynamics.h5").obs_dim == 4


def test_push_of_an_agent_file_is_inference_only_unless_asked(tmp_path):
    from retinakit.agent import TrainAgentConfig, train_agent
    from retinakit.agent.evaluate import write_agent_evaluation

    cfg = TrainAgentConfig(steps=150, learning_starts=100, eval_every=150, eval_episodes=1,
                           buffer_size=300, batch_size=16)
    path = train_agent(cfg, tmp_path / "a.h5", show_progress=False, plot=False).path
    ev_cfg = EvaluateAgentConfig(agent=str(path), episodes=2)
    evaluation = write_agent_evaluation(ev_cfg, evaluate_agent(ev_cfg, show_progress=False),
                                        tmp_path / "e.h5")
    slim = push_model(str(path), tmp_path / "slim", evaluations=[evaluation]).folder
    full = push_model(str(path), tmp_path / "full", with_training_state=True).folder
    assert (slim / "a.h5").stat().st_size < (full / "a.h5").stat().st_size
    results = json.loads((slim / "results.json").read_text())
    assert results["n_eval_episodes"] == 2
    assert results["evaluation_id"] == read_info(evaluation, "evaluation").id
    assert json.loads((full / "results.json").read_text()) == {}
    states = np.random.default_rng(0).normal(size=(8, 4)).astype(np.float32)
    np.testing.assert_array_equal(load_agent(slim / "a.h5").predict(states)[0],
                                  load_agent(path).predict(states)[0])
    # a zoo entry: its card's evaluation gives results.json; its replay video goes along
    from retinakit.zoo.registry import add_model

    add_model("tiny", path, [evaluation], root=tmp_path / "zoo")
    (tmp_path / "zoo" / "tiny" / "replay.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")
    pushed = push_model("tiny", tmp_path / "tiny", root=tmp_path / "zoo")
    assert (tmp_path / "tiny" / "replay.mp4") in pushed.files
    assert json.loads((tmp_path / "tiny" / "results.json").read_text()) == results


def test_push_of_an_unknown_model_is_one_line(tmp_path):
    result = runner.invoke(app, ["zoo", "push", "no_such_model", "--to", str(tmp_path)])
    assert result.exit_code != 0 and "neither a zoo model" in result.output
