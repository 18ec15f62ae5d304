"""Tests of retinakit.run_log: the TensorBoard event files of train-agent and train-vision, read
back with TensorBoard's own EventAccumulator (keys and steps), and the --wandb option."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from typer.testing import CliRunner

import retinakit.agent.train as train_module
from retinakit.agent.train import train_agent
from retinakit.errors import ConfigError
from retinakit.progress import Interrupted
from retinakit.run_log import (
    agent_log_dir,
    default_log_dir,
    resolve_log_dir,
    start_wandb,
    summary_writer,
)
from retinakit.vision import train_vision
from retinakit_cli.main import app
from tests.test_agent_train import tiny_config as tiny_agent_config
from tests.test_vision_train import interrupt_after, tiny_config, write_blob_cortical

torch.set_num_threads(1)
runner = CliRunner()


def read_events(folder: Path) -> EventAccumulator:
    events = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0})
    events.Reload()
    return events


def steps_of(events: EventAccumulator, key: str) -> list[int]:
    return [e.step for e in events.Scalars(key)]


def test_the_default_log_folder_is_beside_the_output(tmp_path):
    assert default_log_dir(tmp_path / "run" / "agent.h5") == tmp_path / "run" / "agent_tb"
    assert resolve_log_dir(tmp_path / "a.h5", None) == tmp_path / "a_tb"
    assert resolve_log_dir(tmp_path / "a.h5", tmp_path / "logs") == tmp_path / "logs"
    assert resolve_log_dir(tmp_path / "a.h5", tmp_path / "logs", enabled=False) is None


def test_train_agent_writes_sb3_keys_at_the_environment_steps(tmp_path):
    logs = tmp_path / "agent_tb"
    result = train_agent(tiny_agent_config(), tmp_path / "agent.h5", show_progress=False,
                         plot=False, log_dir=logs)
    events = read_events(agent_log_dir(logs, 0))
    tags = set(events.Tags()["scalars"])
    assert {"eval/mean_reward", "eval/success_rate", "rollout/ep_rew_mean",
            "rollout/success_rate", "train/actor_loss", "train/critic_loss",
            "time/fps"} <= tags
    # every curve point, at its environment step, with the curve's value
    assert steps_of(events, "eval/mean_reward") == [0, 200, 400] == list(result.steps)
    np.testing.assert_allclose([e.value for e in events.Scalars("eval/mean_reward")],
                               result.rewards[0], rtol=1e-6)
    assert steps_of(events, "eval/success_rate") == [0, 200, 400]
    assert all(0 <= e.value <= 1 for e in events.Scalars("eval/success_rate"))
    # SB3's rollout scalars every 200 steps (the evaluation period), on the raw rewards
    assert steps_of(events, "rollout/ep_rew_mean") == [200, 400]
    assert steps_of(events, "rollout/success_rate") == [200, 400]
    assert steps_of(events, "time/fps") == [200, 400]
    # updates start at step 100; the last evaluation also writes the update after step 400
    assert sorted(set(steps_of(events, "train/critic_loss"))) == [200, 400]
    assert all(e.value < 0 for e in events.Scalars("rollout/ep_rew_mean"))


def test_a_resumed_agent_run_logs_each_curve_point_once(tmp_path, monkeypatch):
    out, logs = tmp_path / "agent.h5", tmp_path / "tb"
    cfg = tiny_agent_config()
    original = train_module.episodes_summary
    calls = {"n": 0}

    def interrupting(*args, **kwargs):  # a SIGTERM during the evaluation at step 200
        calls["n"] += 1
        if calls["n"] == 2:
            raise Interrupted()
        return original(*args, **kwargs)

    monkeypatch.setattr(train_module, "episodes_summary", interrupting)
    with pytest.raises(KeyboardInterrupt):
        train_agent(cfg, out, show_progress=False, plot=False, log_dir=logs)
    monkeypatch.undo()
    result = train_agent(cfg, out, resume=True, show_progress=False, plot=False, log_dir=logs)
    events = read_events(agent_log_dir(logs, 0))
    # the evaluation interrupted at 200 is taken on resume, and logged once
    assert steps_of(events, "eval/mean_reward") == list(result.steps) == [0, 200, 400]
    assert steps_of(events, "rollout/ep_rew_mean") == sorted(set(steps_of(events,
                                                                         "rollout/ep_rew_mean")))


def blob_data(folder: Path) -> Path:
    return write_blob_cortical(folder / "cortical.h5", n=48, size=(16, 24), transform="downscale")


def test_train_vision_logs_losses_pixel_errors_and_images_every_epoch(tmp_path):
    data = blob_data(tmp_path)
    logs = tmp_path / "vision_tb"
    result = train_vision(tiny_config(data, tmp_path / "vision.h5", arch="resnet64", epochs=5,
                                      log_dir=str(logs)), show_progress=False)
    assert result.epochs_done == 5
    events = read_events(logs)
    n_train = _n_train(tmp_path / "vision.h5")
    epoch_steps = [n_train * e for e in range(1, 6)]
    for key in ("val/mse", "val/px_error", "lr", "train/epoch_loss", "time/images_per_s"):
        assert steps_of(events, key) == epoch_steps, key
    np.testing.assert_allclose([e.value for e in events.Scalars("val/mse")],
                               result.history["val_loss"], rtol=1e-6)
    # batches of 16, the last one dropped when it would hold a single image
    batches = n_train // 16 + (n_train % 16 >= 2)
    loss_steps = steps_of(events, "train/loss")
    assert len(loss_steps) == 5 * batches and loss_steps == sorted(set(loss_steps))
    assert loss_steps[-1] <= 5 * n_train
    # the image summary after the first epoch and every 5th
    images = events.Images("val/predictions")
    assert [e.step for e in images] == [epoch_steps[0], epoch_steps[4]]
    assert images[0].width > 4 * 24 and images[0].height > 16


def _n_train(path: Path) -> int:
    from retinakit.artifacts import open_artifact

    with open_artifact(path) as f:
        return int(f.attrs["n_train"])


def test_a_resumed_vision_run_logs_every_epoch_once(tmp_path):
    data = blob_data(tmp_path)
    logs = tmp_path / "tb"
    cfg = tiny_config(data, tmp_path / "cut.h5", arch="resnet64", epochs=3, log_dir=str(logs))
    interrupt_after(2, cfg)
    train_vision(cfg, resume=True, show_progress=False)
    n_train = _n_train(tmp_path / "cut.h5")
    events = read_events(logs)
    assert steps_of(events, "val/mse") == [n_train, 2 * n_train, 3 * n_train]
    loss_steps = steps_of(events, "train/loss")
    assert loss_steps == sorted(set(loss_steps))


def test_a_resumed_runs_event_file_is_read_after_the_earlier_ones(tmp_path):
    """TensorBoard reads a folder's event files in name order: a file made in the same second as
    an earlier one (here one whose other fields sort last) must still come after it."""
    earlier = f"events.out.tfevents.{int(time.time()):010d}.{'z' * 8}.99999.9"
    (tmp_path / earlier).write_bytes(b"")
    summary_writer(tmp_path).close()
    names = sorted(p.name for p in tmp_path.glob("events.out.tfevents.*"))
    assert len(names) == 2 and names[0] == earlier


def test_cli_options_choose_the_folder_or_none(tmp_path):
    data = blob_data(tmp_path)
    out = tmp_path / "v.h5"
    common = [str(data), "--out", str(out), "--arch", "resnet64", "--epochs", "1",
              "--batch-size", "16", "--num-threads", "1", "--device", "cpu"]
    assert runner.invoke(app, ["train-vision", *common]).exit_code == 0
    assert list(default_log_dir(out).glob("events.out.tfevents.*"))
    other = tmp_path / "logs"
    out.unlink()
    assert runner.invoke(app, ["train-vision", *common, "--tensorboard", str(other)]).exit_code == 0
    assert list(other.glob("events.out.tfevents.*"))
    out2 = tmp_path / "w.h5"
    common[2] = str(out2)
    assert runner.invoke(app, ["train-vision", *common, "--no-tensorboard"]).exit_code == 0
    assert out2.exists() and not default_log_dir(out2).exists()


@pytest.mark.skipif(importlib.util.find_spec("wandb") is not None, reason="wandb is installed")
def test_wandb_without_the_package_is_a_one_line_error(tmp_path):
    with pytest.raises(ConfigError, match=r"retinakit\[wandb\]"):
        start_wandb("proj", tmp_path, "run", {})


def test_wandb_needs_tensorboard_logs():
    with pytest.raises(ConfigError, match="--no-tensorboard"):
        start_wandb("proj", None, "run", {})


@pytest.mark.integration
@pytest.mark.skipif(importlib.util.find_spec("wandb") is None, reason="wandb is not installed")
def test_wandb_offline_mirrors_a_vision_run(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    data = blob_data(tmp_path)
    logs = tmp_path / "tb"
    train_vision(tiny_config(data, tmp_path / "v.h5", arch="resnet64", epochs=1,
                             log_dir=str(logs), wandb="retinakit-test"), show_progress=False)
    assert list((logs / "wandb").glob("offline-run-*"))
    # the process's next run (a sweep's, a seed's) mirrors its own logs again
    train_vision(tiny_config(data, tmp_path / "w.h5", arch="resnet64", epochs=1,
                             log_dir=str(tmp_path / "tb2"), wandb="retinakit-test"),
                 show_progress=False)
    assert list((tmp_path / "tb2" / "wandb").glob("offline-run-*"))
