"""Tests of `train-agent --algo td3|sac` (retinakit/agent/algorithms.py): the paper's networks
under SB3's TD3 and SAC, checkpoints and resume, the artifact's algorithm, and DDPG as before."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC, TD3
from typer.testing import CliRunner

from retinakit.agent import actor_module, load
from retinakit.agent.algorithms import ALGORITHMS, algorithm_of, deterministic_actor
from retinakit.agent.policies import (
    LateActionCritic,
    LayerNormSACActor,
    PaperSAC,
    PaperSACPolicy,
    PaperTD3,
)
from retinakit.agent.train import checkpoint_dir, stored_config, train_agent
from retinakit.artifacts import open_artifact, read_info
from retinakit.errors import ConfigError
from retinakit_cli.main import app
from tests.test_agent_train import tiny_config, train_interrupted_at_evaluation

torch.set_num_threads(1)
runner = CliRunner()
STATES = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_algorithm_trains_checkpoints_resumes_and_loads(algo, tmp_path, monkeypatch):
    out = tmp_path / f"{algo}.h5"
    cfg = tiny_config(algo=algo, steps=300, eval_every=150)
    train_interrupted_at_evaluation(cfg, out, monkeypatch)  # at step 150
    state = json.loads((checkpoint_dir(out) / "seed_0" / "state.json").read_text())
    assert state["steps_done"] == 150 and not state["finished"]
    result = train_agent(cfg, out, resume=True, show_progress=False)
    # the interrupted evaluation's point is taken on resume (train-agent's segments)
    np.testing.assert_array_equal(result.steps, [0, 150, 300])
    info = read_info(out, "agent")
    assert info.config["algo"] == algo and algorithm_of(info.config) == algo
    with open_artifact(out, "agent") as fh:
        assert fh.attrs["algorithm"] == algo
        # SB3 counts TD3's critic updates (the actor every second one); 1 per step after the
        # 100 warm-up steps, none lost to the interruption at 150
        assert fh["agents/seed_0"].attrs["updates"] == 50 + 150
    agent = load(out)
    assert agent.algorithm == algo and isinstance(agent.model, {"td3": PaperTD3,
                                                                "sac": PaperSAC}[algo])
    assert isinstance(agent.model.critic, LateActionCritic)
    assert agent.model.critic.n_critics == 2
    assert any(isinstance(m, torch.nn.LayerNorm) for m in agent.model.actor.modules())
    # the paper's rates: actor 1e-4, critic 1e-3 with L2 0.01 on the critic only
    assert agent.model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    critic_group = agent.model.critic.optimizer.param_groups[0]
    assert critic_group["lr"] == pytest.approx(1e-3)
    assert critic_group["weight_decay"] == pytest.approx(0.01)
    # noiseless actions: deterministic, and the exported actor gives the same
    first, again = agent.predict(STATES)[0], agent.predict(STATES)[0]
    np.testing.assert_array_equal(first, again)
    module, dim = actor_module(agent)
    with torch.no_grad():
        exported = module(torch.from_numpy(STATES)).numpy()
    np.testing.assert_allclose(exported, first, atol=1e-6)
    assert dim == 4


def test_td3_keeps_sb3s_smoothing_and_delay_and_sac_its_entropy(tmp_path):
    td3 = load(train_agent(tiny_config(algo="td3", steps=150, eval_every=150),
                           tmp_path / "t.h5", show_progress=False, plot=False).path).model
    assert isinstance(td3, TD3) and td3.policy_delay == 2
    assert (td3.target_policy_noise, td3.target_noise_clip) == (0.2, 0.5)
    sac = load(train_agent(tiny_config(algo="sac", steps=150, eval_every=150),
                           tmp_path / "s.h5", show_progress=False, plot=False).path).model
    assert isinstance(sac, SAC) and isinstance(sac.policy, PaperSACPolicy)
    assert isinstance(sac.actor, LayerNormSACActor)
    assert [m.out_features for m in sac.actor.latent_pi if isinstance(m, torch.nn.Linear)] == [
        400, 300]
    assert sac.log_ent_coef is not None and sac.target_entropy == -2.0
    # the entropy coefficient's optimiser follows the critic's rate
    assert sac.ent_coef_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    # the deterministic action is the squashed mean, not a sample
    with torch.no_grad():
        mean = deterministic_actor(sac)(torch.from_numpy(STATES)).numpy()
    np.testing.assert_allclose(sac.predict(STATES, deterministic=True)[0], mean, atol=1e-6)


def test_ddpg_stays_the_default_and_its_config_has_no_algo(tmp_path):
    cfg = tiny_config(steps=100, eval_every=100)
    assert cfg.algo == "ddpg" == ALGORITHMS[0]
    assert "algo" not in stored_config(cfg)  # older DDPG files stay resumable
    assert stored_config(tiny_config(algo="sac"))["algo"] == "sac"
    out = train_agent(cfg, tmp_path / "d.h5", show_progress=False, plot=False).path
    assert "algo" not in read_info(out, "agent").config
    assert load(out).algorithm == "ddpg"
    assert algorithm_of({}) == "ddpg"


def test_bad_algorithm_options_get_one_line_errors():
    with pytest.raises(ConfigError, match="--algo: expected one of ddpg, td3, sac"):
        tiny_config(algo="ppo")
    with pytest.raises(ConfigError, match="only DDPG has retinakit's own updates"):
        tiny_config(algo="td3", update="compiled")
    tiny_config(algo="sac", update="sb3")  # SB3's own update: what TD3 and SAC take anyway


def test_cli_train_agent_algo(tmp_path):
    out = tmp_path / "cli.h5"
    res = runner.invoke(app, ["train-agent", "--algo", "td3", "--steps", "60",
                              "--learning-starts", "30", "--eval-every", "60",
                              "--eval-episodes", "1", "--batch-size", "16", "--buffer-size",
                              "200", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert load(out).algorithm == "td3"
    res = runner.invoke(app, ["train-agent", "--algo", "a2c", "--out", str(tmp_path / "x.h5")])
    assert res.exit_code == 1 and "--algo: expected one of" in res.output
    assert "Traceback" not in res.output


def test_inference_only_copies_keep_td3s_actor_and_refuse_sacs(tmp_path):
    from retinakit.agent.artifact import slim_copy
    from retinakit.errors import ArtifactError

    td3 = train_agent(tiny_config(algo="td3", steps=150, eval_every=150), tmp_path / "t.h5",
                      show_progress=False, plot=False).path
    slim_copy(td3, tmp_path / "t_slim.h5")
    np.testing.assert_array_equal(load(tmp_path / "t_slim.h5").predict(STATES)[0],
                                  load(td3).predict(STATES)[0])
    sac = train_agent(tiny_config(algo="sac", steps=150, eval_every=150), tmp_path / "s.h5",
                      show_progress=False, plot=False).path
    with pytest.raises(ArtifactError, match="a SAC agent is kept whole"):
        slim_copy(sac, tmp_path / "s_slim.h5")
