"""Tests of retinakit.agent.diagnostics: the training's diagnostics in the agent artifact and
TensorBoard, the options that address a collapse (recorded in the config only when set), the
picture and its CLI."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from typer.testing import CliRunner

from retinakit.agent import TrainAgentConfig, load
from retinakit.agent.artifact import read_diagnostics, slim_copy
from retinakit.agent.diagnostics import COLUMNS, SB3_LOGGED, plot_diagnostics
from retinakit.agent.train import stored_config, train_agent
from retinakit.artifacts import read_info
from retinakit.errors import ArtifactError, ConfigError
from retinakit.run_log import agent_log_dir
from retinakit_cli.main import app
from tests.test_agent_train import tiny_config

torch.set_num_threads(1)
runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny dynamics run with its TensorBoard folder."""
    folder = tmp_path_factory.mktemp("diagnostics")
    out, logs = folder / "agent.h5", folder / "tb"
    train_agent(tiny_config(), out, show_progress=False, plot=False, log_dir=logs)
    return out, logs


def test_every_logging_interval_has_a_row_of_sane_diagnostics(trained):
    out, _ = trained
    table = read_diagnostics(out)
    # a row per logging interval (here the 200-step evaluation period), at the curve points
    np.testing.assert_array_equal(table["steps"], [200, 400])
    np.testing.assert_array_equal(table["curve_steps"], [0, 200, 400])
    for name in COLUMNS:
        if name.startswith("features_"):  # a dynamics state has no features
            assert np.isnan(table[name]).all(), name
        else:
            assert np.isfinite(table[name]).all(), name
    assert ((0 <= table["action_clamp_fraction"]) & (table["action_clamp_fraction"] <= 1)).all()
    assert (table["action_abs_mean"] <= 1).all() and (table["action_abs_mean"] > 0).all()
    assert (table["q_max"] >= table["q_mean"]).all()
    assert (table["critic_loss"] >= 0).all()
    for net in ("critic", "actor"):
        assert (table[f"{net}_grad_norm_max"] >= table[f"{net}_grad_norm"]).all()
        assert (table[f"{net}_grad_norm"] > 0).all()
    # the normaliser's running statistics of the standardised [u, v, x, y]
    assert (table["obs_std"] > 0).all() and (table["obs_mean_abs"] >= 0).all()
    assert ((0 <= table["obs_clip_fraction"]) & (table["obs_clip_fraction"] <= 1)).all()
    # the actor's loss is -Q(s, mu(s)) on the same batches: the same scale as Q(s, a)
    assert np.abs(table["actor_loss"] + table["q_mean"]).max() < 1.0


def test_the_rows_are_in_tensorboard_under_train_keys(trained):
    out, logs = trained
    table = read_diagnostics(out)
    events = EventAccumulator(str(agent_log_dir(logs, 0)), size_guidance={"scalars": 0})
    events.Reload()
    tags = set(events.Tags()["scalars"])
    for name in COLUMNS:
        key = f"train/{name}"
        if name in SB3_LOGGED or name.startswith("features_"):  # SB3's own; none: NaN
            continue
        assert key in tags, key
        assert [e.step for e in events.Scalars(key)] == [200, 400], key
        np.testing.assert_allclose([e.value for e in events.Scalars(key)], table[name],
                                   rtol=1e-5, err_msg=key)
    assert "train/features_mean" not in tags


def test_slim_copies_keep_the_diagnostics_and_old_files_have_none(trained, tmp_path):
    out, _ = trained
    slim = tmp_path / "slim.h5"
    slim_copy(out, slim)
    np.testing.assert_array_equal(read_diagnostics(slim)["q_mean"], read_diagnostics(out)["q_mean"])
    older = tmp_path / "older.h5"
    slim_copy(out, older)
    with h5py.File(older, "a") as fh:  # as an artifact of an older retinakit
        del fh["diagnostics"]
    assert load(older).act(np.zeros(4, np.float32)).shape == (2,)  # loads as before
    with pytest.raises(ArtifactError, match="no training diagnostics"):
        read_diagnostics(older)
    with pytest.raises(ArtifactError, match=r"no seed 3 \(expected one of 0\)"):
        read_diagnostics(out, seed=3)


def test_options_are_recorded_when_set_and_the_paper_config_stays_as_it_was(tmp_path):
    paper = stored_config(TrainAgentConfig())
    for name in ("algo", "grad_clip", "target_policy_noise", "target_noise_clip"):
        assert name not in paper, name  # the paper's DDPG: its config as before these options
    cfg = tiny_config(steps=200, grad_clip=0.5, target_policy_noise=0.1, actor_lr=5e-5)
    out = tmp_path / "options.h5"
    train_agent(cfg, out, show_progress=False, plot=False)
    config = read_info(out, "agent").config
    assert config["grad_clip"] == 0.5 and config["target_policy_noise"] == 0.1
    assert config["actor_lr"] == 5e-5 and "target_noise_clip" not in config  # its default
    model = load(out).model
    assert model.grad_clip == 0.5 and model.target_policy_noise == 0.1
    assert model.target_noise_clip == 0.5
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-5)
    # clipped: the Adam steps took gradients of at most the clip's norm (the norms recorded
    # are before clipping)
    assert read_diagnostics(out)["critic_grad_norm"][0] > 0.5


def test_bad_options_are_one_line_errors():
    with pytest.raises(ConfigError, match="--grad-clip: expected a norm > 0"):
        TrainAgentConfig(grad_clip=0.0)
    with pytest.raises(ConfigError, match="--target-policy-noise: expected a std >= 0"):
        TrainAgentConfig(target_policy_noise=-0.1)
    with pytest.raises(ConfigError, match="--target-policy-noise: DDPG and TD3 only"):
        TrainAgentConfig(algo="sac", target_policy_noise=0.1)
    with pytest.raises(ConfigError, match="--actor-lr: expected > 0"):
        TrainAgentConfig(actor_lr=0.0)


def test_the_picture_and_its_cli(trained, tmp_path):
    out, _ = trained
    png = plot_diagnostics(out, tmp_path / "d.png", steps=(100, None))
    assert png.stat().st_size > 10_000
    res = runner.invoke(app, ["inspect", str(out), "--diagnostics", str(tmp_path / "cli.png"),
                              "--steps", "200:400"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "cli.png").stat().st_size > 10_000
    assert "cli.png" in res.output
    res = runner.invoke(app, ["inspect", str(out), "--diagnostics", str(tmp_path / "x.png"),
                              "--steps", "5000:6000"])
    assert res.exit_code != 0 and "no diagnostics" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "x.png").exists()
    res = runner.invoke(app, ["inspect", str(out), "--steps", "200:400"])
    assert res.exit_code != 0 and "--steps/--seed: only with --diagnostics" in res.output


def test_the_recorder_reduces_an_interval_by_means_and_maxima():
    from retinakit.agent.diagnostics import CLAMP, UpdateRecorder, update_row

    recorder = UpdateRecorder()
    assert all(np.isnan(v) for v in recorder.take().values())  # nothing recorded: NaN
    for norm in (1.0, 3.0):
        recorder.add_row(update_row(
            torch.tensor(0.5), torch.tensor(-2.0), torch.tensor([[1.0], [3.0]]),
            torch.tensor([[CLAMP, 0.0], [-1.0, 0.5]]), torch.tensor(norm), torch.tensor(0.1)))
    recorder.add("q_mean", 8.0)  # a single value, as SB3's hooks add them
    row = recorder.take()
    assert row["critic_loss"] == 0.5 and row["actor_loss"] == -2.0
    assert row["q_mean"] == pytest.approx((2 + 2 + 8) / 3) and row["q_max"] == 3.0
    assert row["action_clamp_fraction"] == 0.5  # |a| >= CLAMP: 2 of 4 components
    assert row["action_abs_mean"] == pytest.approx((CLAMP + 0 + 1 + 0.5) / 4)
    assert row["critic_grad_norm"] == 2.0 and row["critic_grad_norm_max"] == 3.0
    assert np.isnan(recorder.take()["q_mean"])  # taken: cleared


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_sb3s_own_updates_report_the_same_diagnostics(algo, tmp_path):
    """TD3 and SAC train with SB3's own ``train``: hooks give the same rows (SAC's action is
    its squashed mean), and --grad-clip applies there too."""
    out = tmp_path / f"{algo}.h5"
    train_agent(tiny_config(steps=200, algo=algo, grad_clip=1.0), out, show_progress=False,
                plot=False)
    table = read_diagnostics(out)
    np.testing.assert_array_equal(table["steps"], [200])
    for name in COLUMNS:
        assert np.isfinite(table[name]).all() != name.startswith("features_"), name
    assert 0 <= table["action_clamp_fraction"][0] <= 1 and table["q_max"][0] >= table["q_mean"][0]
    assert read_info(out, "agent").config["grad_clip"] == 1.0
    assert load(out).model.grad_clip == 1.0
    # the gradients Adam takes are clipped to the norm: seen by a hook after the probes'
    from retinakit.agent.diagnostics import grad_norm, install_sb3_probes
    from retinakit.agent.train import _make_vec_env, _new_model

    cfg = tiny_config(algo=algo, grad_clip=1e-3)
    model = _new_model(cfg, _make_vec_env(cfg, None), 0)
    install_sb3_probes(model)
    seen: dict[str, list[float]] = {"actor": [], "critic": []}
    for name in seen:
        def after_the_probe(optimizer, args, kwargs, name=name):
            grads = [p.grad for g in optimizer.param_groups for p in g["params"]
                     if p.grad is not None]
            seen[name].append(float(grad_norm(grads)))
        getattr(model, name).optimizer.register_step_pre_hook(after_the_probe)
    model.learn(cfg.learning_starts + 10)
    model.env.close()
    for name, norms in seen.items():
        assert len(norms) >= 5 and max(norms) <= 1e-3 * (1 + 1e-4), (name, norms)
