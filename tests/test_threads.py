"""Tests of the thread-count rule (retinakit/threads.py): what 0 stands for, and that an agent
trains to the same bits on one thread or two (so the count is a runtime setting)."""

from __future__ import annotations

import os

import numpy as np
import torch

from retinakit.agent import load
from retinakit.agent.train import train_agent
from retinakit.threads import cpu_threads, set_threads
from tests.test_agent_train import tiny_config, train_interrupted_at_evaluation


def test_zero_means_omp_num_threads_else_every_core(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert cpu_threads(0) == 3
    assert cpu_threads(2) == 2  # an explicit count wins
    every_core = len(os.sched_getaffinity(0))
    for unusable in ("", "0", "two"):
        monkeypatch.setenv("OMP_NUM_THREADS", unusable)
        assert cpu_threads(0) == every_core
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert cpu_threads(0) == every_core
    before = torch.get_num_threads()
    try:
        assert set_threads(1) == 1 and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def paper_sized(**kw):
    """A short run at the paper's batch (128) and layer sizes, where torch could split the
    matrix products across threads."""
    return tiny_config(steps=260, learning_starts=130, batch_size=128, eval_every=260,
                       eval_episodes=2, **kw)


def test_one_or_two_threads_train_the_same_agent(tmp_path):
    before = torch.get_num_threads()
    try:
        one = train_agent(paper_sized(torch_threads=1), tmp_path / "one.h5", show_progress=False)
        two = train_agent(paper_sized(torch_threads=2), tmp_path / "two.h5", show_progress=False)
    finally:
        torch.set_num_threads(before)
    np.testing.assert_array_equal(one.rewards, two.rewards)
    a, b = load(one.path), load(two.path)
    for name, tensor in a.model.policy.state_dict().items():
        assert torch.equal(tensor, b.model.policy.state_dict()[name]), name
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 4)).astype(np.float32)
    np.testing.assert_array_equal(a.predict(obs)[0], b.predict(obs)[0])


def test_resume_may_change_the_thread_count(tmp_path, monkeypatch):
    out = tmp_path / "agent.h5"
    train_interrupted_at_evaluation(tiny_config(torch_threads=1), out, monkeypatch)
    before = torch.get_num_threads()
    try:
        result = train_agent(tiny_config(torch_threads=2), out, resume=True, show_progress=False)
    finally:
        torch.set_num_threads(before)
    np.testing.assert_array_equal(result.steps, [0, 200, 400])  # 200's point taken on resume
