"""``train-agent``: DDPG on the hand-eye environment, as the paper trains it (III.C, IV), or
TD3 or SAC on the same networks (``algo``; :mod:`retinakit.agent.algorithms`).

One run per seed: ``learning_starts`` steps of noise-driven exploration, then one environment
step and one gradient step at a time; every ``eval_every`` steps ``eval_episodes`` noiseless
episodes on a separate environment give one point of the learning curve. A checkpoint (model,
replay buffer, state statistics, curve, step) is kept in ``<out>.checkpoint/`` at every
evaluation, so ``resume=True`` continues a run where it stopped. The run is cut into segments
at the evaluations, and each segment starts from its checkpoint alone: fresh episodes and
random streams seeded by the seed and the step (:func:`_start_segment`). So a run killed at any
moment and resumed trains the same agent, bit for bit, as an uninterrupted one; an
interruption mid-segment loses that segment's steps (its checkpoint is the one before). Each
seed also keeps its best-evaluated snapshot (the agent at its best curve point:
DDPG can fall apart late in training, and the curve's episodes are not Table V's), as SB3's
``EvalCallback`` keeps ``best_model`` (replaced when a noiseless evaluation's mean reward beats
every earlier one), with its state statistics. Every logging interval adds a row of training
diagnostics (:mod:`retinakit.agent.diagnostics`) to the seed's history. The result is
one ``agent`` artifact holding every seed (see :mod:`retinakit.agent.artifact`) and a Fig.
5/8-style PNG of the curve(s).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.agent.algorithms import (
    DEFAULT_ALGORITHM,
    TITLES,
    check_algorithm,
    model_class,
    new_model,
)
from retinakit.agent.artifact import (
    embed_vision_model,
    model_to_bytes,
    write_diagnostics,
    write_seed_group,
)
from retinakit.agent.diagnostics import (
    append_row,
    interval_row,
    new_history,
    record_row,
    recorder_of,
)
from retinakit.agent.episodes import episodes_summary
from retinakit.agent.fast_update import UPDATE_MODES
from retinakit.agent.noise import NoiseDecayCallback, ScaledNormalNoise
from retinakit.agent.normalise import MaskedVecNormalize, NormaliserStats, stats_of
from retinakit.agent.states import (
    STATES,
    SubprocessEnv,
    is_features,
    load_vision_model,
    make_state_env,
    needs_images,
    normalise_mask,
    vision_image_size,
)
from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    differences_text,
    finished_run,
    guard_output,
    kill_point,
    on_existing_of,
    open_artifact,
    parent_record,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import config_to_dict, require
from retinakit.errors import ConfigError
from retinakit.progress import progress_bar, terminate_as_interrupt
from retinakit.run_log import (
    AGENT_LOG_EVERY_STEPS,
    agent_log_dir,
    agent_log_interval,
    agent_logger,
    finish_wandb,
    log_agent_eval,
    start_wandb,
    success_monitor,
)
from retinakit.sim.objects import check_objects
from retinakit.threads import set_threads

#: Evaluation episodes use these seeds (plus 0, 1, ...), the same for every seed and period.
EVAL_SEED = 1_000_000
TRAIN_LOCATORS = ("oracle", "threshold")


@dataclass
class TrainAgentConfig:
    """Options of :func:`train_agent` (defaults: the paper's, docs/design.md "Agent")."""

    #: "dynamics" ([u, v, x, y] from a locator), "features" (ResNet features + x, y) or
    #: "features+uv" (ResNet features + the ResNet's (u, v) + x, y).
    state: str = "dynamics"
    #: Locator of (u, v) for dynamics states: "oracle" or "threshold".
    locator: str = "oracle"
    #: A ``vision_model`` artifact (required for features states).
    vision: str | None = None
    #: Environment steps per seed (the paper: 100k).
    steps: int = 100_000
    #: Seeds, one agent each; the first is the artifact's primary agent.
    seeds: tuple[int, ...] = (0,)
    #: Evaluate every this many steps (and at step 0 and at the end).
    eval_every: int = 5000
    #: Noiseless episodes per evaluation (the paper: 20).
    eval_episodes: int = 20
    #: Steps per episode (the paper: 5).
    episode_steps: int = 5
    #: Camera image size; None: the environment's default (1280 x 800).
    width: int | None = None
    height: int | None = None
    #: Training object (cube as the paper): any object spec (``retinakit.sim.objects``: a
    #: file, a set, a comma list). A features agent learns from the images, so it centres what
    #: it was trained on; a dynamics agent sees only (u, v, x, y), whatever the object.
    object: str = "cube"
    #: Uniform scale of a URDF or mesh file named by ``object``.
    object_scale: float = 1.0
    #: Domain randomisation, the factors drawn per episode (objects, colours, table, light,
    #: camera; ``retinakit.sim.appearance``). Empty: the paper's scene.
    randomise: tuple[str, ...] = ()
    #: The table top (``HandEyeConfig.table``): default, a set (train, procedural, ...), a
    #: texture, an image file or R,G,B.
    table: str = "default"
    #: The algorithm: "ddpg" (the paper's), "td3" or "sac" (SB3's, on the same networks;
    #: retinakit/agent/algorithms.py). Stored only when not "ddpg".
    algo: str = DEFAULT_ALGORITHM
    #: Adam learning rate of the actor.
    actor_lr: float = 1e-4
    #: Adam learning rate of the critic.
    critic_lr: float = 1e-3
    #: L2 weight decay of the critic only.
    critic_weight_decay: float = 0.01
    #: Soft target update coefficient.
    tau: float = 0.001
    #: Discount factor.
    gamma: float = 0.99
    #: Clip the actor's and the critic's loss gradient each to this global L2 norm before
    #: Adam (``clip_grad_norm_``; SB3's ``max_grad_norm`` of PPO/A2C); None: none (the paper).
    grad_clip: float | None = None
    #: TD3's target policy smoothing: Gaussian noise of this std, clipped at
    #: +-target_noise_clip, on the target actor's action in the critic's target (DDPG, TD3);
    #: None: the algorithm's own (DDPG: none, the paper; TD3: SB3's 0.2).
    target_policy_noise: float | None = None
    target_noise_clip: float = 0.5
    #: Replay buffer capacity (transitions).
    buffer_size: int = 100_000
    #: Minibatch size.
    batch_size: int = 128
    #: Environment steps between updates, and gradient steps per update.
    train_freq: int = 1
    gradient_steps: int = 1
    #: Gaussian action noise standard deviation.
    noise_sigma: float = 0.2
    #: Noise multiplier: linear from initial to final over the first noise_decay_fraction.
    noise_initial: float = 1.0
    noise_final: float = 0.02
    noise_decay_fraction: float = 0.75
    #: Steps of exploration before the first update (the paper: 2k).
    learning_starts: int = 2000
    #: Warm-up actions: "noise" (drawn from the noise function, the paper) or "uniform".
    warmup: str = "noise"
    #: Standardise the state by a running mean/std (features: only x, y).
    normalise: bool = True
    #: Features states: standardise the ResNet features too (the paper leaves them as they come
    #: out of the network, which suits ResNet64's; ResNet128's spread 0.02-0.21 around 0.47).
    standardise_features: bool = False
    #: Clip standardised dimensions to +-this.
    clip_obs: float = 5.0
    #: Hidden layer widths of actor and critic (Tables III/IV: 400, 300) and LayerNorm.
    hidden: tuple[int, ...] = (400, 300)
    layer_norm: bool = True
    #: How a gradient step is computed (the same maths each time): "fused" (hand-fused, fast;
    #: retinakit/agent/fast_update.py), "compiled" (the fused step through torch.compile),
    #: "autograd" or "sb3" (SB3's own TD3.train). DDPG only: TD3 and SAC take SB3's own
    #: updates (leave it at its default, or "sb3").
    update: str = "fused"
    #: Parallel training environments; the paper: 1. Rendering states run them in
    #: subprocesses (one EGL renderer each); features states then compute all their states in
    #: one batch per step (retinakit/agent/batched.py). Each vector step stores n_envs
    #: transitions and takes gradient_steps updates.
    n_envs: int = 1
    #: torch threads (0: OMP_NUM_THREADS where set, else every core; :mod:`retinakit.threads`).
    #: A runtime setting: the same agent on any count, so --resume may change it.
    torch_threads: int = 0
    #: torch device for the networks.
    device: str = "cpu"

    def __post_init__(self) -> None:
        self.seeds = tuple(int(s) for s in self.seeds)
        self.hidden = tuple(int(h) for h in self.hidden)
        if isinstance(self.randomise, str):
            self.randomise = tuple(f for f in self.randomise.split(",") if f)
        self.randomise = tuple(str(f) for f in self.randomise)
        self.validate()

    def validate(self) -> None:
        """One-line ConfigError for an invalid or inconsistent option."""
        require(
            self.state in STATES,
            f"--state: expected one of {', '.join(STATES)}, found {self.state!r}",
        )
        if self.state == "dynamics":
            require(
                self.locator in TRAIN_LOCATORS,
                f"--locator: expected one of {', '.join(TRAIN_LOCATORS)} for training, found "
                f"{self.locator!r} (agents are trained on dynamics and evaluated with vision)",
            )
            require(
                self.vision is None,
                "--vision: only used with --state features (evaluate a dynamics agent with "
                "the vision system by `retinakit evaluate AGENT --locator vision --vision V`)",
            )
            require(not self.standardise_features,
                    "--standardise-features: only used with a features state")
        else:
            require(
                self.vision is not None,
                f"--state {self.state} needs a vision model: pass --vision vision.h5",
            )
        require(
            len(self.seeds) >= 1 and len(set(self.seeds)) == len(self.seeds),
            f"--seeds: expected distinct seeds, found {list(self.seeds)}",
        )
        require(self.steps >= 1, f"--steps: expected >= 1, found {self.steps}")
        require(self.eval_every >= 1, f"--eval-every: expected >= 1, found {self.eval_every}")
        require(
            self.eval_episodes >= 1, f"--eval-episodes: expected >= 1, found {self.eval_episodes}"
        )
        require(
            self.episode_steps >= 1, f"episode_steps: expected >= 1, found {self.episode_steps}"
        )
        require(
            0 <= self.learning_starts,
            f"learning_starts: expected >= 0, found {self.learning_starts}",
        )
        require(
            self.batch_size >= 1 and self.buffer_size >= self.batch_size,
            f"batch_size/buffer_size: expected 1 <= batch <= buffer, found "
            f"{self.batch_size}/{self.buffer_size}",
        )
        require(0 < self.tau <= 1, f"tau: expected (0, 1], found {self.tau}")
        require(0 <= self.gamma <= 1, f"gamma: expected [0, 1], found {self.gamma}")
        require(self.actor_lr > 0, f"--actor-lr: expected > 0, found {self.actor_lr}")
        require(self.grad_clip is None or self.grad_clip > 0,
                f"--grad-clip: expected a norm > 0 (leave it out for none), found "
                f"{self.grad_clip}")
        require(self.target_policy_noise is None or self.target_policy_noise >= 0,
                f"--target-policy-noise: expected a std >= 0, found {self.target_policy_noise}")
        require(self.target_policy_noise is None or self.algo != "sac",
                "--target-policy-noise: DDPG and TD3 only (SAC's critic targets sample its "
                "own policy)")
        require(self.target_noise_clip > 0,
                f"target_noise_clip: expected > 0, found {self.target_noise_clip}")
        require(self.noise_sigma >= 0, f"noise_sigma: expected >= 0, found {self.noise_sigma}")
        require(
            0 < self.noise_decay_fraction <= 1,
            f"noise_decay_fraction: expected (0, 1], found {self.noise_decay_fraction}",
        )
        require(
            self.warmup in ("noise", "uniform"),
            f"warmup: expected 'noise' or 'uniform', found {self.warmup!r}",
        )
        require(
            self.update in UPDATE_MODES,
            f"--update: expected one of {', '.join(UPDATE_MODES)}, found {self.update!r}",
        )
        check_algorithm(self.algo)
        require(
            self.algo == "ddpg" or self.update in ("fused", "sb3"),
            f"--update {self.update}: only DDPG has retinakit's own updates; --algo "
            f"{self.algo} takes SB3's (leave --update out)",
        )
        require(len(self.hidden) >= 2, f"hidden: expected >= 2 layers, found {list(self.hidden)}")
        require(self.n_envs >= 1, f"n_envs: expected >= 1, found {self.n_envs}")
        require(
            self.gradient_steps >= 1 or self.gradient_steps == -1,
            f"--gradient-steps: expected >= 1, or -1 (one per transition), found "
            f"{self.gradient_steps}",
        )
        require(
            self.torch_threads >= 0,
            f"--threads: expected 0 (every core) or more, found {self.torch_threads}",
        )
        from retinakit.sim import HandEyeConfig

        # the scene options, one line each (files are loaded once when training starts)
        HandEyeConfig(object=self.object, **scene_options(self))


@dataclass
class Snapshot:
    """One seed's agent as it was at one curve point (its best one)."""

    step: int
    eval_reward: float
    model_bytes: np.ndarray
    stats: NormaliserStats


@dataclass
class SeedRun:
    """What one seed's training produced."""

    seed: int
    model_bytes: np.ndarray
    stats: NormaliserStats
    curve_steps: list[int]
    curve_rewards: list[float]
    wall_s: float
    updates: int
    #: The agent at its best curve point; None only when a run resumed from a checkpoint of an
    #: older retinakit (no snapshot kept) never beat that checkpoint's best point afterwards.
    best: Snapshot | None = None
    #: The training's diagnostics, one row per logging interval (``steps`` and one list per
    #: column of :data:`retinakit.agent.diagnostics.COLUMNS`).
    diagnostics: dict[str, list] = field(default_factory=dict)


@dataclass
class TrainAgentResult:
    """The artifact written and its curves."""

    path: Path
    plot: Path | None
    steps: np.ndarray
    rewards: np.ndarray  # (seeds, evaluations)
    wall_s: dict[int, float] = field(default_factory=dict)

    @property
    def final_mean(self) -> float:
        return float(np.mean(self.rewards[:, -1]))


#: Config fields that do not change what a run computes: --resume may change them.
RUNTIME_FIELDS = ("torch_threads",)
#: Fields stored only when they differ from their default (a config without one means its
#: default), so the paper's runs store the config they did before these options existed.
STORED_IF_SET = ("algo", "grad_clip", "target_policy_noise", "target_noise_clip")


#: Scene options stored only when they differ from these (the scene before they existed),
#: so older checkpoints stay resumable.
SCENE_DEFAULTS: dict[str, Any] = {"object_scale": 1.0, "randomise": [], "table": "default"}


def scene_options(config: TrainAgentConfig) -> dict[str, Any]:
    """The HandEyeConfig fields of the training scene beyond the object."""
    return {"object_scale": config.object_scale, "randomise": tuple(config.randomise),
            "table": config.table}


def stored_config(config: TrainAgentConfig) -> dict[str, Any]:
    """The config as checkpoints and the artifact store it: :data:`STORED_IF_SET` fields left
    out at their defaults (``algo`` "ddpg", no clipping, no smoothing) and the scene options at
    the paper's scene (:data:`SCENE_DEFAULTS`), so DDPG's files are as before and older partial
    files stay resumable."""
    data = config_to_dict(config)
    defaults = TrainAgentConfig.__dataclass_fields__
    for name in STORED_IF_SET:
        if name in data and data[name] == defaults[name].default:
            del data[name]
    for key, off in SCENE_DEFAULTS.items():
        if data.get(key) == off:
            del data[key]
    return data


def _results_config(config: dict) -> dict:
    """A config dict without its :data:`RUNTIME_FIELDS`."""
    return {k: v for k, v in config.items() if k not in RUNTIME_FIELDS}


def checkpoint_dir(out: str | Path) -> Path:
    """Where ``train_agent`` keeps its checkpoints while training ``out``."""
    out = Path(out)
    return out.with_name(out.name + ".checkpoint")


def curve_plot_path(out: str | Path) -> Path:
    """The learning-curve PNG written next to the artifact."""
    out = Path(out)
    return out.with_name(out.stem + "_curve.png")


# --------------------------------------------------------------------------------------------
# Environments and model
# --------------------------------------------------------------------------------------------


def _env_kwargs(config: TrainAgentConfig) -> dict[str, Any]:
    return dict(
        width=config.width,
        height=config.height,
        episode_steps=config.episode_steps,
        obj=config.object,
        extra=scene_options(config),
    )


def _with_vision_camera(config: TrainAgentConfig, vision_model: Any) -> TrainAgentConfig:
    """``config`` with the camera size the vision model was trained at where none was given
    (a features state reads the model's retina, made for that size)."""
    from dataclasses import replace

    size = vision_image_size(vision_model)
    if size is None or (config.width is not None and config.height is not None):
        return config
    return replace(config, width=config.width or size[0], height=config.height or size[1])


def _env_factory(config: TrainAgentConfig, vision_model: Any):
    """A picklable factory of the state environment; in a subprocess it loads the vision
    model from ``config.vision`` itself (``vision_model=None``)."""

    def factory():
        model = vision_model
        if model is None and config.vision is not None:
            model = load_vision_model(config.vision)
        return make_state_env(config.state, config.locator, model, **_env_kwargs(config))

    return factory


def _image_env_factory(config: TrainAgentConfig):
    """A picklable factory of the camera-image environment of a features state."""

    def factory():
        return make_state_env("images", config.locator, None, **_env_kwargs(config))

    return factory


def _make_vec_env(config: TrainAgentConfig, vision_model: Any) -> MaskedVecNormalize:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from retinakit.agent.batched import BatchedVisionState

    if is_features(config.state):
        if vision_model is None:
            vision_model = load_vision_model(config.vision)
        factory = _image_env_factory(config)
        # One EGL renderer per process; the retina and ResNet run here, once per step.
        images = (
            SubprocVecEnv([factory] * config.n_envs)
            if config.n_envs > 1
            else DummyVecEnv([factory])
        )
        venv = BatchedVisionState(images, vision_model, with_uv=config.state == "features+uv")
    elif needs_images(config.state, config.locator) and config.n_envs > 1:
        # One EGL renderer per process: every rendering environment gets its own.
        venv = SubprocVecEnv([_env_factory(config, None)] * config.n_envs)
    else:
        venv = DummyVecEnv([_env_factory(config, vision_model)] * config.n_envs)
    dim = int(np.prod(venv.observation_space.shape))
    mask = (normalise_mask(config.state, dim, features=config.standardise_features)
            if config.normalise else np.zeros(dim, dtype=bool))
    # under the normaliser: SB3's rollout/* scalars read the raw episode rewards and successes
    return MaskedVecNormalize(success_monitor(venv), mask, clip_obs=config.clip_obs)


def _make_eval_env(config: TrainAgentConfig, vision_model: Any):
    if needs_images(config.state, config.locator):
        return SubprocessEnv(_env_factory(config, None))
    return make_state_env(config.state, config.locator, vision_model, **_env_kwargs(config))


def _new_model(config: TrainAgentConfig, venv: MaskedVecNormalize, seed: int):
    action_dim = int(np.prod(venv.action_space.shape))
    noise = ScaledNormalNoise(
        np.zeros(action_dim), config.noise_sigma * np.ones(action_dim), scale=config.noise_initial
    )
    return new_model(
        config.algo,
        venv,
        learning_rate=config.actor_lr,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        action_noise=noise,
        warmup=config.warmup,
        update_mode=config.update,
        grad_clip=config.grad_clip,
        target_policy_noise=config.target_policy_noise,
        target_noise_clip=config.target_noise_clip,
        seed=seed,
        device=config.device,
        policy_kwargs=dict(
            net_arch=list(config.hidden),
            layer_norm=config.layer_norm,
            critic_learning_rate=config.critic_lr,
            critic_weight_decay=config.critic_weight_decay,
            # fused Adam: ~10-15 % faster updates than foreach on this CPU (bench agent)
            optimizer_kwargs=dict(fused=True),
        ),
    )


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------


def _save_snapshot(folder: Path, best: Snapshot | None) -> None:
    if best is not None:
        np.save(folder / "best_model_bytes.npy", best.model_bytes)
        np.savez(folder / "best_normaliser.npz", **best.stats.to_arrays())


def _load_snapshot(folder: Path, state: dict[str, Any]) -> Snapshot | None:
    if not (folder / "best_model_bytes.npy").exists():
        return None
    return Snapshot(
        int(state["best_step"]),
        float(state["best_reward"]),
        np.load(folder / "best_model_bytes.npy"),
        NormaliserStats.from_arrays(dict(np.load(folder / "best_normaliser.npz"))),
    )


def _save_checkpoint(
    folder: Path, model, venv: MaskedVecNormalize, state: dict[str, Any], best: Snapshot | None
) -> None:
    """Write model, replay buffer, statistics, best snapshot and progress; replace the old copy
    atomically."""
    tmp = folder.with_name(folder.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    model.save(tmp / "model.zip")
    model.save_replay_buffer(tmp / "replay_buffer.pkl")
    np.savez(tmp / "normaliser.npz", **stats_of(venv).to_arrays())
    _save_snapshot(tmp, best)
    (tmp / "state.json").write_text(json.dumps(state))
    _replace_folder(tmp, folder)


def _replace_folder(new: Path, folder: Path) -> None:
    """Put the complete folder ``new`` in ``folder``'s place so that a kill at any moment
    leaves a whole checkpoint: ``folder``, or (between the two renames) its previous copy
    ``folder.old``, which :func:`_find_checkpoint` falls back on."""
    old = folder.with_name(folder.name + ".old")
    if folder.exists():
        if old.exists():
            shutil.rmtree(old)
        folder.rename(old)
    kill_point("agent-checkpoint")
    new.rename(folder)
    if old.exists():
        shutil.rmtree(old)


def _start_segment(model, seed: int) -> None:
    """What a segment of training starts from, besides the checkpointed model, replay buffer
    and statistics: fresh episodes and random streams (NumPy's global one, which draws the
    action noise and the replay batches, torch's, the action space's and the environments'
    seeds), all seeded by the seed and the step. So a run resumed from a checkpoint trains on
    exactly as the uninterrupted run did from that step."""
    step = int(model.num_timesteps)
    model.set_random_seed(int(np.random.SeedSequence([seed, step]).generate_state(1)[0]))
    model._last_obs = None  # learn() resets the environments (seeded above)
    # the update after the last segment's end is in no row: a resumed run has not got it
    recorder_of(model).clear()


def diagnostics_every(eval_every: int) -> int:
    """Environment steps between two rows of the training diagnostics (and at every curve
    point): SB3's logging interval, or the evaluation period where that is shorter."""
    return max(1, min(AGENT_LOG_EVERY_STEPS, int(eval_every)))


def _find_checkpoint(folder: Path) -> Path | None:
    for candidate in (folder, folder.with_name(folder.name + ".old")):
        if (candidate / "state.json").exists():
            return candidate
    return None


def _checkpoint_holds(ckpt_root: Path) -> str:
    """What an interrupted run's checkpoint folder holds, for a message: "holds seed 0 at step
    1,500 of 3,000; seed 1 finished"."""
    try:
        total = json.loads((ckpt_root / "config.json").read_text()).get("steps")
    except (OSError, ValueError):
        total = None
    seeds = []
    for folder in sorted(ckpt_root.glob("seed_*")):
        found = _find_checkpoint(folder)
        if found is None or folder.name.endswith(".old"):
            continue
        try:
            state = json.loads((found / "state.json").read_text())
        except (OSError, ValueError):
            continue
        of = f" of {total:,}" if isinstance(total, int) else ""
        seeds.append(f"{folder.name.replace('_', ' ')} "
                     + ("finished" if state.get("finished")
                        else f"at step {int(state.get('steps_done', 0)):,}{of}"))
    return "holds " + ("; ".join(seeds) if seeds else "no checkpoint yet")


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def _train_seed(
    config: TrainAgentConfig,
    seed: int,
    vision_model: Any,
    ckpt_root: Path,
    resume: bool,
    show_progress: bool,
    log_dir: Path | None = None,
    wandb: str | None = None,
) -> SeedRun:
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    set_threads(config.torch_threads)
    folder = ckpt_root / f"seed_{seed}"
    found = _find_checkpoint(folder) if resume else None
    state = json.loads((found / "state.json").read_text()) if found is not None else {}
    if found is not None:
        done = int(state.get("steps_done", 0))
        print(f"seed {seed}: " + (f"finished already in {found} ({done:,} steps)"
                                  if state.get("finished") else
                                  f"resuming {found} at step {done:,} of {config.steps:,}"),
              file=sys.stderr, flush=True)
    if found is not None and state.get("finished"):
        return SeedRun(
            seed,
            np.load(found / "model_bytes.npy"),
            NormaliserStats.from_arrays(dict(np.load(found / "normaliser.npz"))),
            state["curve_steps"],
            state["curve_rewards"],
            state["wall_s"],
            state["updates"],
            _load_snapshot(found, state),
            state.get("diagnostics", {}),
        )
    venv = _make_vec_env(config, vision_model)
    eval_env = _make_eval_env(config, vision_model)
    obs_dim = int(np.prod(venv.observation_space.shape))
    if found is not None:
        saved_dim = state.get("obs_dim", obs_dim)
        if saved_dim != obs_dim:
            venv.close()
            eval_env.close()
            raise ConfigError(
                f"{found}: the checkpoint's agent takes {saved_dim}-d states but this run gives "
                f"{obs_dim}-d (a vision model with another feature size?); resume with the "
                "vision model it was started with, or start again without --resume"
            )
        model = model_class(config.algo).load(found / "model.zip", env=venv, device=config.device)
        model.load_replay_buffer(found / "replay_buffer.pkl")
        venv.load_stats(NormaliserStats.from_arrays(dict(np.load(found / "normaliser.npz"))))
    else:
        state = {"curve_steps": [], "curve_rewards": [], "wall_s": 0.0}
        model = _new_model(config, venv, seed)
    curve_steps: list[int] = list(state["curve_steps"])
    curve_rewards: list[float] = list(state["curve_rewards"])
    # a checkpoint of an older retinakit has no diagnostics: the rows start where it resumes
    history = state.get("diagnostics") or new_history()
    every = diagnostics_every(config.eval_every)
    features = (~normalise_mask(config.state, obs_dim) if is_features(config.state) else None)
    best = _load_snapshot(found, state) if found is not None else None
    # A checkpoint without a snapshot (an older retinakit): only a point better than every
    # earlier one may become the snapshot, so that it is always the curve's best.
    best_reward = best.eval_reward if best is not None else max(curve_rewards, default=-np.inf)
    wall_before = float(state["wall_s"])
    logger = wandb_run = None
    if log_dir is not None:
        folder_tb = agent_log_dir(log_dir, seed)
        wandb_run = start_wandb(wandb, folder_tb, f"{Path(log_dir).name} seed {seed}",
                                config_to_dict(config))
        # a resume drops what was logged after its checkpoint's step (its eval point stays)
        logger = agent_logger(folder_tb, int(model.num_timesteps) + 1 if found else None)
        model.set_logger(logger)
    started = time.perf_counter()

    def evaluate_now() -> tuple[float, float]:
        stats = stats_of(venv)
        return episodes_summary(
            eval_env,
            lambda obs: model.predict(stats.normalise(obs), deterministic=True)[0],
            config.eval_episodes,
            EVAL_SEED,
        )

    def add_point() -> None:
        """Evaluate now: one more curve point, and the snapshot when it is the best so far."""
        nonlocal best, best_reward
        reward, success = evaluate_now()
        log_agent_eval(logger, int(model.num_timesteps), reward, success)
        curve_steps.append(int(model.num_timesteps))
        curve_rewards.append(reward)
        if reward > best_reward:
            best_reward = reward
            best = Snapshot(int(model.num_timesteps), reward, model_to_bytes(model),
                            stats_of(venv))

    def progress_state(finished: bool = False) -> dict[str, Any]:
        return {
            "best_step": best.step if best is not None else None,
            "best_reward": best.eval_reward if best is not None else None,
            "curve_steps": curve_steps,
            "curve_rewards": curve_rewards,
            "seed": seed,
            "steps_done": int(model.num_timesteps),
            "finished": finished,
            "wall_s": wall_before + time.perf_counter() - started,
            "updates": int(model._n_updates),
            "obs_dim": obs_dim,
            "diagnostics": history,
        }

    class Monitor(BaseCallback):
        """The progress bar."""

        def __init__(self, bar) -> None:
            super().__init__()
            self.bar = bar

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps)
            kill_point("train-step")
            return True

    class Diagnostics(BaseCallback):
        """One row of the training diagnostics every ``every`` steps and at the segment's end
        (into the history and SB3's logger: TensorBoard's ``train/*``)."""

        def __init__(self, end: int) -> None:
            super().__init__()
            self.end = end
            self.last = int(model.num_timesteps)

        def _on_step(self) -> bool:
            step = int(self.num_timesteps)
            if step // every > self.last // every or step >= self.end:
                row = interval_row(model, venv, step - self.last, features)
                append_row(history, step, row)
                record_row(model.logger, row)
                self.last = step
            return True

    done = int(model.num_timesteps)
    decay = NoiseDecayCallback(
        config.steps, config.noise_initial, config.noise_final, config.noise_decay_fraction
    )
    desc = f"train-agent seed {seed}" if len(config.seeds) > 1 else "train-agent"
    with progress_bar(
        config.steps, desc, unit="steps", completed=done, disable=not show_progress
    ) as bar:
        at_boundary = True  # what the model holds is a whole segment's end (or the start)
        try:
            while True:
                if not curve_steps or curve_steps[-1] != int(model.num_timesteps):
                    add_point()  # at step 0, at each segment's end, and at the run's end
                bar.status(f"eval {curve_rewards[-1]:+.3f} @ {curve_steps[-1]:,}")
                if model.num_timesteps >= config.steps:
                    break
                if model.num_timesteps > 0:
                    _save_checkpoint(folder, model, venv, progress_state(), best)
                end = min(config.steps,
                          (int(model.num_timesteps) // config.eval_every + 1) * config.eval_every)
                at_boundary = False
                _start_segment(model, seed)
                model.learn(
                    end - int(model.num_timesteps),
                    callback=CallbackList([decay, Monitor(bar), Diagnostics(end)]),
                    reset_num_timesteps=False,
                    log_interval=agent_log_interval(config.episode_steps, config.eval_every),
                )
                at_boundary = True
        except KeyboardInterrupt:
            # Mid-segment the last checkpoint stays: resuming from it repeats the segment
            # exactly. At a segment's end (its curve point not yet taken) it is saved.
            if at_boundary and model.num_timesteps > 0:
                _save_checkpoint(folder, model, venv, progress_state(), best)
            if logger is not None:
                logger.close()
            raise
    model_bytes = model_to_bytes(model)
    stats = stats_of(venv)
    final = progress_state(finished=True)
    # A finished seed keeps only its result, so a resumed multi-seed run skips it.
    done_dir = folder.with_name(folder.name + ".tmp")
    if done_dir.exists():
        shutil.rmtree(done_dir)
    done_dir.mkdir(parents=True)
    np.save(done_dir / "model_bytes.npy", model_bytes)
    np.savez(done_dir / "normaliser.npz", **stats.to_arrays())
    _save_snapshot(done_dir, best)
    (done_dir / "state.json").write_text(json.dumps(final))
    _replace_folder(done_dir, folder)
    venv.close()
    eval_env.close()
    if logger is not None:
        logger.close()
        finish_wandb(wandb_run)
    return SeedRun(
        seed, model_bytes, stats, curve_steps, curve_rewards, final["wall_s"], final["updates"],
        best, history,
    )


def _result_of(out: Path) -> TrainAgentResult:
    """The result of a finished run, read back from its artifact (``--resume`` on it)."""
    with open_artifact(out, "agent") as fh:
        steps = np.asarray(fh["curve/steps"][()])
        rewards = np.asarray(fh["curve/rewards"][()])
        wall = {int(name.split("_", 1)[1]): float(group.attrs.get("wall_s", 0.0))
                for name, group in fh["agents"].items()}
    png = curve_plot_path(out)
    return TrainAgentResult(out, png if png.exists() else None, steps, rewards, wall)


def _curve_arrays(runs: list[SeedRun]) -> tuple[np.ndarray, np.ndarray]:
    steps = np.asarray(runs[0].curve_steps, dtype=np.int64)
    for run in runs[1:]:
        if list(run.curve_steps) != list(steps):
            raise ConfigError("seeds were evaluated at different steps; rerun without --resume")
    rewards = np.asarray([run.curve_rewards for run in runs], dtype=np.float32)
    return steps, rewards


def plot_curve(steps: np.ndarray, rewards: np.ndarray, out: Path, title: str) -> Path:
    """Figs. 5/8 style: mean noiseless episode reward against timesteps (± std over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    mean = rewards.mean(axis=0)
    ax.plot(
        steps,
        mean,
        lw=1.5,
        label=f"mean of {rewards.shape[0]} seeds" if rewards.shape[0] > 1 else None,
    )
    if rewards.shape[0] > 1:
        std = rewards.std(axis=0)
        ax.fill_between(steps, mean - std, mean + std, alpha=0.25, lw=0, label="± std")
        ax.legend(loc="lower right")
    ax.set_xlabel("Timesteps")
    ax.set_ylabel("Mean episode reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def _seed_setup(config: TrainAgentConfig, ckpt_root: Path, log_dir: Path | None = None,
                wandb: str | None = None) -> dict[str, Any]:
    """A Ray worker's vision model (features states), where the checkpoints and logs go."""
    vision_model = load_vision_model(config.vision) if config.vision is not None else None
    return {"config": config, "vision": vision_model, "ckpt_root": ckpt_root,
            "log_dir": log_dir, "wandb": wandb}


def _seed_task(state: dict[str, Any], seed: int) -> SeedRun:
    # resume=True: the driver emptied the checkpoint folders of a fresh run, so a first try
    # starts from scratch and a retry (its worker died) continues from the seed's checkpoint
    return _train_seed(state["config"], seed, state["vision"], state["ckpt_root"], True, False,
                       state["log_dir"], state["wandb"])


def _refuse_inference_only(out: Path) -> None:
    """--resume onto an inference-only agent file (a zoo copy): one line, nothing started."""
    from retinakit.agent.artifact import has_training_state

    with open_artifact(out, "agent") as fh:
        slim = not has_training_state(fh)
    if slim:
        raise ConfigError(
            f"{out}: an inference-only agent (actor and normaliser; no critic, targets, "
            "optimisers or replay buffer) holds no training state to resume from; train "
            "without --resume (--resume continues an interrupted run from OUT.checkpoint/)"
        )


def train_agent(
    config: TrainAgentConfig,
    out: str | Path,
    *,
    resume: bool = False,
    on_existing: OnExisting | str | None = None,
    show_progress: bool = True,
    plot: bool = True,
    backend: Backend | None = None,
    log_dir: str | Path | None = None,
    wandb: str | None = None,
) -> TrainAgentResult:
    """Train one agent (DDPG, TD3 or SAC: ``config.algo``) per seed and write the ``agent``
    artifact ``out`` (and its PNG).

    An interrupted run keeps its checkpoints in ``<out>.checkpoint``: ``resume=True`` (or
    ``on_existing="resume"``) continues them, and returns a finished ``out`` of the same options
    as it is; otherwise an existing ``out`` or checkpoint folder is refused unless
    ``on_existing`` says ``restart`` or ``force`` (:class:`~retinakit.artifacts.OnExisting`).

    ``backend`` ray: one seed per task (a Ray worker each), each seed with its own checkpoint
    folder ``<out>.checkpoint/seed_<s>`` (on storage every worker sees); otherwise the seeds
    run one after another here. ``log_dir``: TensorBoard event files, one folder per seed
    (:mod:`retinakit.run_log`; None: none); ``wandb``: a Weights & Biases project mirroring them.
    """
    config.validate()
    vision_model = None
    if config.vision is not None:
        vision_model = load_vision_model(config.vision)
        config = _with_vision_camera(config, vision_model)
    log_dir = Path(log_dir).resolve() if log_dir is not None else None
    mode = on_existing_of(on_existing, resume=resume)
    backend = prepare(backend)
    out = Path(out)
    ckpt_root = checkpoint_dir(out)
    if mode is OnExisting.RESUME and not ckpt_root.exists() and out.is_file():
        _refuse_inference_only(out)
        if finished_run(out, "agent", with_backend(stored_config(config), backend),
                        RUNTIME_FIELDS):
            return _result_of(out)
    # before any work: a refusal costs nothing
    guard_output(out, mode, resumable=True, partial=ckpt_root, partial_holds=_checkpoint_holds)
    parents = []
    if config.vision is not None:
        parents.append(parent_record(config.vision))
    check_objects(config.object, config.object_scale)  # a file that does not load fails here
    # Fail on a bad environment/vision combination before any training.
    probe = make_state_env(config.state, config.locator, vision_model, **_env_kwargs(config))
    obs_dim = int(np.prod(probe.observation_space.shape))
    action_dim = int(np.prod(probe.action_space.shape))
    base = probe.unwrapped
    image_size = (
        (int(getattr(base.config, "width", 0)), int(getattr(base.config, "height", 0)))
        if hasattr(base, "config")
        else (0, 0)
    )
    probe.close()

    config_json = json.dumps(stored_config(config), sort_keys=True)
    if mode is OnExisting.RESUME and (ckpt_root / "config.json").exists():
        started = json.loads((ckpt_root / "config.json").read_text())
        if _results_config(started) != _results_config(json.loads(config_json)):
            raise ConfigError(
                f"{ckpt_root}: was started with other options "
                f"({differences_text(started, json.loads(config_json), RUNTIME_FIELDS)}): "
                "rerun with those, or --restart to discard it"
            )
    elif ckpt_root.exists():
        shutil.rmtree(ckpt_root)
    ckpt_root.mkdir(parents=True, exist_ok=True)
    (ckpt_root / "config.json").write_text(config_json)

    runs = []
    with terminate_as_interrupt():
        if backend is not None and backend.is_ray:
            tasks = ordered_map(_seed_task, list(config.seeds), backend=backend,
                                setup=_seed_setup,
                                setup_args=(config, ckpt_root.resolve(), log_dir, wandb),
                                describe=lambda seed: f"seed {seed}")
            with progress_bar(len(config.seeds), "train-agent seeds", unit="seeds",
                              disable=not show_progress) as bar:
                for run in tasks:
                    runs.append(run)
                    bar.advance(1)
                    bar.status(f"seed {run.seed}: eval {run.curve_rewards[-1]:+.3f}")
        else:
            for seed in config.seeds:
                runs.append(
                    _train_seed(config, seed, vision_model, ckpt_root,
                                mode is OnExisting.RESUME, show_progress, log_dir, wandb))
    steps, rewards = _curve_arrays(runs)

    with ArtifactWriter(
        out, "agent", config=with_backend(stored_config(config), backend),
        seed=config.seeds[0], parents=parents,
        on_existing=OnExisting.FORCE,  # what exists was judged before the training
    ) as writer:
        fh = writer.file
        fh.attrs.update(
            {
                "state": config.state,
                "locator": config.locator if config.state == "dynamics" else "",
                "obs_dim": obs_dim,
                "action_dim": action_dim,
                "feature_dim": (int(vision_model.feature_dim) if is_features(config.state) else 0),
                "seeds": json.dumps(list(config.seeds)),
                "primary_seed": config.seeds[0],
                "image_width": image_size[0],
                "image_height": image_size[1],
                "episode_steps": config.episode_steps,
                "algorithm": config.algo,
            }
        )
        agents = fh.create_group("agents")
        for run in runs:
            write_seed_group(
                agents.create_group(f"seed_{run.seed}"),
                run.model_bytes,
                run.stats,
                {
                    "steps": int(steps[-1]),
                    "wall_s": float(run.wall_s),
                    "updates": int(run.updates),
                    "final_eval_reward": float(run.curve_rewards[-1]),
                },
            )
            if run.best is not None:
                write_seed_group(
                    agents[f"seed_{run.seed}"].create_group("best"),
                    run.best.model_bytes,
                    run.best.stats,
                    {"step": run.best.step, "eval_reward": run.best.eval_reward},
                )
        curve = fh.create_group("curve")
        curve.create_dataset("steps", data=steps)
        curve.create_dataset("rewards", data=rewards)
        curve.create_dataset("mean", data=rewards.mean(axis=0).astype(np.float32))
        curve.create_dataset("std", data=rewards.std(axis=0).astype(np.float32))
        curve.attrs["eval_episodes"] = config.eval_episodes
        for run in runs:
            if run.diagnostics.get("steps"):
                write_diagnostics(fh, run.seed, run.diagnostics)
        if is_features(config.state) and config.vision is not None:
            embed_vision_model(fh, config.vision)
    shutil.rmtree(ckpt_root, ignore_errors=True)
    png = None
    if plot:
        label = config.state if is_features(config.state) else f"dynamics ({config.locator})"
        title = f"{TITLES[config.algo]}, {label} state"
        png = plot_curve(steps, rewards, curve_plot_path(out), title)
    return TrainAgentResult(out, png, steps, rewards, {r.seed: r.wall_s for r in runs})
