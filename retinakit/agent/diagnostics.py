"""Training diagnostics of an agent: a few numbers per logging interval that show why a run
collapses (issue #58: DDPG agents on ResNet128 features fell from -0.12 to -3.7 late).

Every gradient step reports, on its own minibatch (no extra batch is drawn, so no random stream
moves and the agent trained is the same bits with or without them):

- ``critic_loss``, ``actor_loss``; ``q_mean``, ``q_max``: the critic's Q(s, a) on the batch;
- ``action_abs_mean``, ``action_clamp_fraction``: |mu(s)| of the actor on the batch's states
  and the fraction of its components at the tanh's end (``|a| >= CLAMP``: a saturated actor
  no longer gets a gradient through its tanh);
- ``critic_grad_norm``, ``actor_grad_norm``: the global L2 norm of each network's loss gradient
  before any clipping (``TrainAgentConfig.grad_clip``) and Adam.

:class:`UpdateRecorder` collects them (0-d tensors, no sync per step); at each logging interval
:func:`interval_row` reduces them (means; ``q_max`` and ``*_grad_norm_max`` maxima) and adds
what the environment side shows: the state normaliser's running statistics over its
standardised dimensions (``obs_mean_abs``, ``obs_std``), the fraction of the interval's
standardised state components at the clip (``obs_clip_fraction``) and, for features states,
the ResNet features of the interval's states as the agent sees them (eval-mode batch norm,
before any standardisation: ``features_mean``, ``features_std``, the per-dimension spread
across states). The paths that fill the recorder: the hand-fused step
(:mod:`~retinakit.agent.fast_update`), the autograd step, and SB3's own ``TD3.train`` /
``SAC.train`` through hooks (:func:`install_sb3_probes`; SAC's action is its squashed mean).

``train-agent`` keeps one row per interval in the agent artifact (``/diagnostics/seed_<S>``,
:func:`~retinakit.agent.artifact.read_diagnostics`) and writes them to TensorBoard as
``train/<name>`` (the losses stay SB3's ``train/critic_loss``, ``train/actor_loss``);
:func:`plot_diagnostics` draws them around a step range (``retinakit inspect AGENT
--diagnostics out.png``).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

#: |a| at or above this counts as at the action clamp (the actor's tanh is saturated).
CLAMP = 0.999
#: What each gradient step reports, in the order of :func:`update_row`.
UPDATE_STATS = (
    "critic_loss",
    "actor_loss",
    "q_mean",
    "q_max",
    "action_abs_mean",
    "action_clamp_fraction",
    "critic_grad_norm",
    "actor_grad_norm",
)
#: Per-step values reduced by their maximum over the interval (the rest: the mean).
_MAXIMA = {"q_max": "q_max", "critic_grad_norm": "critic_grad_norm_max",
           "actor_grad_norm": "actor_grad_norm_max"}
#: What the environment side adds to each interval's row.
ENV_STATS = ("obs_mean_abs", "obs_std", "obs_clip_fraction", "features_mean", "features_std")
#: Every column of a diagnostics row (besides its step), in a stable order.
COLUMNS = (
    *(k for k in UPDATE_STATS if k != "q_max"),
    "q_max",
    "critic_grad_norm_max",
    "actor_grad_norm_max",
    *ENV_STATS,
)
#: Columns already in TensorBoard under SB3's own keys (``train/critic_loss``, ...).
SB3_LOGGED = ("critic_loss", "actor_loss")


def update_row(critic_loss: th.Tensor, actor_loss: th.Tensor, q: th.Tensor, action: th.Tensor,
               critic_grad_norm: th.Tensor, actor_grad_norm: th.Tensor) -> th.Tensor:
    """One gradient step's :data:`UPDATE_STATS` as one tensor (no sync)."""
    size = action.abs()
    return th.stack([
        critic_loss.reshape(()), actor_loss.reshape(()), q.mean(), q.max(), size.mean(),
        (size >= CLAMP).float().mean(), critic_grad_norm.reshape(()),
        actor_grad_norm.reshape(()),
    ]).detach()


def grad_norm(grads: list[th.Tensor]) -> th.Tensor:
    """The global L2 norm of a list of gradients (what ``clip_grad_norm_`` compares)."""
    return th.linalg.vector_norm(th.stack([th.linalg.vector_norm(g) for g in grads]))


def clip_coefficient(norm: th.Tensor, max_norm: float) -> th.Tensor:
    """torch's ``clip_grad_norm_`` factor: ``min(1, max_norm / (norm + 1e-6))``."""
    return th.clamp(max_norm / (norm + 1e-6), max=1.0)


#: An interval's statistics cover at most its newest this many updates (a model trained by
#: ``learn`` alone, never asked for a row, keeps no more than these).
MAX_UPDATES = 20_000


class UpdateRecorder:
    """The gradient steps' statistics since the last :meth:`take`: whole rows
    (:func:`update_row`) or single values (:meth:`add`, from SB3's hooks)."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget what was recorded (a segment of training starts: see ``train.py``)."""
        self._rows: deque[th.Tensor] = deque(maxlen=MAX_UPDATES)
        self._values: dict[str, deque[float]] = {k: deque(maxlen=MAX_UPDATES)
                                                 for k in UPDATE_STATS}

    def add_row(self, row: th.Tensor) -> None:
        self._rows.append(row)

    def add(self, key: str, value: Any) -> None:
        self._values[key].append(float(value))

    def take(self) -> dict[str, float]:
        """The interval's reduced values (NaN where nothing was recorded), and clear."""
        columns = {k: list(v) for k, v in self._values.items()}
        if self._rows:
            stacked = th.stack(list(self._rows)).double().cpu().numpy()
            for i, key in enumerate(UPDATE_STATS):
                columns[key] = list(stacked[:, i]) + columns[key]
        out: dict[str, float] = {}
        for key, values in columns.items():
            arr = np.asarray(values, dtype=np.float64)
            if key != "q_max":
                out[key] = float(arr.mean()) if arr.size else math.nan
            if key in _MAXIMA:
                out[_MAXIMA[key]] = float(arr.max()) if arr.size else math.nan
        self.clear()
        return out


def recorder_of(model: Any) -> UpdateRecorder:
    """The model's recorder (made on first use; not saved with the model)."""
    recorder = model.__dict__.get("_update_recorder")
    if recorder is None:
        recorder = model.__dict__["_update_recorder"] = UpdateRecorder()
    return recorder


#: Model attributes the diagnostics keep that ``model.save`` leaves out.
UNSAVED = ("_update_recorder", "_probes", "_probing")


# --------------------------------------------------------------------------------------------
# SB3's own updates: hooks
# --------------------------------------------------------------------------------------------


def install_sb3_probes(model: Any) -> None:
    """Hooks that fill the recorder during SB3's own ``train`` (DDPG's ``update="sb3"``, TD3,
    SAC) and apply ``model.grad_clip`` there: a step pre-hook on each optimiser (the gradient's
    norm, clipped in place as ``clip_grad_norm_`` does, before Adam) and forward hooks on the
    critic (Q(s, a) of the batch: the call whose actions need no gradient) and the actor's
    ``mu`` (the action; SAC's mean, squashed). They act only while ``model._probing`` is True
    (:func:`sb3_update`), so predictions and retinakit's own updates pass them by. Installed
    again when the networks or optimisers were replaced (``load``)."""
    from stable_baselines3 import SAC

    policy = model.policy
    key = (id(policy), id(model.actor.optimizer), id(model.critic.optimizer))
    probes = model.__dict__.get("_probes")
    if probes is not None and probes[0] == key:
        return
    if probes is not None:
        for handle in probes[1]:
            handle.remove()
    recorder = recorder_of(model)
    squash = isinstance(model, SAC)

    def optimiser_hook(name: str):
        def hook(optimizer, args, kwargs):
            if not model.__dict__.get("_probing"):
                return
            params = [p for g in optimizer.param_groups for p in g["params"] if p.grad is not None]
            if not params:
                return
            grads = [p.grad for p in params]
            norm = grad_norm(grads)
            clip = getattr(model, "grad_clip", None)
            if clip is not None:
                th._foreach_mul_(grads, clip_coefficient(norm, float(clip)))
            recorder.add(name, norm)
        return hook

    def critic_hook(module, args, output):
        if model.__dict__.get("_probing") and th.is_grad_enabled() and not args[1].requires_grad:
            q = output[0].detach()
            recorder.add("q_mean", q.mean())
            recorder.add("q_max", q.max())

    def actor_hook(module, args, output):
        if model.__dict__.get("_probing") and th.is_grad_enabled():
            action = output.detach()
            size = (th.tanh(action) if squash else action).abs()
            recorder.add("action_abs_mean", size.mean())
            recorder.add("action_clamp_fraction", (size >= CLAMP).float().mean())

    handles = [
        model.actor.optimizer.register_step_pre_hook(optimiser_hook("actor_grad_norm")),
        model.critic.optimizer.register_step_pre_hook(optimiser_hook("critic_grad_norm")),
        model.critic.register_forward_hook(critic_hook),
        model.actor.mu.register_forward_hook(actor_hook),
    ]
    model.__dict__["_probes"] = (key, handles)


class sb3_update:
    """``with sb3_update(model, gradient_steps): super().train(...)``: SB3's own update with
    the probes on; afterwards its logged losses go into the recorder."""

    def __init__(self, model: Any, gradient_steps: int) -> None:
        self.model = model
        self.gradient_steps = gradient_steps

    def __enter__(self) -> None:
        install_sb3_probes(self.model)
        self.model.__dict__["_probing"] = True

    def __exit__(self, *exc: Any) -> None:
        model = self.model
        model.__dict__["_probing"] = False
        if exc[0] is not None:
            return
        logged = model.logger.name_to_value
        recorder = recorder_of(model)
        if "train/critic_loss" in logged:
            recorder.add("critic_loss", logged["train/critic_loss"])
        # TD3 updates its actor every policy_delay steps (and logs its loss then)
        delay = int(getattr(model, "policy_delay", 1))
        if "train/actor_loss" in logged and (
                self.gradient_steps > 1 or model._n_updates % delay == 0):
            recorder.add("actor_loss", logged["train/actor_loss"])


# --------------------------------------------------------------------------------------------
# One interval's row
# --------------------------------------------------------------------------------------------


def recent_rows(buffer: Any, count: int) -> tuple[np.ndarray, ...]:
    """The replay buffer's newest ``count`` steps (all environments): raw states."""
    size = buffer.buffer_size if buffer.full else buffer.pos
    count = max(0, min(int(count), size))
    index = (buffer.pos - 1 - np.arange(count)) % buffer.buffer_size
    obs = buffer.observations[index]
    return (obs.reshape(-1, obs.shape[-1]),)


def interval_row(model: Any, venv: Any, steps: int, features: np.ndarray | None) -> dict:
    """The interval's row: the recorder's reduced update statistics, the normaliser's running
    statistics and the newest ``steps`` environment steps' states (``features``: which state
    dimensions are ResNet features; None for dynamics states)."""
    row = recorder_of(model).take()
    stats = venv.obs_rms
    mask = np.asarray(venv.mask, dtype=bool)
    mean, var = np.asarray(stats.mean, np.float64), np.asarray(stats.var, np.float64)
    row["obs_mean_abs"] = float(np.abs(mean[mask]).mean()) if mask.any() else math.nan
    row["obs_std"] = float(np.sqrt(var[mask]).mean()) if mask.any() else math.nan
    (obs,) = recent_rows(model.replay_buffer, max(1, steps // max(1, venv.num_envs)))
    if len(obs) and mask.any():
        scaled = (obs[:, mask] - mean[mask]) / np.sqrt(var[mask] + venv.epsilon)
        row["obs_clip_fraction"] = float((np.abs(scaled) >= venv.clip_obs).mean())
    else:
        row["obs_clip_fraction"] = math.nan
    if features is not None and len(obs) and features.any():
        feats = obs[:, features].astype(np.float64)
        row["features_mean"] = float(feats.mean())
        row["features_std"] = float(feats.std(axis=0).mean())
    else:
        row["features_mean"] = row["features_std"] = math.nan
    return {k: row[k] for k in COLUMNS}


def record_row(logger: Any, row: dict) -> None:
    """A row's values as ``train/<name>`` scalars of SB3's logger (written at its next dump;
    NaNs and the losses SB3 logs itself left out)."""
    if logger is None:
        return
    for key, value in row.items():
        if key not in SB3_LOGGED and np.isfinite(value):
            logger.record(f"train/{key}", float(value))


def new_history() -> dict[str, list]:
    """An empty diagnostics history: ``steps`` and one list per column."""
    return {"steps": [], **{k: [] for k in COLUMNS}}


def append_row(history: dict[str, list], step: int, row: dict) -> None:
    history["steps"].append(int(step))
    for key in COLUMNS:
        history.setdefault(key, []).append(float(row.get(key, math.nan)))


# --------------------------------------------------------------------------------------------
# The picture
# --------------------------------------------------------------------------------------------

#: The panels of :func:`plot_diagnostics`: title, columns, log scale.
PANELS = (
    ("Q on the batch", ("q_mean", "q_max"), False),
    ("losses", ("critic_loss", "actor_loss"), False),
    ("actions: |mu(s)| and at the clamp", ("action_abs_mean", "action_clamp_fraction"), False),
    ("gradient norms (before clipping)", ("critic_grad_norm", "actor_grad_norm",
                                          "critic_grad_norm_max", "actor_grad_norm_max"), True),
    ("state normaliser", ("obs_mean_abs", "obs_std", "obs_clip_fraction"), False),
    ("features (eval-mode ResNet)", ("features_mean", "features_std"), False),
)


def plot_diagnostics(path: str | Path, out: str | Path, *, seed: int | None = None,
                     steps: tuple[int | None, int | None] = (None, None),
                     snapshot_marks: bool = True) -> Path:
    """Draw an agent artifact's learning curve and diagnostics (one seed) between
    ``steps`` = (first, last) environment steps (None: the run's start or end) into the PNG
    ``out``; the best curve point is marked. Returns ``out``."""
    from retinakit.agent.artifact import read_diagnostics

    table = read_diagnostics(path, seed)
    return plot_diagnostics_table(table, out, title=f"{Path(path).name}, seed {table['seed']}",
                                  steps=steps, snapshot_marks=snapshot_marks, source=path)


def plot_diagnostics_table(table: dict[str, Any], out: str | Path, *, title: str,
                           steps: tuple[int | None, int | None] = (None, None),
                           snapshot_marks: bool = True, source: str | Path = "") -> Path:
    """:func:`plot_diagnostics` of a table :func:`~retinakit.agent.artifact.read_diagnostics`
    returns (or one read back from a shipped training record: lists, None for NaN)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = source or title
    table = {k: (np.asarray([np.nan if x is None else x for x in v], dtype=np.float64)
                 if isinstance(v, list) and k != "steps" else v) for k, v in table.items()}
    lo = -math.inf if steps[0] is None else steps[0]
    hi = math.inf if steps[1] is None else steps[1]
    at = np.asarray(table["steps"])
    keep = (at >= lo) & (at <= hi)
    csteps = np.asarray(table["curve_steps"])
    ckeep = (csteps >= lo) & (csteps <= hi)
    if not keep.any() and not ckeep.any():
        from retinakit.errors import ConfigError

        raise ConfigError(f"--steps: no diagnostics of {path} between {steps[0]} and "
                          f"{steps[1]} (it has steps {int(at.min())}..{int(at.max())})"
                          if at.size else f"{path}: no diagnostics rows")
    panels = [p for p in PANELS if any(np.isfinite(table[c][keep]).any() for c in p[1])]
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(7.0, 1.7 * (len(panels) + 1)),
                             dpi=100, sharex=True)
    ax = axes[0]
    ax.plot(csteps[ckeep], np.asarray(table["curve_rewards"])[ckeep], "o-", ms=3, lw=1.2,
            color="k", label="noiseless evaluation (the curve)")
    ax.set_title(f"{title}: learning curve", fontsize=8, loc="left")
    for ax, (title, cols, log) in zip(axes[1:], panels, strict=True):
        for col in cols:
            values = table[col][keep]
            if np.isfinite(values).any():
                ls = ":" if col.endswith("_max") and col != "q_max" else "-"
                ax.plot(at[keep], values, ls, lw=1.0, label=col)
        if log:
            ax.set_yscale("log")
        ax.set_title(title, fontsize=8, loc="left")
    best = table["best_step"] if snapshot_marks else None
    for i, a in enumerate(axes):
        if best is not None and lo <= best <= hi:
            a.axvline(best, color="tab:purple", lw=0.8, ls="--",
                      label="best snapshot" if i == 0 else None)
        a.grid(alpha=0.3)
        a.tick_params(labelsize=7)
        a.legend(fontsize=6, loc="best", ncol=2)
    axes[-1].set_xlabel("environment steps", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
