"""Tests of `export --format sb3` (retinakit/zoo/sb3.py): the zip and vecnormalize.pkl load and run
in the registered environment with SB3 alone, giving retinakit's actions."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.agent import load
from retinakit.agent.train import train_agent
from retinakit.errors import ConfigError
from retinakit.zoo.export import ExportConfig, export_model
from retinakit_cli.main import app
from tests.test_agent_train import tiny_config

torch.set_num_threads(1)
runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
# Three agents trained, then SB3 in a fresh interpreter of its own (a reader environment):
# an end-to-end check, run beside the others by make test-integration (.ci/run's second step).
pytestmark = pytest.mark.integration

#: Run in a fresh interpreter where importing retinakit's agent code fails: SB3, gymnasium and
#: the environment's registration (retinakit.sim) only. It runs a few steps of the registered
#: environment with the exported agent and writes the raw states and actions.
SB3_ALONE = textwrap.dedent(
    """
    import json, sys
    sys.modules["retinakit.agent"] = None  # any import of retinakit's agent code now fails
    import gymnasium as gym
    import numpy as np
    import stable_baselines3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    import retinakit.sim  # registers retinakit/HandEye-v0

    algo, folder, name, out = sys.argv[1:5]
    kwargs = json.load(open(f"{folder}/env_kwargs.json"))
    venv = DummyVecEnv([lambda: gym.make("retinakit/HandEye-v0", **kwargs)])
    venv.seed(123)
    env = VecNormalize.load(f"{folder}/vecnormalize.pkl", venv)
    cls = {"ddpg": stable_baselines3.DDPG, "td3": stable_baselines3.TD3,
           "sac": stable_baselines3.SAC}[algo]
    model = cls.load(f"{folder}/{name}.zip", device="cpu")
    obs = env.reset()
    raw, actions = [], []
    for _ in range(6):
        raw.append(env.get_original_obs()[0])
        action, _ = model.predict(obs, deterministic=True)
        actions.append(action[0])
        obs, _, _, _ = env.step(action)
    assert not any(m.startswith("retinakit.agent") for m in sys.modules if sys.modules[m])
    np.savez(out, raw=np.array(raw), actions=np.array(actions),
             policy=type(model.policy).__name__)
    """
)


ALGOS = ("ddpg", "td3", "sac")


def run_sb3_alone(runs: list[tuple[str, Path, str, Path]]) -> list[dict]:
    """SB3_ALONE for each (algo, folder, name, out), one after another in one fresh
    interpreter (each in a namespace of its own, as a process of its own would give it)."""
    script = "import sys\n" + "".join(
        f"sys.argv = ['sb3_alone', {algo!r}, {str(folder)!r}, {name!r}, {str(out)!r}]\n"
        f"exec(compile(SB3_ALONE, 'sb3_alone', 'exec'), {{'__name__': '__main__'}})\n"
        for algo, folder, name, out in runs)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", f"SB3_ALONE = {SB3_ALONE!r}\n{script}"],
        capture_output=True, text=True, env=env, cwd=runs[0][1], timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [dict(np.load(out)) for *_, out in runs]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Per algorithm: a tiny trained agent, its SB3 export, and what SB3 alone made of it (one
    fresh interpreter runs the three: an interpreter's start is most of such a check)."""
    found = {}
    for algo in ALGOS:
        folder = tmp_path_factory.mktemp(f"sb3_{algo}")
        agent_path = train_agent(tiny_config(algo=algo, steps=300, eval_every=300),
                                 folder / "agent.h5", show_progress=False, plot=False).path
        result = export_model(ExportConfig(artifact=str(agent_path), format="sb3",
                                           out=str(folder / "exported")))
        found[algo] = (agent_path, result)
    runs = [(algo, result.path.parent, "agent", agent_path.parent / "sb3.npz")
            for algo, (agent_path, result) in found.items()]
    got = run_sb3_alone(runs)
    return {algo: (*found[algo], g) for algo, g in zip(ALGOS, got, strict=True)}


@pytest.mark.parametrize("algo", ALGOS)
def test_sb3_export_runs_under_sb3_alone_with_retinakits_actions(algo, exported):
    agent_path, result, got = exported[algo]
    folder = agent_path.parent / "exported"
    assert result.path == folder / "agent.zip" and result.max_abs_diff <= 1e-5
    assert [p.name for p in result.extras] == ["vecnormalize.pkl", "env_kwargs.json"]
    assert result.card.exists()
    assert json.loads((folder / "env_kwargs.json").read_text())["observation"] == "dynamics"
    assert str(got["policy"]) == ("PaperSACPolicy" if algo == "sac" else "PaperPolicy")
    agent = load(agent_path)
    expected = agent.predict(got["raw"])[0]
    np.testing.assert_allclose(got["actions"], expected, atol=1e-6)
    # the states moved: the agent acted in the environment, not on one state six times
    assert len({tuple(np.round(s, 5)) for s in got["raw"]}) > 1


def test_sb3_export_of_a_features_agent_is_refused(exported, tmp_path):
    agent_path = Path(shutil.copy(exported["ddpg"][0], tmp_path / "a.h5"))
    with h5py.File(agent_path, "a") as fh:  # as a features agent records itself
        fh.attrs["state"] = "features"
    with pytest.raises(ConfigError, match="--format sb3 exports dynamics agents"):
        export_model(ExportConfig(artifact=str(agent_path), format="sb3",
                                  out=str(tmp_path / "x")))
    assert not (tmp_path / "x" / "a.zip").exists()


def test_cli_export_sb3(exported, tmp_path):
    agent_path = shutil.copy(exported["td3"][0], tmp_path / "a.h5")
    res = runner.invoke(app, ["export", str(agent_path), "--format", "sb3", "--out",
                              str(tmp_path / "e")])
    assert res.exit_code == 0, res.output
    assert "vecnormalize.pkl" in res.output and (tmp_path / "e" / "a.zip").exists()
