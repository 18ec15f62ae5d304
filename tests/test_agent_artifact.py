"""Inference-only agent files: the same actions from a few MB, the training state on request."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from retinakit.agent import TrainAgentConfig, load, train_agent
from retinakit.agent.artifact import has_training_state, slim_copy
from retinakit.artifacts import SCHEMA_VERSIONS, read_info
from retinakit.errors import ArtifactError, ConfigError
from retinakit.zoo.registry import add_model

torch.set_num_threads(1)
ZOO = Path(__file__).resolve().parents[1] / "model_cards"


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> Path:
    """A short real DDPG run on dynamics, two seeds (the second is not the primary)."""
    folder = tmp_path_factory.mktemp("slim_agent")
    cfg = TrainAgentConfig(steps=200, learning_starts=100, eval_every=200, eval_episodes=2,
                           buffer_size=500, batch_size=32, seeds=(3, 4))
    return train_agent(cfg, folder / "agent.h5", show_progress=False, plot=False).path


def test_a_slim_copy_acts_the_same_bits_without_the_training_state(agent, tmp_path):
    slim = tmp_path / "slim.h5"
    slim_copy(agent, slim)
    full_agent, slim_agent = load(agent), load(slim)
    states = np.random.default_rng(0).normal(0.0, 2.0, (200, 4)).astype(np.float32)
    np.testing.assert_array_equal(slim_agent.predict(states)[0], full_agent.predict(states)[0])
    np.testing.assert_array_equal(slim_agent.act(states[0]), full_agent.act(states[0]))
    np.testing.assert_array_equal(slim_agent.normaliser.mean, full_agent.normaliser.mean)
    with h5py.File(slim, "r") as fh:
        assert not has_training_state(fh) and list(fh["agents"]) == ["seed_3"]
        assert "model" not in fh["agents/seed_3"] and "actor" in fh["agents/seed_3"]
        assert "curve" in fh
    info, full_info = read_info(slim, "agent"), read_info(agent, "agent")
    assert info.id == full_info.id and info.schema_version == SCHEMA_VERSIONS["agent"] == 2
    assert slim.stat().st_size < agent.stat().st_size / 3
    with h5py.File(agent, "r") as fh:
        assert has_training_state(fh)
    # a copy of a copy is the same agent; another seed is named in one line
    again = tmp_path / "again.h5"
    slim_copy(slim, again)
    np.testing.assert_array_equal(load(again).predict(states)[0], slim_agent.predict(states)[0])
    with pytest.raises(ArtifactError, match="inference-only file keeps seed 3 only, not 4"):
        load(slim, seed=4)
    both = tmp_path / "both.h5"
    slim_copy(agent, both, seeds=[3, 4])
    np.testing.assert_array_equal(load(both, seed=4).predict(states)[0],
                                  load(agent, seed=4).predict(states)[0])


def test_a_schema_1_full_file_still_loads(agent, tmp_path):
    old = tmp_path / "old.h5"
    old.write_bytes(agent.read_bytes())
    with h5py.File(old, "a") as fh:
        fh.attrs["schema_version"] = 1
    states = np.random.default_rng(1).normal(size=(5, 4)).astype(np.float32)
    np.testing.assert_array_equal(load(old).predict(states)[0], load(agent).predict(states)[0])


def test_resume_on_a_slim_file_says_it_holds_no_training_state(agent, tmp_path):
    slim = tmp_path / "slim.h5"
    slim_copy(agent, slim)
    cfg = TrainAgentConfig(steps=200, learning_starts=100, eval_every=200, eval_episodes=2,
                           buffer_size=500, batch_size=32, seeds=(3, 4))
    with pytest.raises(ConfigError, match="holds no training state to resume from"):
        train_agent(cfg, slim, resume=True, show_progress=False, plot=False)


def test_zoo_add_is_inference_only_unless_asked(agent, tmp_path):
    entry = add_model("ddpg", agent, root=tmp_path)
    with h5py.File(tmp_path / entry.checkpoint, "r") as fh:
        assert not has_training_state(fh) and "model" not in fh["agents/seed_3"]
    entry = add_model("ddpg_full", agent, root=tmp_path, with_training_state=True)
    with h5py.File(tmp_path / entry.checkpoint, "r") as fh:
        assert has_training_state(fh) and list(fh["agents"]) == ["seed_3", "seed_4"]
        assert fh["agents/seed_4/model"].dtype == np.uint8


def test_the_shipped_zoo_is_small_and_its_agents_inference_only():
    files = [p for p in ZOO.rglob("*") if p.is_file()]
    assert max(p.stat().st_size for p in files) <= 4_000_000
    assert sum(p.stat().st_size for p in files) <= 15_000_000
    for path in ZOO.glob("ddpg_*/*.h5"):
        with h5py.File(path, "r") as fh:
            assert not has_training_state(fh), path
        load(path)


def test_a_best_snapshot_copy_acts_as_that_snapshot_and_says_so(agent, tmp_path):
    """`zoo add --snapshot best` (SB3 EvalCallback's best_model): the zoo copy's agent is the
    primary seed's best snapshot, loaded by default, and the file, the evaluation's record and
    the zoo entry's description say which step it is from."""
    entry = add_model("ddpg_best", agent, root=tmp_path, description="a test agent.",
                      snapshot="best")
    copy = tmp_path / entry.checkpoint
    best, final = load(agent, snapshot="best"), load(agent)
    states = np.random.default_rng(2).normal(0.0, 2.0, (100, 4)).astype(np.float32)
    np.testing.assert_array_equal(load(copy).predict(states)[0], best.predict(states)[0])
    np.testing.assert_array_equal(load(copy, snapshot="best").predict(states)[0],
                                  best.predict(states)[0])
    np.testing.assert_array_equal(load(copy).normaliser.mean, best.normaliser.mean)
    assert load(copy).attrs["snapshot"] == "best" and final.attrs["snapshot"] == "final"
    with h5py.File(agent, "r") as fh:
        step = int(fh["agents/seed_3/best"].attrs["step"])
    with h5py.File(copy, "r") as fh:
        assert fh.attrs["snapshot"] == "best" and list(fh["agents"]) == ["seed_3"]
        assert int(fh["agents/seed_3"].attrs["snapshot_step"]) == step
        assert "best" not in fh["agents/seed_3"]
    assert entry.description == "a test agent."
    card = (tmp_path / entry.card).read_text()
    assert f"a test agent. Its agent: seed 3's best snapshot ({step:,} steps" in card
    with pytest.raises(ConfigError, match="inference-only copy only"):
        add_model("x", agent, root=tmp_path, snapshot="best", with_training_state=True)
