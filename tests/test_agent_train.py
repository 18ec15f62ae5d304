"""Tests of `train-agent`: learning on the real environment, resume, feature states, bad options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.agent import TrainAgentConfig, load, make_state_env, mean_episode_reward, read_curve
from retinakit.agent.artifact import read_diagnostics
from retinakit.agent.diagnostics import COLUMNS
from retinakit.agent.train import EVAL_SEED, checkpoint_dir, curve_plot_path, train_agent
from retinakit.artifacts import (
    ArtifactWriter,
    append_rows,
    create_rows,
    open_artifact,
    parent_record,
    read_info,
)
from retinakit.errors import ConfigError
from retinakit.progress import Interrupted
from retinakit.sim import HandEyeConfig, make_env
from retinakit_cli.main import app

torch.set_num_threads(1)
runner = CliRunner()

#: Tiny camera images for the vision pieces (the retina's lens covers them).
TINY = (64, 40)


def tiny_config(**kw) -> TrainAgentConfig:
    """A short dynamics run: small buffer, batch and evaluation."""
    args = dict(
        steps=400,
        learning_starts=100,
        eval_every=200,
        eval_episodes=3,
        buffer_size=1000,
        batch_size=32,
    )
    args.update(kw)
    return TrainAgentConfig(**args)


def build_tiny_vision(folder: Path, n_images: int = 48, seed: int = 0) -> Path:
    """A real (tiny) vision_model: SSNN retina -> env images -> cortical artifact -> 1 epoch."""
    from retinakit.retina import Retina, SSNNConfig, generate_ssnn
    from retinakit.vision import train_vision
    from tests.test_vision_train import tiny_config

    folder.mkdir(parents=True, exist_ok=True)
    retina = Retina.build(
        generate_ssnn(SSNNConfig(nodes=300, iterations=200, seed=seed)), image_size=TINY
    )
    retina_path = retina.save(folder / "retina.h5")
    env = make_env(HandEyeConfig(width=TINY[0], height=TINY[1], observation="image"))
    rng = np.random.default_rng(seed)
    images, uv, episode = [], [], []
    for i in range(n_images // 4):
        obs, info = env.reset(seed=seed * 1000 + i)
        for _ in range(4):
            images.append(obs["image"])
            uv.append(info["oracle_uv"])
            episode.append(i)
            obs, _, _, _, info = env.step(rng.uniform(-0.5, 0.5, 2).astype(np.float32))
    env.close()
    frames = np.stack(images)
    # batches of 16, as `convert` does (a batch of 48 RGB images exceeds OpenCV's channel limit)
    cortical = np.concatenate(
        [
            np.asarray(retina.to_cortical(frames[i : i + 16]), np.uint8)
            for i in range(0, len(frames), 16)
        ]
    )
    data = folder / "cortical.h5"
    with ArtifactWriter(
        data,
        "cortical",
        config={"transform": "retina"},
        seed=seed,
        parents=[parent_record(retina_path)],
    ) as writer:
        f = writer.file
        append_rows(create_rows(f, "cortical", cortical.shape[1:], "uint8"), cortical)
        labels = f.create_group("labels")
        append_rows(
            create_rows(labels, "target_uv", (2,), "float32"),
            np.clip(np.asarray(uv, np.float32), -1, 1),
        )
        append_rows(create_rows(labels, "episode", (), "int32"), np.asarray(episode, np.int32))
        append_rows(
            create_rows(labels, "step", (), "int32"), np.arange(len(episode), dtype=np.int32) % 4
        )
        f.attrs.update(
            transform="retina", rows_done=len(images), image_width=TINY[0], image_height=TINY[1]
        )
    cfg = tiny_config(data, folder / "vision.h5", arch="resnet64", epochs=1)
    return train_vision(cfg, show_progress=False).path


@pytest.fixture(scope="module")
def tiny_vision(tmp_path_factory) -> Path:
    return build_tiny_vision(tmp_path_factory.mktemp("agent_vision"))


@pytest.mark.integration  # an agent trained until it learns: make test-integration
def test_short_dynamics_training_beats_a_random_policy(tmp_path):
    cfg = TrainAgentConfig(
        steps=2000,
        learning_starts=300,
        eval_every=1000,
        eval_episodes=20,
        buffer_size=5000,
        batch_size=64,
    )
    out = tmp_path / "agent.h5"
    result = train_agent(cfg, out, show_progress=False)
    env = make_state_env("dynamics", "oracle")
    rng = np.random.default_rng(0)
    random_reward = mean_episode_reward(env, lambda obs: rng.uniform(-1, 1, 2), 20, EVAL_SEED)
    still_reward = mean_episode_reward(env, lambda obs: np.zeros(2), 20, EVAL_SEED)
    agent = load(out)
    trained_reward = mean_episode_reward(env, agent.act, 20, EVAL_SEED)
    env.close()
    assert trained_reward == pytest.approx(result.rewards[0, -1], abs=1e-5)  # same episodes
    assert trained_reward > random_reward + 1.5, (trained_reward, random_reward)
    assert trained_reward > still_reward + 1.0, (trained_reward, still_reward)
    # The artifact: curve, statistics, config; the PNG next to it; no checkpoint left.
    info = read_info(out, "agent")
    assert info.config["steps"] == 2000 and info.seed == 0 and info.parents == []
    curve = read_curve(out)
    np.testing.assert_array_equal(curve["steps"], [0, 1000, 2000])
    assert curve["rewards"].shape == (1, 3)
    with open_artifact(out, "agent") as fh:
        assert fh.attrs["state"] == "dynamics" and fh.attrs["obs_dim"] == 4
        assert fh["agents/seed_0/model"].dtype == np.uint8
        np.testing.assert_array_equal(fh["agents/seed_0/normaliser/mask"][()], [True] * 4)
        assert fh["agents/seed_0/normaliser"].attrs["count"] > 2000
    assert agent.normaliser.count > 2000
    assert curve_plot_path(out).exists() and not checkpoint_dir(out).exists()


def test_same_seed_same_agent(tmp_path):
    a = train_agent(tiny_config(steps=200, eval_every=200), tmp_path / "a.h5", show_progress=False)
    b = train_agent(tiny_config(steps=200, eval_every=200), tmp_path / "b.h5", show_progress=False)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    obs = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)
    np.testing.assert_array_equal(load(a.path).predict(obs)[0], load(b.path).predict(obs)[0])


def train_interrupted_at_evaluation(cfg, out, monkeypatch, evaluation: int = 2) -> None:
    """Run ``train_agent`` and interrupt it at its ``evaluation``-th evaluation (the first is
    at step 0), as a SIGTERM mid-run would."""
    import retinakit.agent.train as train_module

    original = train_module.episodes_summary
    calls = {"n": 0}

    def interrupting(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == evaluation:
            raise Interrupted()
        return original(*args, **kwargs)

    monkeypatch.setattr(train_module, "episodes_summary", interrupting)
    with pytest.raises(KeyboardInterrupt):
        train_agent(cfg, out, show_progress=False)
    monkeypatch.undo()


def test_resume_continues_from_the_checkpoint(tmp_path, monkeypatch, capsys):
    import retinakit.agent.train as train_module
    from retinakit.errors import ArtifactError
    from tests.kill_harness import agent_weights

    out = tmp_path / "agent.h5"
    cfg = tiny_config()
    train_interrupted_at_evaluation(cfg, out, monkeypatch)  # at step 200
    folder = checkpoint_dir(out) / "seed_0"
    state = json.loads((folder / "state.json").read_text())
    assert state["steps_done"] == 200 and state["curve_steps"] == [0] and not state["finished"]
    assert (folder / "replay_buffer.pkl").exists() and not out.exists()

    # a run without --resume would throw the checkpoint away: refused, naming what it holds
    with pytest.raises(ArtifactError, match=r"agent.h5.checkpoint holds seed 0 at step 200 of "
                                            r"400: --resume finishes it, --restart discards it"):
        train_agent(cfg, out, show_progress=False)
    assert (folder / "state.json").read_text() == json.dumps(state)
    with pytest.raises(ConfigError, match=r"started with other options \(steps: 400 -> 600\)"):
        train_agent(tiny_config(steps=600), out, resume=True, show_progress=False)
    capsys.readouterr()

    def no_new_model(*args, **kwargs):
        raise AssertionError("the resume started a new model instead of the checkpoint's")

    monkeypatch.setattr(train_module, "_new_model", no_new_model)
    result = train_agent(cfg, out, resume=True, show_progress=False)
    monkeypatch.undo()
    assert f"seed 0: resuming {folder} at step 200 of 400" in capsys.readouterr().err
    np.testing.assert_array_equal(result.steps, [0, 200, 400])  # 200 was taken on resume
    with open_artifact(out, "agent") as fh:
        # one update per step after the 100 warm-up steps, none lost to the interruption
        assert fh["agents/seed_0"].attrs["updates"] == 300
    assert not checkpoint_dir(out).exists()
    # finished: a rerun is refused, --resume keeps it as it is
    first_id = read_info(out).id
    with pytest.raises(ArtifactError, match=r"agent.h5 exists \(agent, id [0-9a-f]+\): --force"):
        train_agent(cfg, out, show_progress=False)
    again = train_agent(cfg, out, resume=True, show_progress=False)
    np.testing.assert_array_equal(again.steps, result.steps)
    assert again.path == out and read_info(out).id == first_id
    # the same agent, bit for bit, as a run that was never interrupted
    whole = train_agent(cfg, tmp_path / "whole.h5", show_progress=False, plot=False)
    np.testing.assert_array_equal(result.rewards, whole.rewards)
    assert agent_weights(out) == agent_weights(whole.path)
    # and the same training diagnostics, row for row
    resumed, uninterrupted = read_diagnostics(out), read_diagnostics(whole.path)
    np.testing.assert_array_equal(resumed["steps"], [200, 400])
    for name in COLUMNS:
        np.testing.assert_array_equal(resumed[name], uninterrupted[name], err_msg=name)


def test_best_snapshot_is_the_agent_at_the_best_curve_point(tmp_path, monkeypatch):
    import h5py

    from retinakit.errors import ArtifactError

    out = tmp_path / "agent.h5"
    cfg = tiny_config(steps=500, eval_every=100)
    train_interrupted_at_evaluation(cfg, out, monkeypatch, evaluation=4)  # at step 300
    state = json.loads((checkpoint_dir(out) / "seed_0" / "state.json").read_text())
    assert state["best_reward"] == max(state["curve_rewards"])  # kept across the resume
    result = train_agent(cfg, out, resume=True, show_progress=False)
    rewards = list(result.rewards[0])
    best_at = int(np.argmax(rewards))
    best = load(out, snapshot="best")
    assert best.attrs["seed_step"] == result.steps[best_at]
    assert best.attrs["seed_eval_reward"] == pytest.approx(rewards[best_at], abs=1e-5)
    env = make_state_env("dynamics", "oracle")
    # the snapshot acts as the agent did at that point: the same episodes, the same reward
    assert mean_episode_reward(env, best.act, cfg.eval_episodes, EVAL_SEED) == pytest.approx(
        rewards[best_at], abs=1e-5)
    env.close()
    assert load(out).attrs["snapshot"] == "final"
    with h5py.File(out, "a") as fh:  # an artifact of an older retinakit: no snapshot
        del fh["agents/seed_0/best"]
    with pytest.raises(ArtifactError, match="no best snapshot"):
        load(out, snapshot="best")
    with pytest.raises(ArtifactError, match="snapshot: expected one of final, best"):
        load(out, snapshot="middle")


def test_several_seeds_give_a_mean_and_std_curve(tmp_path):
    out = tmp_path / "agents.h5"
    result = train_agent(
        tiny_config(steps=200, eval_every=100, seeds=(0, 1)), out, show_progress=False
    )
    curve = read_curve(out)
    assert curve["rewards"].shape == (2, 3)
    np.testing.assert_allclose(curve["mean"], result.rewards.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(curve["std"], result.rewards.std(axis=0), rtol=1e-6)
    assert load(out).seed == 0 and load(out, seed=1).seed == 1
    assert curve_plot_path(out).stat().st_size > 0


@pytest.mark.integration  # an agent trained until it learns: make test-integration
def test_feature_state_trains_end_to_end(tiny_vision, tmp_path, monkeypatch):
    import shutil

    monkeypatch.setenv("RETINAKIT_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "features.h5"
    vision = shutil.copy(tiny_vision, tmp_path / "vision.h5")  # deleted at the end
    cfg = tiny_config(
        state="features",
        vision=str(vision),
        width=TINY[0],
        height=TINY[1],
        steps=200,
        learning_starts=80,
        eval_every=100,
        eval_episodes=2,
    )
    result = train_agent(cfg, out, show_progress=False)
    assert result.rewards.shape == (1, 3)
    info = read_info(out, "agent")
    assert [p["kind"] for p in info.parents] == ["vision_model"]
    agent = load(out)
    assert agent.state == "features" and agent.obs_dim == 64 + 2
    mask = agent.normaliser.mask
    assert mask[-2:].all() and not mask[:-2].any()  # only (x, y) standardised
    assert agent.normaliser.count > 200
    # the features as the agent saw them (the ResNet's eval-mode batch norm) in every row
    diagnostics = read_diagnostics(out)
    np.testing.assert_array_equal(diagnostics["steps"], [100, 200])
    assert np.isfinite(diagnostics["features_mean"]).all()
    assert (diagnostics["features_std"] > 0).all()
    env = make_state_env(
        "features", "oracle", _load_vision(tiny_vision), width=TINY[0], height=TINY[1]
    )
    obs, _ = env.reset(seed=0)
    assert obs.shape == (66,) and obs.dtype == np.float32
    assert agent.act(obs).shape == (2,)
    env.close()
    # Evaluation finds the vision model among the agent's parents and reads images itself.
    from retinakit.agent import EvaluateAgentConfig, evaluate_agent

    result = evaluate_agent(
        EvaluateAgentConfig(agent=str(out), episodes=2, steps=2), show_progress=False
    )
    assert result.metrics["state"] == "features" and result.episode_rewards.shape == (2,)
    assert result.metrics["image_width"] == TINY[0]  # the training image size is kept
    with pytest.raises(ConfigError, match="a features agent reads the images itself"):
        evaluate_agent(EvaluateAgentConfig(agent=str(out), locator="oracle"))
    # The agent carries its ResNet: alone in a folder, without the vision model file, it
    # evaluates to the same rewards (the carried copy is the same model: the same id).
    from retinakit.agent.artifact import embedded_vision_id

    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(out, alone / "features.h5")
    Path(vision).unlink()
    assert embedded_vision_id(alone / "features.h5") == info.parents[0]["id"]
    again = evaluate_agent(EvaluateAgentConfig(agent=str(alone / "features.h5"), episodes=2,
                                               steps=2), show_progress=False)
    np.testing.assert_array_equal(again.episode_rewards, result.episode_rewards)
    assert (tmp_path / "cache" / "vision_models" / f"{info.parents[0]['id']}.h5").is_file()


def _load_vision(path: Path):
    from retinakit.vision import load as load_vision

    return load_vision(path)


def test_bad_options_get_one_line_errors(tiny_vision, tmp_path):
    with pytest.raises(ConfigError, match="--state features needs a vision model"):
        TrainAgentConfig(state="features")
    with pytest.raises(ConfigError, match="--state: expected one of dynamics, features"):
        TrainAgentConfig(state="pixels")
    with pytest.raises(ConfigError, match="--locator: expected one of oracle, threshold"):
        TrainAgentConfig(locator="vision")
    with pytest.raises(ConfigError, match="--vision: only used with --state features"):
        TrainAgentConfig(vision=str(tiny_vision))
    cfg = tiny_config(state="features", vision=str(tiny_vision), width=80, height=50)
    with pytest.raises(ConfigError, match="expects 64x40 camera images .* renders 80x50"):
        train_agent(cfg, tmp_path / "x.h5", show_progress=False)
    assert not (tmp_path / "x.h5").exists()


def test_cli_train_agent_and_its_errors(tmp_path):
    out = tmp_path / "cli.h5"
    res = runner.invoke(
        app,
        [
            "train-agent",
            "--steps",
            "150",
            "--learning-starts",
            "100",
            "--eval-every",
            "150",
            "--eval-episodes",
            "2",
            "--batch-size",
            "16",
            "--buffer-size",
            "500",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "wrote" in res.output and out.exists()
    res = runner.invoke(app, ["train-agent", "--state", "features", "--out", str(out)])
    assert res.exit_code == 1
    assert "--state features needs a vision model" in res.output
    assert len(res.output.strip().splitlines()) == 1
    res = runner.invoke(app, ["train-agent", "--locator", "sonar"])
    assert res.exit_code == 1 and "--locator: expected one of oracle, threshold" in res.output
    res = runner.invoke(app, ["train-agent", "--seeds", "a,b"])
    assert res.exit_code == 1 and "--seeds: expected comma-separated integers" in res.output
    res = runner.invoke(app, ["train-agent", "--help"])
    assert res.exit_code == 0 and "--resume" in res.output
