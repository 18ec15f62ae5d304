"""Tests of the hand-fused DDPG step: the same numbers as SB3's update, save/load, fallbacks."""

from __future__ import annotations

import copy
import io

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from retinakit.agent import MaskedVecNormalize, PaperDDPG, PaperPolicy, ScaledNormalNoise
from retinakit.agent.fast_update import FusedDDPGStep
from retinakit.agent.states import make_state_env

torch.set_num_threads(1)


def _model(update_mode: str = "fused", seed: int = 0, **policy_kwargs) -> PaperDDPG:
    venv = MaskedVecNormalize(DummyVecEnv([lambda: make_state_env("dynamics", "oracle")]))
    kwargs = dict(critic_learning_rate=1e-3, critic_weight_decay=0.01)
    kwargs.update(policy_kwargs)
    return PaperDDPG(
        PaperPolicy,
        venv,
        learning_rate=1e-4,
        buffer_size=2000,
        learning_starts=100,
        batch_size=64,
        tau=0.001,
        action_noise=ScaledNormalNoise(np.zeros(2), 0.2 * np.ones(2)),
        update_mode=update_mode,
        seed=seed,
        device="cpu",
        policy_kwargs=dict(optimizer_kwargs=dict(fused=True), **kwargs),
    )


def _snapshot(model: PaperDDPG) -> dict:
    return copy.deepcopy(
        {
            "policy": model.policy.state_dict(),
            "actor_opt": model.actor.optimizer.state_dict(),
            "critic_opt": model.critic.optimizer.state_dict(),
        }
    )


def _restore(model: PaperDDPG, snap: dict) -> None:
    snap = copy.deepcopy(snap)  # optimisers keep the loaded tensors: never hand them the copy
    model.policy.load_state_dict(snap["policy"])
    model.actor.optimizer.load_state_dict(snap["actor_opt"])
    model.critic.optimizer.load_state_dict(snap["critic_opt"])


def _after_steps(model: PaperDDPG, mode: str, snap: dict, steps: int, np_seed: int = 7) -> dict:
    """Weights and Adam moments after ``steps`` updates in ``mode`` from the snapshot."""
    _restore(model, snap)
    model.update_mode = mode
    np.random.seed(np_seed)  # the replay buffer samples from NumPy's global generator
    model.train(steps, model.batch_size)
    out = {k: v.clone() for k, v in model.policy.state_dict().items()}
    for name, opt in (("actor", model.actor.optimizer), ("critic", model.critic.optimizer)):
        for i, p in enumerate(opt.param_groups[0]["params"]):
            state = opt.state[p]
            out[f"{name}_opt.{i}.exp_avg"] = state["exp_avg"].clone()
            out[f"{name}_opt.{i}.exp_avg_sq"] = state["exp_avg_sq"].clone()
            out[f"{name}_opt.{i}.step"] = torch.as_tensor(float(state["step"]))
    return out


def _assert_close(got: dict, expected: dict, before: dict | None = None) -> None:
    assert got.keys() == expected.keys()
    for key in expected:
        torch.testing.assert_close(got[key], expected[key], rtol=1e-5, atol=1e-6, msg=key)
    if before is not None:  # the step did move every network
        for key, value in before.items():
            if key.endswith("weight") and "mu.0" in key:
                assert not torch.equal(got[key], value), key


@pytest.fixture(scope="module")
def filled():
    """A model past learning_starts (SB3's own updates so far) and its snapshot."""
    model = _model("sb3")
    model.learn(300)
    yield model, _snapshot(model)
    model.env.close()


@pytest.mark.parametrize("steps", [1, 3])
def test_fused_step_gives_the_stock_sb3_update(filled, steps):
    model, snap = filled
    stock = _after_steps(model, "sb3", snap, steps)
    fused = _after_steps(model, "fused", snap, steps)
    autograd = _after_steps(model, "autograd", snap, steps)
    _assert_close(fused, stock, snap["policy"])
    _assert_close(autograd, stock)
    # Actor, critic and both targets moved, and by the same amounts.
    for key in ("actor.mu.3.weight", "critic.qf0.joint_net.0.weight"):
        for net in (key, key.replace(key.split(".")[0], key.split(".")[0] + "_target")):
            assert not torch.equal(fused[net], snap["policy"][net]), net


@pytest.mark.integration  # compiling: ~30 s of a core on a fresh machine (make test-integration)
def test_compiled_fused_step_gives_the_stock_sb3_update(filled):
    """torch.compile of the same step gives SB3's weights too."""
    model, snap = filled
    stock = _after_steps(model, "sb3", snap, 3)
    model._fused = None
    try:
        compiled = _after_steps(model, "compiled", snap, 3)
        assert model.fused_step()._critic_compiled is not None  # it did compile
    finally:
        model._fused = None
    _assert_close(compiled, stock)


@pytest.mark.parametrize("steps", [1, 3])
def test_clipping_and_target_smoothing_give_the_same_update_in_every_mode(filled, steps):
    """grad_clip and target_policy_noise (off in the paper's DDPG): the fused and autograd
    steps give SB3's TD3.train's weights with them on, its noise drawn the same way, and the
    same diagnostics."""
    from retinakit.agent.diagnostics import recorder_of

    model, snap = filled
    recorder_of(model).clear()
    plain = _after_steps(model, "fused", snap, steps)
    recorder_of(model).clear()
    # clip well below the norms measured here (critic ~3, actor ~0.1): both are clipped
    model.grad_clip, model.target_policy_noise, model.target_noise_clip = 0.02, 0.2, 0.3
    try:
        got, rows = {}, {}
        for mode in ("sb3", "fused", "autograd"):
            torch.manual_seed(5)  # the smoothing noise comes from torch's generator
            got[mode] = _after_steps(model, mode, snap, steps)
            rows[mode] = recorder_of(model).take()
    finally:
        model.grad_clip, model.target_policy_noise, model.target_noise_clip = None, 0.0, 0.5
    _assert_close(got["fused"], got["sb3"], snap["policy"])
    _assert_close(got["autograd"], got["sb3"])
    # the options changed the update
    assert not torch.equal(got["fused"]["actor.mu.0.weight"], plain["actor.mu.0.weight"])
    for mode in ("fused", "autograd"):
        for key, value in rows["sb3"].items():
            assert rows[mode][key] == pytest.approx(value, rel=1e-4, abs=1e-6), (mode, key)
    row = rows["fused"]
    assert row["critic_grad_norm"] > 0.02 and row["actor_grad_norm"] > 0.02  # before clipping
    assert 0 <= row["action_clamp_fraction"] <= 1 and row["q_max"] >= row["q_mean"]


def test_first_update_creates_the_optimiser_state_like_sb3():
    models = []
    for mode in ("sb3", "fused"):  # one after the other: each seeds NumPy's global generator
        model = _model(mode)
        model.learn(101)  # exactly one update: the optimisers' first step
        assert model._n_updates == 1
        models.append(model)
    stock, fused = models
    assert fused.fused_step() is not None
    for (key, a), b in zip(
        stock.policy.state_dict().items(), fused.policy.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-6, msg=key)
    for model in (stock, fused):
        model.env.close()


def test_fused_sampling_draws_the_replay_buffers_batches(filled):
    model, _ = filled
    np.random.seed(3)
    expected = model.replay_buffer.sample(32, env=model._vec_normalize_env)
    np.random.seed(3)
    got = FusedDDPGStep.sample(
        model.replay_buffer, 32, model._vec_normalize_env.normalize_obs, None
    )
    names = ("observations", "actions", "next_observations", "dones", "rewards")
    for name, tensor in zip(names, got, strict=True):
        assert torch.equal(tensor, getattr(expected, name)), name


def test_fused_training_saves_loads_and_resumes_identically(tmp_path):
    model = _model("fused")
    model.learn(200)
    assert model.fused_step() is not None
    buffer = io.BytesIO()
    model.save(buffer)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    buffer.seek(0)
    loaded = PaperDDPG.load(buffer, env=model.env, device="cpu")
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    loaded.set_logger(configure(None, []))  # what learn() would set up
    assert loaded.update_mode == "fused"
    for a, b in zip(
        model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)
    # The same updates from the saved state: the loaded optimisers' moments are used.
    results = []
    for m in (model, loaded):
        np.random.seed(11)
        m.train(5, m.batch_size)
        results.append(m.policy.state_dict())
    for key, value in results[0].items():
        torch.testing.assert_close(results[1][key], value, rtol=1e-5, atol=1e-6, msg=key)
    # Loading weights into the running model (SB3's set_parameters) keeps the fast step valid.
    params = loaded.get_parameters()
    model.set_parameters(params)
    assert model.fused_step().intact()
    model.env.close()


def test_networks_it_does_not_know_fall_back_to_autograd():
    plain = _model("fused", layer_norm=False)
    assert plain.fused_step() is not None  # no LayerNorm is still the paper's MLP
    twin = _model("fused", n_critics=2)
    assert twin.fused_step() is None
    twin.learn(120)  # trains through the autograd path
    assert twin._n_updates == 20
    for model in (plain, twin):
        model.env.close()


def test_update_mode_is_checked():
    with pytest.raises(ValueError, match="update_mode"):
        _model("compiled-by-magic")


def test_fast_action_selection_gives_sb3s_actions(filled):
    model, _ = filled
    obs = np.random.default_rng(2).normal(size=(5, 4)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    model.update_mode = "fused"
    np.testing.assert_array_equal(
        model.policy.unscale_action(model.fused_step().act(obs)), expected
    )
    # the paper's networks have no train/eval differences: the mode flag flips without a walk
    model.policy.set_training_mode(False)
    assert not model.policy.training and model.policy._mode_free()


def test_bench_agent_prints_sb3s_update_rate_next_to_retinakits(tmp_path):
    import json

    from typer.testing import CliRunner

    from retinakit_cli.main import app

    args = ["bench", "agent", "--states", "oracle", "--env-steps", "5", "--updates", "6"]
    saved = tmp_path / "agent.json"
    result = CliRunner().invoke(app, [*args, "--train-steps", "10", "--json", str(saved)])
    assert result.exit_code == 0, result.output
    assert "x SB3" in result.output and "updates in the same run: sb3" in result.output
    assert "fused" in result.output and "autograd" in result.output
    # the saved record holds the figures the table printed, and the options they came from
    record = json.loads(saved.read_text())
    assert record["bench"] == "agent" and record["options"]["updates"] == 6
    (row,) = record["rows"]
    assert row["name"] == "dynamics / oracle"
    assert set(row["update_rates"]) >= {"sb3", "fused", "autograd", "matrix floor"}
    assert "matrix floor" in result.output and row["update_rates"]["matrix floor"] > 0
    assert f"{row['stock_updates_per_s']:,.0f}" in result.output
    assert row["updates_per_transition"] == 1.0
    assert row["loop_rates_by_threads"] == {}  # no comparison asked for
    bad = CliRunner().invoke(app, [*args, "--update", "magic"])
    assert bad.exit_code == 1 and "--update: expected one of fused" in bad.output


def test_bench_agent_compares_thread_counts_in_one_run(tmp_path):
    import json

    from typer.testing import CliRunner

    from retinakit_cli.main import app

    saved = tmp_path / "agent.json"
    args = ["bench", "agent", "--states", "oracle", "--env-steps", "5", "--updates", "6",
            "--train-steps", "12", "--threads", "1", "--compare-threads", "2"]
    result = CliRunner().invoke(app, [*args, "--json", str(saved)])
    assert result.exit_code == 0, result.output
    assert "training loop by torch threads, same run: 1 thread" in result.output
    record = json.loads(saved.read_text())
    assert record["options"]["threads"] == 1 and record["options"]["compare_threads"] == 2
    (row,) = record["rows"]
    assert set(row["loop_rates_by_threads"]) == {"1", "2"}
    assert row["train_steps_per_s"] == row["loop_rates_by_threads"]["1"]  # the --threads count
    assert torch.get_num_threads() == 1  # set back to --threads after the comparison


def test_bench_agent_times_one_update_per_transition_with_parallel_envs():
    from retinakit.benchmarks.agent import bench_state

    result = bench_state("dynamics / oracle", "dynamics", "oracle", env_steps=3, updates=4,
                         train_steps=20, rounds=1, n_envs=2)
    assert result.updates_per_transition == 1.0
