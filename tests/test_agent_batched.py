"""Tests of features states from parallel environments, computed in one batch per step."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import SubprocVecEnv
from typer.testing import CliRunner

from retinakit.agent import EvaluateAgentConfig, TrainAgentConfig, evaluate_agent, load
from retinakit.agent.batched import BatchedVisionState
from retinakit.agent.states import FeatureState, make_state_env, normalise_mask
from retinakit.agent.train import _make_vec_env, _new_model, checkpoint_dir, train_agent
from retinakit.errors import ConfigError
from tests.test_agent_train import TINY, build_tiny_vision, train_interrupted_at_evaluation

torch.set_num_threads(1)
runner = CliRunner()


def _vision(path: Path):
    from retinakit.vision import load as load_vision

    return load_vision(path)


def _image_env():
    return make_state_env("images", width=TINY[0], height=TINY[1], episode_steps=2)


@pytest.fixture(scope="module")
def visions(tmp_path_factory) -> dict[int, Path]:
    """Tiny ResNet64 and ResNet128 models trained on the same tiny cortical data."""
    from retinakit.vision import train_vision
    from tests.test_vision_train import tiny_config

    folder = tmp_path_factory.mktemp("batched_vision")
    v64 = build_tiny_vision(folder)
    cfg = tiny_config(folder / "cortical.h5", folder / "vision128.h5", arch="resnet128", epochs=1)
    v128 = train_vision(cfg, show_progress=False).path
    return {64: v64, 128: v128}


def test_parallel_envs_give_the_states_of_one_env(visions):
    model = _vision(visions[64])
    venv = BatchedVisionState(SubprocVecEnv([_image_env] * 2), model, with_uv=True)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, (3, 2, 2)).astype(np.float32)
    try:
        venv.seed(10)  # environment i gets seed 10 + i
        batched = [venv.reset()]
        assert batched[0].shape == (2, 64 + 4) and batched[0].dtype == np.float32
        ends = []
        for step in range(3):  # episodes of 2 steps: the terminal states come batched too
            states, _, dones, infos = venv.step(actions[step])
            batched.append(states)
            ends.append(
                [
                    info.get("terminal_observation") if d else None
                    for d, info in zip(dones, infos, strict=True)
                ]
            )
    finally:
        venv.close()
    # One environment at a time (in this process: EGL serves one environment per process).
    single = FeatureState(_image_env(), model, with_uv=True)
    plain = FeatureState(single.env, model)  # the features state of the same environment
    try:
        for i in range(2):
            obs, _ = single.reset(seed=10 + i)
            np.testing.assert_allclose(batched[0][i], obs, rtol=1e-5, atol=1e-5)
            if i == 0:  # features+uv is the features state with (u, v) before (x, y)
                features = plain.reset(seed=10)[0]
                np.testing.assert_allclose(obs[:64], features[:64], rtol=1e-5, atol=1e-5)
                np.testing.assert_array_equal(obs[-2:], features[-2:])
                single.reset(seed=10)
            for step in range(3):
                obs, _, terminated, truncated, _ = single.step(actions[step, i])
                assert (ends[step][i] is not None) == (terminated or truncated)
                if ends[step][i] is not None:
                    np.testing.assert_allclose(ends[step][i], obs, rtol=1e-5, atol=1e-5)
                    obs, _ = single.reset()  # VecEnvs reset without a seed: the RNG goes on
                np.testing.assert_allclose(batched[step + 1][i], obs, rtol=1e-5, atol=1e-5)
    finally:
        single.close()


def test_features_uv_state_is_standardised_in_u_v_x_y():
    mask = normalise_mask("features+uv", 68)
    assert mask[-4:].all() and not mask[:-4].any()
    assert normalise_mask("features", 66)[-2:].all() and normalise_mask("features", 66).sum() == 2


def test_replay_buffer_of_parallel_envs_stores_the_feature_states(visions):
    cfg = TrainAgentConfig(
        state="features",
        vision=str(visions[64]),
        width=TINY[0],
        height=TINY[1],
        n_envs=2,
        steps=1000,
        learning_starts=20,
        buffer_size=100,
        batch_size=8,
    )
    venv = _make_vec_env(cfg, _vision(visions[64]))
    try:
        model = _new_model(cfg, venv, 0)
        model.learn(40)  # 20 vector steps of 2 environments, updates after 20 transitions
        buffer = model.replay_buffer
        # SB3 keeps buffer_size transitions as (buffer_size / n_envs, n_envs, dim)
        assert buffer.observations.shape == (50, 2, 66) and buffer.pos == 20
        assert buffer.observations.dtype == np.float32
        assert np.abs(buffer.observations[:20]).sum(axis=-1).min() > 0
        assert model._n_updates > 0 and model.fused_step() is not None
    finally:
        venv.close()


def test_gradient_steps_minus_one_takes_one_update_per_transition(visions):
    """--envs 2: one update per vector step by default, one per transition with -1 (as one
    environment trains)."""
    updates = {}
    for steps in (1, -1):
        cfg = TrainAgentConfig(state="features", vision=str(visions[64]), width=TINY[0],
                               height=TINY[1], n_envs=2, steps=1000, learning_starts=20,
                               buffer_size=100, batch_size=8, gradient_steps=steps)
        venv = _make_vec_env(cfg, _vision(visions[64]))
        try:
            model = _new_model(cfg, venv, 0)
            model.learn(40)  # 20 vector steps; updates once 20 transitions are stored
            updates[steps] = model._n_updates
        finally:
            venv.close()
    assert updates[1] > 0 and updates[-1] == 2 * updates[1]
    with pytest.raises(ConfigError, match="--gradient-steps: expected >= 1, or -1"):
        TrainAgentConfig(gradient_steps=0)


def _features_config(vision: Path, **kw) -> TrainAgentConfig:
    args = dict(
        state="features",
        vision=str(vision),
        width=TINY[0],
        height=TINY[1],
        steps=120,
        learning_starts=40,
        eval_every=60,
        eval_episodes=1,
        buffer_size=400,
        batch_size=16,
    )
    args.update(kw)
    return TrainAgentConfig(**args)


def test_features_uv_agent_trains_and_evaluates(visions, tmp_path):
    out = tmp_path / "uv.h5"
    train_agent(
        _features_config(visions[64], state="features+uv", steps=60), out, show_progress=False
    )
    agent = load(out)
    assert agent.state == "features+uv" and agent.obs_dim == 64 + 4
    assert agent.attrs["feature_dim"] == 64
    assert agent.normaliser.mask.sum() == 4
    result = evaluate_agent(EvaluateAgentConfig(agent=str(out), episodes=1, steps=2))
    assert result.metrics["state"] == "features+uv"
    # a vision model with another feature size is refused in one line
    with pytest.raises(ConfigError, match="expects a 68-d state .* gives 132-d") as err:
        evaluate_agent(EvaluateAgentConfig(agent=str(out), vision=str(visions[128]), episodes=1))
    assert "\n" not in str(err.value)


@pytest.mark.integration  # parallel image environments started four times: make test-integration
def test_features_agent_resumes_with_its_buffer_and_refuses_other_features(
    visions, tmp_path, monkeypatch
):
    vision = tmp_path / "vision.h5"
    shutil.copy(visions[64], vision)
    out = tmp_path / "agent.h5"
    cfg = _features_config(vision, n_envs=2)

    train_interrupted_at_evaluation(cfg, out, monkeypatch)  # at the evaluation of step 60
    folder = checkpoint_dir(out) / "seed_0"
    state = json.loads((folder / "state.json").read_text())
    assert state["steps_done"] == 60 and state["obs_dim"] == 66
    stats = dict(np.load(folder / "normaliser.npz"))
    assert stats["mask"].sum() == 2 and float(stats["count"]) > 0

    # The same path now holds a 128-d model: refused in one line, before any training.
    shutil.copy(visions[128], vision)
    with pytest.raises(ConfigError, match="takes 66-d states but this run gives 130-d") as err:
        train_agent(cfg, out, resume=True, show_progress=False)
    assert "\n" not in str(err.value)

    shutil.copy(visions[64], vision)
    result = train_agent(cfg, out, resume=True, show_progress=False)
    np.testing.assert_array_equal(result.steps, [0, 60, 120])  # 60's point taken on resume
    agent = load(out)
    assert agent.normaliser.count >= float(stats["count"]) + 60  # kept and continued


def test_cli_train_agent_features_with_envs(visions, tmp_path):
    # imported here: the subprocess environments unpickle this module without the test session's
    # conftest, which is what makes the checkout's cli/ importable as retinakit_cli
    from retinakit_cli.main import app

    out = tmp_path / "cli.h5"
    args = ["train-agent", "--state", "features", "--vision", str(visions[64]), "--envs", "2"]
    args += ["--steps", "40", "--learning-starts", "20", "--eval-every", "40"]
    args += ["--eval-episodes", "1", "--width", str(TINY[0]), "--height", str(TINY[1])]
    args += ["--buffer-size", "100", "--batch-size", "8", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert load(out).obs_dim == 66
    bad = runner.invoke(app, [*args[:2], "pixels", *args[3:]])
    assert bad.exit_code == 1 and "expected one of dynamics, features, features+uv" in bad.output


def test_standardised_features_agent_standardises_every_dimension(visions, tmp_path):
    from retinakit_cli.main import app

    out = tmp_path / "std.h5"
    args = ["train-agent", "--state", "features", "--vision", str(visions[64]),
            "--standardise-features", "--steps", "40", "--learning-starts", "20",
            "--eval-every", "40", "--eval-episodes", "1", "--width", str(TINY[0]),
            "--height", str(TINY[1]), "--buffer-size", "100", "--batch-size", "8",
            "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    agent = load(out)
    assert agent.normaliser.mask.all() and agent.obs_dim == 66
    assert agent.config["standardise_features"] is True
    # the running statistics of the features are used: a state at their mean maps to zeros
    np.testing.assert_allclose(agent.normaliser.normalise(agent.normaliser.mean[None]), 0,
                               atol=1e-5)
    assert normalise_mask("features", 66, features=True).all()
    with pytest.raises(ConfigError, match="only used with a features state"):
        TrainAgentConfig(state="dynamics", standardise_features=True)
