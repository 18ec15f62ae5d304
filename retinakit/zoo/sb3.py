"""``retinakit export --format sb3``: an agent as stable-baselines3 itself saves and loads it.

Written into the output folder, rl-zoo3's way:

- ``<name>.zip``: SB3's own ``model.save`` of a plain ``DDPG`` / ``TD3`` / ``SAC`` holding the
  agent's networks and optimiser states, loaded by ``stable_baselines3.DDPG.load`` (``TD3``,
  ``SAC``) with nothing of retinakit imported. SB3's stock policies have neither LayerNorm nor
  the critic's late action input, so the zip carries retinakit's policy classes *by value*
  (cloudpickle pickles ``retinakit.agent.policies`` into the zip as code; those classes build
  on SB3 and torch only). Its ``policy_kwargs`` are the training run's.
- ``vecnormalize.pkl``: SB3's ``VecNormalize`` (``VecNormalize.load(path, venv)``) with the
  agent's running mean and variance of the state, ``clip_obs`` and ``epsilon``, frozen
  (``training=False``), rewards not normalised.
- ``env_kwargs.json``: the keyword arguments of ``gymnasium.make("retinakit/HandEye-v0", ...)``
  for the environment the agent was trained in (the environment itself is retinakit's).

Only dynamics agents are exported this way: their state is the registered environment's own
observation and every dimension is standardised, as VecNormalize does. Before anything is
written, the saved zip and statistics are loaded back with SB3's classes and their actions
compared with retinakit's on sample states. An inference-only agent file (a zoo copy: actor
and normaliser only) exports its actor; the zip's critics are then SB3's fresh ones.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.config import require

#: The statistics file's name, as rl-zoo3 names it.
VECNORMALIZE_FILE = "vecnormalize.pkl"
ENV_KWARGS_FILE = "env_kwargs.json"


def sb3_env_kwargs(agent: Any) -> dict[str, Any]:
    """``gymnasium.make(ENV_ID, **kwargs)`` of the environment an agent was trained in."""
    config = agent.config
    kwargs: dict[str, Any] = {
        "observation": "dynamics",
        "locator": agent.locator or "oracle",
        "max_episode_steps": int(agent.attrs.get("episode_steps", config.get("episode_steps", 5))),
        "object": str(config.get("object", "cube")),
    }
    for name in ("width", "height"):
        size = int(agent.attrs.get(f"image_{name}", 0) or 0)
        if size:
            kwargs[name] = size
    return kwargs


def _make_venv(env_kwargs: dict[str, Any]):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from retinakit.sim import ENV_ID

    return DummyVecEnv([lambda: gym.make(ENV_ID, **env_kwargs)])


def _plain_model(agent: Any, venv: Any) -> Any:
    """A stock SB3 model of the agent's algorithm with its networks and optimiser states (an
    inference-only file: its actor, the critics as SB3 initialises them)."""
    from retinakit.agent.algorithms import sb3_class

    src = agent.model
    if not hasattr(src, "get_parameters"):
        return _plain_model_of_actor(agent, venv)
    kwargs: dict[str, Any] = dict(
        learning_rate=src.learning_rate,
        buffer_size=int(src.buffer_size),
        learning_starts=int(src.learning_starts),
        batch_size=int(src.batch_size),
        tau=float(src.tau),
        gamma=float(src.gamma),
        train_freq=tuple(src.train_freq),
        gradient_steps=int(src.gradient_steps),
        policy_kwargs=dict(src.policy_kwargs),
        device="cpu",
    )
    if agent.algorithm == "td3":
        kwargs.update(
            policy_delay=int(src.policy_delay),
            target_policy_noise=float(src.target_policy_noise),
            target_noise_clip=float(src.target_noise_clip),
        )
    if agent.algorithm == "sac":
        kwargs.update(target_entropy=float(src.target_entropy))
    plain = sb3_class(agent.algorithm)(type(src.policy), venv, **kwargs)
    plain.set_parameters(src.get_parameters(), exact_match=True, device="cpu")
    if agent.algorithm == "sac" and getattr(src, "log_ent_coef", None) is not None:
        plain.log_ent_coef.data.copy_(src.log_ent_coef.detach().cpu())
    plain.num_timesteps = int(src.num_timesteps)
    plain._n_updates = int(src._n_updates)
    return plain


def _plain_model_of_actor(agent: Any, venv: Any) -> Any:
    """A stock SB3 model with an inference-only file's actor (and actor target), the rest of
    it built from the training config (the critics untrained: the file has none)."""
    from retinakit.agent.algorithms import policy_class, sb3_class

    require(agent.algorithm != "sac", f"{agent.path}: an inference-only SAC agent")
    config = agent.config
    plain = sb3_class(agent.algorithm)(
        policy_class(agent.algorithm), venv,
        learning_rate=float(config.get("actor_lr", 1e-4)),
        buffer_size=int(config.get("buffer_size", 100_000)),
        learning_starts=int(config.get("learning_starts", 2000)),
        batch_size=int(config.get("batch_size", 128)),
        tau=float(config.get("tau", 0.001)), gamma=float(config.get("gamma", 0.99)),
        policy_kwargs=dict(
            net_arch=[int(h) for h in config.get("hidden", (400, 300))],
            layer_norm=bool(config.get("layer_norm", True)),
            critic_learning_rate=float(config.get("critic_lr", 1e-3)),
            critic_weight_decay=float(config.get("critic_weight_decay", 0.01)),
        ),
        device="cpu",
    )
    weights = agent.model.actor.state_dict()
    plain.actor.load_state_dict(weights)
    plain.actor_target.load_state_dict(weights)
    return plain


def _frozen_normaliser(venv: Any, stats: Any):
    from stable_baselines3.common.vec_env import VecNormalize

    wrapped = VecNormalize(
        venv, training=False, norm_obs=True, norm_reward=False,
        clip_obs=float(stats.clip), epsilon=float(stats.epsilon),
    )
    wrapped.obs_rms.mean = np.asarray(stats.mean, dtype=np.float64).copy()
    wrapped.obs_rms.var = np.asarray(stats.var, dtype=np.float64).copy()
    wrapped.obs_rms.count = float(stats.count)
    return wrapped


def _save_by_value(model: Any, path: Path) -> None:
    """``model.save(path)`` with retinakit's policy classes pickled as code into the zip."""
    import cloudpickle

    from retinakit.agent import policies

    cloudpickle.register_pickle_by_value(policies)
    try:
        model.save(path)
    finally:
        cloudpickle.unregister_pickle_by_value(policies)


def sb3_actions(algorithm: str, folder: Path, name: str, states: np.ndarray) -> np.ndarray:
    """The actions SB3 alone gives for raw ``states`` from an export in ``folder``."""
    from stable_baselines3.common.vec_env import VecNormalize

    from retinakit.agent.algorithms import sb3_class

    kwargs = json.loads((folder / ENV_KWARGS_FILE).read_text())
    venv = _make_venv(kwargs)
    try:
        normaliser = VecNormalize.load(str(folder / VECNORMALIZE_FILE), venv)
        model = sb3_class(algorithm).load(folder / f"{name}.zip", device="cpu")
        actions, _ = model.predict(normaliser.normalize_obs(states), deterministic=True)
    finally:
        venv.close()
    return np.asarray(actions)


def export_sb3(
    artifact: str | os.PathLike, out: str | os.PathLike, name: str, *, batch: int = 4,
    seed: int = 0, tolerance: float = 1e-5,
) -> tuple[Path, list[Path], float, tuple[int, ...], tuple[int, ...]]:
    """Write ``<out>/<name>.zip``, ``vecnormalize.pkl`` and ``env_kwargs.json`` of an agent.

    Returns the zip, the files beside it, the largest difference between SB3's and
    retinakit's actions on ``batch`` sample states, and the sample's and actions' shapes;
    nothing is written when that difference exceeds ``tolerance``."""
    from retinakit.agent import load

    agent = load(artifact)
    require(
        agent.state == "dynamics",
        f"{artifact}: --format sb3 exports dynamics agents (the registered environment's own "
        f"state), this one takes {agent.state} states (use --format torchscript or onnx)",
    )
    require(
        bool(np.all(agent.normaliser.mask)) or not agent.normaliser.mask.any(),
        f"{artifact}: its normaliser standardises only some dimensions, which SB3's "
        "VecNormalize cannot express",
    )
    env_kwargs = sb3_env_kwargs(agent)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    states = rng.normal(0.0, 1.0, (batch, agent.obs_dim)).astype(np.float32)
    expected = np.asarray(agent.predict(states)[0])
    # Written into a scratch folder beside the target, checked, then moved: a failed check
    # leaves nothing behind.
    scratch = Path(tempfile.mkdtemp(dir=out, prefix=f".{name}.sb3."))
    try:
        venv = _make_venv(env_kwargs)
        try:
            plain = _plain_model(agent, venv)
            _save_by_value(plain, scratch / f"{name}.zip")
            normaliser = _frozen_normaliser(venv, agent.normaliser)
            if not agent.normaliser.mask.any():  # trained with normalise=False
                normaliser.norm_obs = False
            normaliser.save(str(scratch / VECNORMALIZE_FILE))
        finally:
            venv.close()
        (scratch / ENV_KWARGS_FILE).write_text(json.dumps(env_kwargs, indent=1, sort_keys=True))
        got = sb3_actions(agent.algorithm, scratch, name, states)
        diff = float(np.max(np.abs(got - expected))) if got.shape == expected.shape else np.inf
        require(
            diff <= tolerance,
            f"sb3 export's actions differ from retinakit's by {diff:.3g} (> tolerance "
            f"{tolerance:g}); nothing written",
        )
        written = []
        for file in (f"{name}.zip", VECNORMALIZE_FILE, ENV_KWARGS_FILE):
            os.replace(scratch / file, out / file)
            written.append(out / file)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return written[0], written[1:], diff, tuple(states.shape), tuple(expected.shape)
