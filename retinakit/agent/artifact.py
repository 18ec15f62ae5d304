"""The ``agent`` artifact: trained agents (DDPG, TD3 or SAC), their state statistics and
learning curves.

Layout (schema version 2)::

    /agents/seed_<S>/model            uint8 (n,)  the SB3 model zip (``model.save`` bytes: actor,
                                      critic, their targets and optimisers); absent in an
                                      inference-only file, which has instead
    /agents/seed_<S>/actor/weights/<name>  float32  the SB3 actor's ``state_dict`` alone
    /agents/seed_<S>/actor/spaces/{observation,action}_{low,high}  the spaces it acts in
        attrs net_arch (JSON), layer_norm, features_dim, squash_output
    /agents/seed_<S>/normaliser/mean  float64 (d,)  running mean of the state
    /agents/seed_<S>/normaliser/var   float64 (d,)  running variance
    /agents/seed_<S>/normaliser/mask  bool (d,)     standardised dimensions (features: x, y)
        attrs count, clip, epsilon; group attrs steps, wall_s, final_eval_reward
    /agents/seed_<S>/best/...         the same (model, normaliser) for the seed's agent at its
        best curve point; attrs step, eval_reward (absent in artifacts of older retinakits)
    /curve/steps    int64 (E,)      steps at which the agent was evaluated
    /curve/rewards  float32 (S, E)  mean noiseless episode reward per seed and evaluation
    /curve/mean, /curve/std  float32 (E,)  over seeds
    /diagnostics/seed_<S>/steps  int64 (N,)  the training's diagnostics, one row per logging
                    interval (about every 1000 steps): /diagnostics/seed_<S>/<name> float32
                    (N,) for each of :data:`retinakit.agent.diagnostics.COLUMNS` (NaN where
                    nothing was measured, e.g. before the first update); absent in artifacts
                    of older retinakits (:func:`read_diagnostics`)
    /vision_model   feature states: the vision_model artifact the features came from, whole
                    (its root attributes on the group, its training checkpoint left out), so
                    the agent runs with no other file (:func:`agent_vision_path`)
    root attrs: state, locator, obs_dim, action_dim, feature_dim, seeds (JSON), primary_seed,
    image_width, image_height, episode_steps; training_state (False in an inference-only file,
    absent otherwise); algorithm ("ddpg", "td3" or "sac"; absent in artifacts of older
    retinakits: their config has no ``algo`` either, and both mean ddpg)

Schema 1 is the same without inference-only files. :func:`slim_copy` writes an inference-only
copy (what the zoo ships: the primary seed's actor and normaliser and, for feature states, the
vision model; no critic, targets, optimisers or replay buffer), whose actions are the same bits as
the full file's: the same SB3 actor and ``predict``.
``config`` is the TrainAgentConfig; ``parents`` the vision model for feature states.
:func:`load` returns an :class:`AgentModel`: the SB3 model with the saved statistics applied.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.agent.algorithms import algorithm_of
from retinakit.agent.normalise import NormaliserStats
from retinakit.artifacts import copy_compressed, info_of, open_artifact, require_dataset
from retinakit.errors import ArtifactError
from retinakit.integrity import read_verified, require_finite, seal


@dataclass
class AgentModel:
    """A trained agent ready to act: ``predict(state)`` standardises, then runs the actor."""

    model: Any  # PaperDDPG, PaperTD3 or PaperSAC
    normaliser: NormaliserStats
    state: str
    locator: str
    seed: int
    config: dict[str, Any] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    parents: list[dict[str, Any]] = field(default_factory=list)
    #: "ddpg", "td3" or "sac" (:mod:`retinakit.agent.algorithms`).
    algorithm: str = "ddpg"

    def predict(
        self, observation: np.ndarray, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The action for a raw state (or a batch of them), SB3-style ``(action, None)``."""
        action, _ = self.model.predict(
            self.normaliser.normalise(observation), deterministic=deterministic
        )
        return action, None

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The noiseless action for one raw state."""
        return self.predict(observation)[0]

    @property
    def obs_dim(self) -> int:
        return int(self.normaliser.mean.shape[0])


def model_to_bytes(model: Any) -> np.ndarray:
    """The SB3 model as zip bytes in a uint8 array (``model.save`` to memory)."""
    buffer = io.BytesIO()
    model.save(buffer)
    return np.frombuffer(buffer.getvalue(), dtype=np.uint8).copy()


class ActorOnly:
    """The SB3 actor of an inference-only file, standing in for the whole model: ``predict`` is
    SB3's own (``BasePolicy.predict``, the code the full model's ``predict`` runs) on the same
    weights, so the actions are the same bits; there is nothing to train."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor

    def predict(
        self, observation: np.ndarray, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The actor's action, SB3-style ``(action, None)`` (a deterministic policy)."""
        return self.actor.predict(observation, deterministic=deterministic)


def _box_arrays(space: Any, prefix: str, group: h5py.Group) -> None:
    group.create_dataset(f"{prefix}_low", data=space.low)
    group.create_dataset(f"{prefix}_high", data=space.high)


def write_actor_group(group: h5py.Group, model: Any) -> None:
    """Store the SB3 model's actor alone (its weights and the spaces it acts in) under
    ``group/actor``: what an inference-only file keeps of a seed's model."""
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from torch import nn

    from retinakit.agent.policies import LayerNormActor

    actor = model.actor
    if not isinstance(actor, LayerNormActor):
        raise ArtifactError(
            f"only DDPG's and TD3's deterministic actor can be stored without its model, not "
            f"{type(actor).__name__} (a SAC agent is kept whole)")
    if not isinstance(actor.features_extractor, FlattenExtractor) or actor.activation_fn is not (
        nn.ReLU
    ):
        raise ArtifactError(
            "only the paper's actor (flattened state, ReLU) can be stored without its model")
    node = group.create_group("actor")
    weights = node.create_group("weights")
    for name, tensor in actor.state_dict().items():
        # lossless: byte shuffle + gzip keeps ~15 % of a float32 layer off the zoo's files
        weights.create_dataset(name, data=tensor.detach().cpu().numpy(), compression="gzip",
                               compression_opts=9, shuffle=True)
    spaces_group = node.create_group("spaces")
    _box_arrays(model.observation_space, "observation", spaces_group)
    _box_arrays(model.action_space, "action", spaces_group)
    node.attrs["net_arch"] = json.dumps([int(w) for w in actor.net_arch])
    node.attrs["layer_norm"] = bool(actor.layer_norm)
    node.attrs["features_dim"] = int(actor.features_dim)
    node.attrs["normalize_images"] = bool(actor.normalize_images)


def read_actor(group: h5py.Group, device: str = "cpu") -> ActorOnly:
    """Rebuild the actor :func:`write_actor_group` stored (SB3's ``LayerNormActor``)."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from retinakit.agent.policies import LayerNormActor

    node = group["actor"]
    boxes = {}
    for prefix in ("observation", "action"):
        low = read_verified(node[f"spaces/{prefix}_low"])
        high = read_verified(node[f"spaces/{prefix}_high"])
        boxes[prefix] = spaces.Box(low=low, high=high, dtype=low.dtype)
    actor = LayerNormActor(
        boxes["observation"],
        boxes["action"],
        net_arch=json.loads(node.attrs["net_arch"]),
        features_extractor=FlattenExtractor(boxes["observation"]),
        features_dim=int(node.attrs["features_dim"]),
        normalize_images=bool(node.attrs["normalize_images"]),
        layer_norm=bool(node.attrs["layer_norm"]),
    )
    state = {name: torch.from_numpy(read_verified(ds)) for name, ds in node["weights"].items()}
    actor.load_state_dict(state)
    return ActorOnly(actor.to(device).eval())


def file_algorithm(fh: h5py.File) -> str:
    """The algorithm of an open agent artifact: its ``algorithm`` attribute, else its config's
    (neither: ddpg, the only one before)."""
    if "algorithm" in fh.attrs:
        return str(fh.attrs["algorithm"])
    return algorithm_of(info_of(fh).config)


def has_training_state(fh: h5py.File) -> bool:
    """Whether an open agent artifact holds its SB3 models whole (False: inference only)."""
    return bool(fh.attrs.get("training_state", True))


def model_from_bytes(data: np.ndarray, device: str = "cpu", algorithm: str = "ddpg") -> Any:
    """Rebuild the SB3 model of ``algorithm`` from :func:`model_to_bytes`."""
    from retinakit.agent.algorithms import model_class

    return model_class(algorithm).load(
        io.BytesIO(np.asarray(data, dtype=np.uint8).tobytes()), device=device)


def write_seed_group(
    group: h5py.Group, model_bytes: np.ndarray, stats: NormaliserStats, attrs: dict[str, Any]
) -> None:
    """Store one seed's model and statistics under ``group``."""
    group.create_dataset("model", data=model_bytes, dtype=np.uint8)
    norm = group.create_group("normaliser")
    arrays = stats.to_arrays()
    for name in ("mean", "var", "mask"):
        norm.create_dataset(name, data=arrays[name])
    for name in ("count", "clip", "epsilon"):
        norm.attrs[name] = float(arrays[name])
    for key, value in attrs.items():
        group.attrs[key] = value


def read_stats(group: h5py.Group) -> NormaliserStats:
    """A seed's normaliser statistics (checked against their recorded checksums)."""
    norm = group["normaliser"]
    return NormaliserStats(
        mean=read_verified(norm["mean"]),
        var=read_verified(norm["var"]),
        count=float(norm.attrs["count"]),
        mask=read_verified(norm["mask"]).astype(bool),
        clip=float(norm.attrs["clip"]),
        epsilon=float(norm.attrs["epsilon"]),
    )


def agent_seeds(fh: h5py.File) -> list[int]:
    """The seeds stored in an open agent artifact, in training order."""
    return [int(s) for s in json.loads(fh.attrs.get("seeds", "[]"))]


#: Which of a seed's agents :func:`load` takes: the one at the end of training, or the one at
#: its best curve point.
SNAPSHOTS = ("final", "best")


def load(
    path: str | os.PathLike, seed: int | None = None, device: str = "cpu", snapshot: str = "final"
) -> AgentModel:
    """Load an ``agent`` artifact: the primary seed's model (or ``seed``'s), ready to predict.

    ``snapshot``: "final" (the agent at the end of training, what Table V reports) or "best"
    (the same seed's agent at its best curve point).
    """
    if snapshot not in SNAPSHOTS:
        raise ArtifactError(f"snapshot: expected one of {', '.join(SNAPSHOTS)}, got {snapshot!r}")
    path = Path(path)
    with open_artifact(path, "agent") as fh:
        info = info_of(fh)
        seeds = agent_seeds(fh)
        chosen = (
            int(fh.attrs.get("primary_seed", seeds[0] if seeds else 0)) if seed is None else seed
        )
        name = f"agents/seed_{chosen}"
        if name not in fh and not has_training_state(fh):
            kept = ", ".join(n.removeprefix("seed_") for n in fh["agents"])
            raise ArtifactError(
                f"{path}: an inference-only file keeps seed {kept} only, not {chosen}; the full "
                "artifact (or a zoo copy added with --with-training-state) has every seed")
        if name not in fh:
            raise ArtifactError(
                f"{path}: no agent for seed {chosen} (expected one of {', '.join(map(str, seeds))})"
            )
        if snapshot == "best" and fh.attrs.get("snapshot") == "best":
            pass  # a copy of the best snapshot (slim_copy(snapshot="best")): the seed's agent
        elif snapshot == "best":
            if f"{name}/best" not in fh:
                raise ArtifactError(
                    f"{path}: seed {chosen} has no best snapshot (trained by an older retinakit)")
            name += "/best"
        group = fh[name]
        if "actor" in group and "model" not in group:
            model_bytes, model = None, read_actor(group, device=device)
        else:
            model_bytes, model = read_verified(require_dataset(fh, f"{name}/model")), None
        stats = read_stats(group)
        attrs = {
            k: (v.item() if hasattr(v, "item") else v)
            for k, v in fh.attrs.items()
            if k
            in (
                "state",
                "locator",
                "obs_dim",
                "action_dim",
                "feature_dim",
                "image_width",
                "image_height",
                "episode_steps",
                "primary_seed",
                "algorithm",
            )
        }
        attrs.update(
            {f"seed_{k}": (v.item() if hasattr(v, "item") else v) for k, v in group.attrs.items()}
        )
        # a copy of the best snapshot acts as it whatever was asked
        attrs["snapshot"] = "best" if fh.attrs.get("snapshot") == "best" else snapshot
    algorithm = str(attrs.get("algorithm", algorithm_of(info.config)))
    if model is None:
        model = model_from_bytes(model_bytes, device=device, algorithm=algorithm)
    network = model.policy if hasattr(model, "policy") else model.actor  # ActorOnly: its actor
    for pname, param in network.state_dict().items():  # a NaN network acts on nothing
        if param.is_floating_point():
            require_finite(param.detach().cpu().numpy(),
                           f"{path}: seed {chosen}'s network ({pname})")
    return AgentModel(
        model=model,
        normaliser=stats,
        state=str(attrs.get("state", "dynamics")),
        locator=str(attrs.get("locator", "oracle")),
        seed=chosen,
        config=info.config,
        attrs=attrs,
        path=path,
        parents=list(info.parents),
        algorithm=algorithm,
    )


def read_curve(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The learning curve(s) of an agent artifact: steps, rewards (seeds x evals), mean, std."""
    with open_artifact(path, "agent") as fh:
        return {
            name: read_verified(require_dataset(fh, f"curve/{name}"))
            for name in ("steps", "rewards", "mean", "std")
        }


def write_diagnostics(fh: h5py.File, seed: int, history: dict[str, list]) -> None:
    """Store one seed's diagnostics history (``steps`` and one list per column) under
    ``/diagnostics/seed_<seed>``."""
    from retinakit.agent.diagnostics import CLAMP, COLUMNS

    group = fh.require_group("diagnostics").create_group(f"seed_{seed}")
    group.create_dataset("steps", data=np.asarray(history.get("steps", []), dtype=np.int64))
    n = len(history.get("steps", []))
    for name in COLUMNS:
        values = history.get(name, [np.nan] * n)
        group.create_dataset(name, data=np.asarray(values, dtype=np.float32))
    group.attrs["clamp"] = CLAMP


def read_diagnostics(path: str | os.PathLike, seed: int | None = None) -> dict[str, Any]:
    """One seed's (default: the primary one's) training diagnostics from an agent artifact:
    ``steps`` and one array per column (:data:`retinakit.agent.diagnostics.COLUMNS`), with
    ``seed``, that seed's learning curve (``curve_steps``, ``curve_rewards``) and the step of
    its best snapshot (``best_step``, None where not kept). ArtifactError for an artifact
    without them (an older retinakit's) or an unknown seed."""
    from retinakit.agent.diagnostics import COLUMNS

    with open_artifact(path, "agent") as fh:
        seeds = agent_seeds(fh)
        chosen = int(fh.attrs.get("primary_seed", seeds[0] if seeds else 0)) if seed is None \
            else int(seed)
        if chosen not in seeds:
            raise ArtifactError(f"{path}: no seed {chosen} (expected one of "
                                f"{', '.join(map(str, seeds))})")
        group = fh.get(f"diagnostics/seed_{chosen}")
        if group is None:
            raise ArtifactError(f"{path}: no training diagnostics (trained by a retinakit "
                                "before they were recorded)")
        out: dict[str, Any] = {"steps": read_verified(group["steps"]).astype(np.int64)}
        for name in COLUMNS:
            out[name] = (read_verified(group[name]).astype(np.float64) if name in group
                         else np.full(len(out["steps"]), np.nan))
        out["seed"] = chosen
        out["curve_steps"] = read_verified(require_dataset(fh, "curve/steps"))
        out["curve_rewards"] = read_verified(require_dataset(fh, "curve/rewards"))[
            seeds.index(chosen)]
        best = fh.get(f"agents/seed_{chosen}/best")
        out["best_step"] = int(best.attrs["step"]) if best is not None else None
    return out


#: Groups of a vision model not carried into a features agent (the ResNet's training state).
_NOT_CARRIED = ("checkpoint",)


def embed_vision_model(fh: h5py.File, vision_path: str | os.PathLike) -> None:
    """Carry the vision model a features agent was trained on as ``/vision_model``."""
    with h5py.File(vision_path, "r") as src:
        group = fh.create_group("vision_model")
        for key, value in src.attrs.items():
            group.attrs[key] = value
        for name in src:
            if name not in _NOT_CARRIED:
                src.copy(src[name], group, name=name)


def embedded_vision_id(path: str | os.PathLike) -> str | None:
    """The artifact id of the vision model an agent file carries, or None."""
    with h5py.File(path, "r") as fh:
        return str(fh["vision_model"].attrs["id"]) if "vision_model" in fh else None


def agent_vision_path(path: str | os.PathLike, cache: str | os.PathLike | None = None) -> Path:
    """A vision_model file of the ResNet an agent carries (``/vision_model``), written once per
    model id into ``cache`` (default ``~/.cache/retinakit/vision_models``; ``RETINAKIT_CACHE``
    moves it) and reused: a zoo features agent needs no other file."""
    vision_id = embedded_vision_id(path)
    if vision_id is None:
        raise ArtifactError(f"{path}: carries no vision model")
    root = Path(cache or os.environ.get("RETINAKIT_CACHE")
                or Path.home() / ".cache" / "retinakit") / "vision_models"
    out = root / f"{vision_id}.h5"
    if not out.is_file():
        root.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f"{out.name}.{os.getpid()}.partial")
        with h5py.File(path, "r") as fh, h5py.File(tmp, "w") as dst:
            src = fh["vision_model"]
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            for name in src:
                src.copy(src[name], dst, name=name)
        os.replace(tmp, out)  # atomic: a concurrent reader sees all of it or nothing
    return out


def slim_copy(
    src: str | os.PathLike, dst: str | os.PathLike, seeds: list[int] | None = None,
    snapshot: str = "final",
) -> None:
    """Write an inference-only copy of the agent artifact ``src`` to ``dst``: for each of
    ``seeds`` (default: the primary seed) its actor and normaliser (and its best snapshot's,
    where recorded), the learning curves and, for feature states, the vision model; no critic,
    targets or optimisers. Same id and root attributes (the same trained agent), schema 2 and
    ``training_state`` False; a copy of a copy is the same file.

    ``snapshot="best"``: each kept seed's agent *is* its best snapshot (the agent at its best
    noiseless evaluation during training: SB3 EvalCallback's ``best_model``), so what loads the
    copy by default acts as that snapshot; the file says so (root ``snapshot`` "best", the seed's
    ``snapshot_step`` and ``eval_reward``)."""
    from retinakit.artifacts import SCHEMA_VERSIONS

    if snapshot not in SNAPSHOTS:
        raise ArtifactError(f"snapshot: expected one of {', '.join(SNAPSHOTS)}, got {snapshot!r}")
    src, dst = Path(src), Path(dst)
    tmp = dst.with_name(dst.name + ".partial")
    with open_artifact(src, "agent") as fin, h5py.File(tmp, "w") as fout:
        keep = seeds if seeds is not None else [int(fin.attrs.get("primary_seed", 0))]
        for key, value in fin.attrs.items():
            fout.attrs[key] = value
        fout.attrs["schema_version"] = SCHEMA_VERSIONS["agent"]
        fout.attrs["training_state"] = False
        if snapshot == "best":
            fout.attrs["snapshot"] = "best"
        for name in fin:
            if name not in ("agents", "checkpoint", "replay_buffer"):
                copy_compressed(fin[name], fout, name)
        for seed in keep:
            group = fin.get(f"agents/seed_{seed}")
            if group is None:
                raise ArtifactError(f"{src}: no agent for seed {seed}")
            pairs = [(group, group.name), (group.get("best"), f"{group.name}/best")]
            if snapshot == "best":
                best = group.get("best")
                if best is None:
                    raise ArtifactError(f"{src}: seed {seed} has no best snapshot (trained by "
                                        "an older retinakit)")
                pairs = [(best, group.name)]  # the seed's agent is its best snapshot
            for sub, target in pairs:
                if sub is None:
                    continue
                out = fout.require_group(target)
                for key, value in sub.attrs.items():
                    out.attrs[key] = value
                if snapshot == "best":
                    out.attrs["snapshot_step"] = int(sub.attrs["step"])
                sub.copy(sub["normaliser"], out, name="normaliser")
                if "actor" in sub:
                    sub.copy(sub["actor"], out, name="actor")
                else:
                    write_actor_group(out, model_from_bytes(read_verified(sub["model"]),
                                                            algorithm=file_algorithm(fin)))
        seal(fout)  # written outside ArtifactWriter: its checksums here (copied sums stay true)
    os.replace(tmp, dst)
