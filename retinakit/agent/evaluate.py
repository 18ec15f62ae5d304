"""Evaluate a trained agent by the paper's protocol (Table V), plus what the paper only describes.

Table V: mean ± std of the episode reward over 100 noiseless episodes of 5 steps. Also: the
success rate (the target centred, |u| and |v| < 0.05 by the oracle, after the last step), the
moves needed (the first step after which it was centred, over successful episodes) and the
final error in camera pixels. ``locator`` swaps what the agent sees: a dynamics agent trained
on the oracle can run on the threshold locator or on a ResNet (``vision``, paper IV.B); objects
it never saw (any object spec: duck, teddy, a file, a set such as random-test), other colours,
other tables or a second object test how it generalises.

The generalisation benchmark: ``object`` may be a comma list (``cube,duck,teddy,random-test``);
each entry is a *group* of ``episodes`` episodes (the same seeds for every group), reported on
its own (``metrics["by_group"]``) and together; ``metrics["by_object"]`` has every distinct
target (the members of a set) with its episodes, reward and success rate,
``metrics["by_family"]`` the same per shape family (the cube, each primitive shape, each
procedural family such as ell or handle, random-train / random-test, each named file) with
``metrics["worst_family"]`` (the family centred least often) and ``metrics["family_mean"]``
(the mean of the families' success rates, each family weighing alike), and where the table
top is drawn from a set (``table="test"``) ``metrics["by_table"]`` (and each group's) has every
table top the same way. With a second
object, where the final view centre is (the paper: the agent "centred roughly in the middle"
of two objects): its distance to the target, to the second object and to their midpoint
(``metrics["two_objects"]``).

The ``evaluation`` artifact (schema 1)::

    /episode_rewards  float32 (N,)    one reward per episode
    /success          bool (N,)       centred after the last step
    /moves_needed     int32 (N,)      first centred step (1-based), 0 = never
    /final_uv         float32 (N, 2)  oracle (u, v) after the last step
    /final_error_px   float32 (N,)    |final (u, v)| in camera pixels
    /step_rewards     float32 (N, T)  the reward of each of the T steps
    /step_uv          float32 (N, T+1, 2)  oracle (u, v) at the reset and after each step
    /seen_uv          float32 (N, T+1, 2)  (u, v) the agent was given (dynamics states only)
    /group            int32 (N,)      index of each episode's group in attrs["groups"]
    /objects          bytes (N,)      what the target was in each episode
    /tables           bytes (N,)      the table top of each episode (its label)
    /final_ee_xy      float32 (N, 2)  end effector (the view centre) after the last step
    /objects_xyz      float32 (N, k, 3)  centres of the target (and second object)
    root attrs: subject ("agent"), metrics (JSON), state, locator, object, groups (JSON)

Written by :func:`evaluate_agent` with ``out``, the partial file keeps every finished range of
episodes (``/episode_records``, checkpointed after each range, removed when the file is
finished), so a run killed at any moment goes on with ``resume=True`` from the episodes it had
and writes the file an uninterrupted run writes.
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.agent.artifact import (
    SNAPSHOTS,
    AgentModel,
    agent_vision_path,
    embedded_vision_id,
    load,
)
from retinakit.agent.episodes import EpisodeRecord, run_episode
from retinakit.agent.states import (
    LOCATORS,
    check_vision_matches,
    env_config,
    is_features,
    load_vision_model,
    make_state_env,
    vision_image_size,
)
from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    append_rows,
    checkpoint,
    create_rows,
    finish_rename,
    finished_run,
    guard_output,
    on_existing_of,
    parent_record,
    rows_intact,
    truncate_rows,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import config_to_dict, require
from retinakit.integrity import require_finite
from retinakit.sim.centre import DEFAULT_LABEL_CENTRE
from retinakit.sim.objects import check_objects
from retinakit.video import VideoFrame, check_video_path, locator_retina, write_video

#: Evaluation episodes are seeded from here unless told otherwise (unlike training's).
DEFAULT_EVAL_SEED = 2_000_000
#: Longest object name kept in ``/objects``.
OBJECT_NAME_BYTES = 64
#: Episodes per task on a backend's workers (a range of one group).
EPISODES_PER_TASK = 5


@dataclass
class EvaluateAgentConfig:
    """Options of :func:`evaluate_agent`."""

    #: The ``agent`` artifact.
    agent: str
    #: What gives (u, v) to a dynamics agent: "oracle", "threshold" or "vision"; None: the one
    #: it was trained with. Features agents take none (they read the images themselves).
    locator: str | None = None
    #: A ``vision_model`` artifact: for ``locator="vision"``; for a features agent, overrides
    #: the vision model it was trained with.
    vision: str | None = None
    #: Episodes and steps per episode (the paper: 100 x 5).
    episodes: int = 100
    steps: int = 5
    #: The target: an object spec (``retinakit.sim.objects``: cube, duck, teddy, a file, a set
    #: such as random-test); a comma list is evaluated entry by entry (groups).
    object: str = "cube"
    #: An optional second object in view (any object spec).
    second_object: str | None = None
    #: Scale of URDF/mesh files, the target's colour (None: its own), the table top and the
    #: randomised factors, as in ``HandEyeConfig``.
    object_scale: float = 1.0
    colour: tuple[float, float, float] | None = None
    table: str = "default"
    #: A task variant (``retinakit.sim.tasks``: paper, small, lookalike, clutter): its preset
    #: of scene options over these.
    task: str = "paper"
    #: Which point of the target its reward and "centred" follow (``retinakit.sim.centre``).
    label_centre: str = DEFAULT_LABEL_CENTRE
    randomise: tuple[str, ...] = ()
    #: Episode i uses seed + i.
    seed: int = DEFAULT_EVAL_SEED
    #: Which of the artifact's seeds to evaluate (None: the primary one).
    agent_seed: int | None = None
    #: That seed's agent at the end of training ("final") or at its best curve point ("best").
    snapshot: str = "final"
    #: Camera image size; None: the agent's training size (or the environment default).
    width: int | None = None
    height: int | None = None
    #: Write a video (.mp4, H.264) or an image strip (.png) of the first episodes here
    #: (:mod:`retinakit.video`: camera, cortical and back-projected images).
    video: str | None = None
    #: How many episodes (of the first group) the video shows.
    video_episodes: int = 1
    #: Numerics of the vision model ("fp32" or "bf16"); "": those it was trained in.
    precision: str = ""
    #: ``locator="vision"``: fixations per frame (1, or a k x k grid: 9, 25) and their spacing
    #: as a fraction of the image height (``retinakit.vision.fixations``).
    fixations: int = 1
    saccade: float = 0.05
    #: ``locator="vision"``: a second camera beside the first, the table this fraction of the
    #: image width apart in the two views (0: one camera; ``retinakit.vision.stereo``).
    stereo: float = 0.0

    def validate(self) -> None:
        require(
            self.locator is None or self.locator in LOCATORS,
            f"--locator: expected one of {', '.join(LOCATORS)}, found {self.locator!r}",
        )
        require(
            self.locator != "vision" or self.vision is not None,
            "--locator vision needs a vision model: pass --vision vision.h5",
        )
        require(self.episodes >= 1, f"--episodes: expected >= 1, found {self.episodes}")
        require(self.snapshot in SNAPSHOTS,
                f"--snapshot: expected one of {', '.join(SNAPSHOTS)}, found {self.snapshot!r}")
        require(self.steps >= 1, f"--steps: expected >= 1, found {self.steps}")
        from retinakit.vision.fixations import check_locator_fixations

        check_locator_fixations(self.locator, self.fixations, self.saccade, self.stereo)
        for group in self.groups:
            self.scene_config(group)  # validates every scene option, one line each
        check_video_path(self.video)
        require(self.video_episodes >= 1,
                f"--video-episodes: expected >= 1, found {self.video_episodes}")

    def __post_init__(self) -> None:
        self.randomise = tuple(self.randomise)
        if self.colour is not None:
            self.colour = tuple(float(c) for c in self.colour)  # type: ignore[assignment]

    @property
    def groups(self) -> list[str]:
        """The object specs evaluated one after another (the entries of ``object``)."""
        return [part.strip() for part in self.object.split(",") if part.strip()] or [""]

    def scene_extra(self) -> dict[str, Any]:
        """HandEyeConfig fields of the scene beyond the objects (``task``'s preset included)."""
        from retinakit.sim.tasks import task_fields

        return task_fields(self.task, {
            "object_scale": self.object_scale, "colour": self.colour, "table": self.table,
            "randomise": self.randomise, "label_centre": self.label_centre})

    def scene_config(self, group: str):
        """The environment's config for one group (raises ConfigError for a bad option)."""
        from retinakit.sim import HandEyeConfig

        return HandEyeConfig(object=group, second_object=self.second_object,
                             **self.scene_extra())


@dataclass
class AgentEvaluation:
    """Per-episode results and the summary metrics."""

    episode_rewards: np.ndarray
    success: np.ndarray
    moves_needed: np.ndarray
    final_uv: np.ndarray
    final_error_px: np.ndarray
    metrics: dict[str, Any]
    video: Path | None = None
    #: The retina the video shows (the locator's; None: the display retina).
    video_retina: Any = field(default=None, repr=False)
    records: list[EpisodeRecord] = field(default_factory=list, repr=False)
    #: Index of each episode's group in ``groups``.
    group: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    groups: list[str] = field(default_factory=list)


def summarise(records: list[EpisodeRecord], image_size: tuple[int, int]) -> dict[str, Any]:
    """Table V's mean ± std episode reward, success rate, moves needed, final pixel error; the
    mean reward of each step; for dynamics states, the locator's error on the states visited
    (mean |seen - oracle| of u plus v: at the reset, and after the moves)."""
    rewards = np.asarray([r.reward for r in records], dtype=np.float64)
    success = np.asarray([r.success for r in records], dtype=bool)
    moves = np.asarray([r.moves_needed for r in records], dtype=np.int32)
    final_uv = np.asarray([r.uv[-1] for r in records], dtype=np.float64)
    err_px = np.linalg.norm(final_uv * np.array([image_size[0] / 2, image_size[1] / 2]), axis=1)
    ok = moves[success]
    return {
        "episodes": len(records),
        "steps": len(records[0].rewards) if records else 0,
        "mean_reward": float(rewards.mean()),
        "std_reward": float(rewards.std()),
        "success_rate": float(success.mean()),
        "mean_moves_needed": float(ok.mean()) if ok.size else float("nan"),
        "final_error_px_mean": float(err_px.mean()),
        "final_error_px_median": float(np.median(err_px)),
        "final_error_uv_mean": float(np.abs(final_uv).sum(axis=1).mean()),
        "image_width": int(image_size[0]),
        "image_height": int(image_size[1]),
        "mean_reward_by_step": [float(r) for r in np.mean(step_rewards(records), axis=0)]
        if records else [],
        **_locator_errors(records),
    }


def step_rewards(records: list[EpisodeRecord]) -> np.ndarray:
    """(episodes, steps) rewards."""
    return np.asarray([r.rewards for r in records], dtype=np.float32)


def step_uv(records: list[EpisodeRecord]) -> np.ndarray:
    """(episodes, steps + 1, 2) oracle (u, v): at the reset, then after each step."""
    return np.asarray([[r.start_uv, *r.uv] for r in records], dtype=np.float32)


def seen_uv(records: list[EpisodeRecord]) -> np.ndarray | None:
    """(episodes, steps + 1, 2) (u, v) the agent was given; None when not recorded (features)."""
    if not records or any(not r.seen_uv or r.start_uv is None for r in records):
        return None
    return np.asarray([r.seen_uv for r in records], dtype=np.float32)


def _locator_errors(records: list[EpisodeRecord]) -> dict[str, float]:
    seen = seen_uv(records)
    if seen is None:
        return {}
    # the locator sees clipped (u, v): compare with the oracle clipped the same way
    error = np.abs(seen - np.clip(step_uv(records), -1, 1))
    error = error.sum(axis=-1)
    return {
        "locator_error_uv_start": float(error[:, 0].mean()),
        "locator_error_uv_after_moves": float(error[:, 1:].mean()),
    }


def by_object(records: list[EpisodeRecord], key: str = "object") -> list[dict[str, Any]]:
    """Each distinct target (e.g. the members of a set drawn in the episodes; with ``key=
    "table"``, each table top) with its episode count, mean ± std reward and success rate, in
    order of first appearance."""
    names = [str(r.final_info.get(key, "")) for r in records]
    rows = []
    for name in dict.fromkeys(names):
        mine = [r for r, n in zip(records, names, strict=True) if n == name]
        rewards = np.asarray([r.reward for r in mine])
        rows.append({key: name, "episodes": len(mine), "mean_reward": float(rewards.mean()),
                     "std_reward": float(rewards.std()),
                     "success_rate": float(np.mean([r.success for r in mine]))})
    return rows


def by_family(records: list[EpisodeRecord]) -> dict[str, Any]:
    """The benchmark's per-shape-family report: ``by_family`` (rows as :func:`by_object`, keyed
    by ``family``), ``worst_family`` (the row centred least often; ties: the lower reward) and
    ``family_mean`` (the mean success rate and reward over families, each family weighing
    alike, so a family drawn rarely counts as much as a common one)."""
    rows = by_object(records, key="family")
    worst = min(rows, key=lambda r: (r["success_rate"], r["mean_reward"]))
    return {"by_family": rows, "worst_family": worst,
            "family_mean": {"success_rate": float(np.mean([r["success_rate"] for r in rows])),
                            "mean_reward": float(np.mean([r["mean_reward"] for r in rows])),
                            "families": len(rows)}}


def by_table(records: list[EpisodeRecord]) -> dict[str, list[dict[str, Any]]]:
    """``{"by_table": rows}`` (see :func:`by_object`) when the episodes drew more than one table
    top (``--table test`` or another set), else nothing."""
    rows = by_object(records, key="table")
    return {"by_table": rows} if len(rows) > 1 else {}


def final_ee_xy(records: list[EpisodeRecord]) -> np.ndarray:
    """(episodes, 2) end effector after the last step: the view centre (the camera looks
    straight down)."""
    return np.asarray([r.final_info.get("ee_xy", (np.nan, np.nan)) for r in records],
                      dtype=np.float32).reshape(len(records), 2)


def objects_xyz(records: list[EpisodeRecord]) -> np.ndarray:
    """(episodes, k, 3) centres of the objects (target first) in each episode."""
    return np.asarray([r.final_info.get("objects_xyz", np.full((1, 3), np.nan))
                       for r in records], dtype=np.float32)


def two_object_measures(records: list[EpisodeRecord]) -> dict[str, float]:
    """Where the final view centre is with two objects in view: its mean distance (cm) to the
    target, the second object and their midpoint, and how often each of the three is the
    nearest. Empty without a second object."""
    xyz = objects_xyz(records)
    if xyz.ndim != 3 or xyz.shape[1] < 2:
        return {}
    centre = final_ee_xy(records)
    target, second = xyz[:, 0, :2], xyz[:, 1, :2]
    distances = np.stack([np.linalg.norm(centre - p, axis=1) * 100
                          for p in (target, second, (target + second) / 2)], axis=1)
    nearest = np.argmin(distances, axis=1)
    names = ("target", "second", "midpoint")
    return {
        "objects_apart_cm_mean": float(np.linalg.norm(target - second, axis=1).mean() * 100),
        **{f"distance_to_{n}_cm_mean": float(distances[:, i].mean()) for i, n in enumerate(names)},
        **{f"nearest_{n}": float(np.mean(nearest == i)) for i, n in enumerate(names)},
    }


def _agent_env_options(agent: AgentModel, cfg: EvaluateAgentConfig) -> tuple[str, Any, list]:
    """The locator and vision model the evaluation runs with (checked against the agent)."""
    parents = []
    if is_features(agent.state):
        require(
            cfg.locator is None,
            f"--locator: a features agent reads the images itself; found --locator {cfg.locator}",
        )
        vision_path = cfg.vision
        if vision_path is None and embedded_vision_id(agent.path) is not None:
            vision_path = agent_vision_path(agent.path)  # the ResNet it carries
        if vision_path is None:
            recorded = [p["path"] for p in agent.parents if p.get("kind") == "vision_model"]
            trained = recorded[0] if recorded else agent.config.get("vision")
            require(
                bool(trained) and Path(trained).exists(),
                f"{agent.path}: the vision model it was trained with ({trained or '?'}) "
                "is not available; pass --vision vision.h5",
            )
            vision_path = trained
        parents.append(parent_record(vision_path))
        return "oracle", load_vision_model(vision_path, cfg.precision or None), parents
    locator = cfg.locator or agent.locator or "oracle"
    if locator == "vision":
        parents.append(parent_record(cfg.vision))
        return locator, load_vision_model(cfg.vision, cfg.precision or None), parents
    require(
        cfg.vision is None, "--vision: only used with --locator vision (or for a features agent)"
    )
    return locator, None, parents


def _frame_fn(env_base: Any):
    def frame(env) -> np.ndarray:  # noqa: ARG001
        return env_base.render_camera()

    return frame


def episode_frames(episode: EpisodeRecord, show_seen: bool, index: int = 0) -> list[VideoFrame]:
    """An episode's recorded frames for :mod:`retinakit.video`: the target's true position in
    every frame, with ``show_seen`` the locator's (u, v) the agent was given (dynamics agents
    record it), and each step's reward; ``index``: the episode's number."""
    truth = [episode.start_uv, *episode.uv]
    seen = list(episode.seen_uv) if show_seen else []
    steps = len(episode.rewards)
    totals = np.cumsum(episode.rewards)
    return [VideoFrame(image=f, true_uv=truth[i] if i < len(truth) else None,
                       seen_uv=seen[i] if i < len(seen) else None, episode=index, step=i,
                       steps=steps, reward=episode.rewards[i - 1] if 0 < i <= steps else None,
                       total=float(totals[i - 1]) if 0 < i <= steps else None)
            for i, f in enumerate(episode.frames)]


def camera_size(agent: AgentModel, cfg: EvaluateAgentConfig, locator: str,
                vision_model: Any) -> tuple[int | None, int | None]:
    """The camera's (width, height): as given, else a vision locator's training size (a
    dynamics agent does not depend on it: the zoo's was trained at 1280x800, its locators at
    320x200), else the agent's training size (None: the environment's default)."""
    trained = vision_image_size(vision_model) if locator == "vision" else None
    if trained is not None:
        own: tuple[int | None, int | None] = trained
    else:
        own = (int(agent.attrs.get("image_width") or 0) or None,
               int(agent.attrs.get("image_height") or 0) or None)
    return cfg.width or own[0], cfg.height or own[1]


def _open_env(agent: AgentModel, cfg: EvaluateAgentConfig, group: str, locator: str,
              vision_model: Any):
    from retinakit.vision.fixations import locator_options

    width, height = camera_size(agent, cfg, locator, vision_model)
    env = make_state_env(
        agent.state, locator, vision_model, width=width, height=height,
        episode_steps=cfg.steps, obj=group, second_object=cfg.second_object,
        extra=cfg.scene_extra(),
        locator_options=locator_options(locator, cfg.fixations, cfg.saccade, cfg.stereo),
    )
    require(
        int(np.prod(env.observation_space.shape)) == agent.obs_dim,
        f"{cfg.agent}: the agent expects a {agent.obs_dim}-d state but this environment gives "
        f"{int(np.prod(env.observation_space.shape))}-d (a vision model with other features?)",
    )
    return env


def _eval_setup(cfg: EvaluateAgentConfig, loaded: tuple | None = None) -> dict[str, Any]:
    """A worker's agent, locator and vision model (``loaded``: those of the calling process,
    when the work runs there), and the environment of the group it last ran."""
    if loaded is None:
        agent = load(cfg.agent, seed=cfg.agent_seed, snapshot=cfg.snapshot)
        locator, vision_model, _ = _agent_env_options(agent, cfg)
    else:
        agent, locator, vision_model = loaded
    return {"cfg": cfg, "agent": agent, "locator": locator, "vision": vision_model,
            "group": None, "env": None}


def _eval_teardown(state: dict[str, Any]) -> None:
    if state["env"] is not None:
        state["env"].close()


def _eval_task(state: dict[str, Any], item: tuple[int, int, int]
               ) -> tuple[list[EpisodeRecord], tuple[int, int]]:
    """Episodes ``first .. last - 1`` of group ``g`` (each seeded by its index alone); the
    first ``video_episodes`` of the first group record their frames when a video is asked
    for."""
    g, first, last = item
    cfg, agent = state["cfg"], state["agent"]
    if state["group"] != g:
        _eval_teardown(state)
        state["env"] = None
        state["env"] = _open_env(agent, cfg, cfg.groups[g], state["locator"], state["vision"])
        state["group"] = g
    env = state["env"]
    base = env.unwrapped
    records = []
    for i in range(first, last):
        frame = _frame_fn(base) if (cfg.video and g == 0 and i < cfg.video_episodes) else None
        records.append(run_episode(env, agent.act, cfg.seed + i, frame=frame,
                                   uv_in_state=agent.state == "dynamics"))
    return records, (base.config.width, base.config.height)


def _describe_episodes(cfg: EvaluateAgentConfig, item: tuple[int, int, int]) -> str:
    g, first, last = item
    where = f" of group {cfg.groups[g]}" if len(cfg.groups) > 1 else ""
    return f"episodes {first}-{last - 1}{where}"


def evaluate_agent(cfg: EvaluateAgentConfig, *, show_progress: bool = True,
                   backend: Backend | None = None, out: str | Path | None = None,
                   resume: bool = False,
                   on_existing: OnExisting | str | None = None) -> AgentEvaluation:
    """Run ``cfg.episodes`` noiseless episodes per group and measure them (see the module
    docstring). ``backend``: where the episodes run (:mod:`retinakit.backends`: ranges of
    :data:`EPISODES_PER_TASK` episodes as tasks; default this process); results do not
    depend on it. ``out``: also write the ``evaluation`` artifact there, each finished range
    checkpointed into its partial file; ``resume=True`` (``on_existing`` "resume") goes on from
    the ranges an interrupted run (same options) had finished, and reads a finished ``out``
    back; ``on_existing``: what else happens to an existing ``out`` (:class:`OnExisting`)."""
    cfg.validate()
    backend = prepare(backend)
    agent = load(cfg.agent, seed=cfg.agent_seed, snapshot=cfg.snapshot)
    locator, vision_model, _ = _agent_env_options(agent, cfg)
    for group in cfg.groups:  # files that do not load or fit fail before any episode runs
        check_objects(cfg.scene_config(group).object_spec, cfg.object_scale)
    if vision_model is not None:  # a camera the locator was not made for: before any file
        width, height = camera_size(agent, cfg, locator, vision_model)
        view = env_config(agent.state, locator, width=width, height=height,
                          episode_steps=cfg.steps, obj=cfg.groups[0], extra=cfg.scene_extra())
        check_vision_matches(vision_model, view.width, view.height, "--vision")
    ranges = [(g, first, min(first + EPISODES_PER_TASK, cfg.episodes))
              for g in range(len(cfg.groups))
              for first in range(0, cfg.episodes, EPISODES_PER_TASK)]
    mode = on_existing_of(on_existing, resume=resume)
    if out is not None:
        config = with_backend(config_to_dict(cfg), backend)
        parents = _evaluation_parents(cfg)
        if mode is OnExisting.RESUME:
            finish_rename(out)  # killed between its close and its rename: finished
            if finished_run(out, "evaluation", config, parents=parents):
                return _read_evaluation(Path(out))
        guard_output(out, mode, resumable=True)  # before any episode: a refusal costs nothing
    with ExitStack() as stack:
        kept = None
        if out is not None:
            writer = stack.enter_context(ArtifactWriter(
                out, "evaluation", config=config, seed=cfg.seed, parents=parents,
                resumable=True, on_existing=mode, check=_EpisodeRows.check))
            kept = _EpisodeRows(writer.file, writer.resumed)
        result = _run_ranges(cfg, agent, locator, vision_model, ranges, backend, kept,
                             show_progress)
        if kept is not None:
            kept.finish(result)
    return result


def _read_evaluation(out: Path) -> AgentEvaluation:
    """A finished agent evaluation read back (without its episode records)."""
    with h5py.File(out, "r") as fh:
        return AgentEvaluation(
            episode_rewards=fh["episode_rewards"][()], success=fh["success"][()],
            moves_needed=fh["moves_needed"][()], final_uv=fh["final_uv"][()],
            final_error_px=fh["final_error_px"][()],
            metrics=json.loads(fh.attrs["metrics"]), group=fh["group"][()],
            groups=json.loads(fh.attrs["groups"]))


def _run_ranges(cfg: EvaluateAgentConfig, agent: AgentModel, locator: str, vision_model: Any,
                ranges: list[tuple[int, int, int]], backend: Backend | None,
                kept: _EpisodeRows | None, show_progress: bool) -> AgentEvaluation:
    """The episodes of ``ranges`` (those ``kept`` has already, then the others, each kept as it
    finishes) and their measures."""
    import functools

    from retinakit.progress import progress_bar

    records: list[EpisodeRecord] = []
    group_of: list[int] = []
    video = None
    frames: list[VideoFrame] = []
    image_size = (0, 0)
    done_ranges = 0
    if kept is not None:
        records, group_of, image_size, done_ranges = kept.restore()
    # frames are not kept: the video's episodes that are done already are run again for them
    again = min(cfg.video_episodes, sum(1 for g in group_of if g == 0)) if cfg.video else 0
    if again:
        state = _eval_setup(cfg, (agent, locator, vision_model))
        try:
            shown, _ = _eval_task(state, (0, 0, again))
        finally:
            _eval_teardown(state)
        for i, episode in enumerate(shown):
            frames += episode_frames(episode, locator != "oracle", index=i)
    total = cfg.episodes * len(cfg.groups)
    todo = ranges[done_ranges:]
    remote = backend is not None and backend.is_ray
    results = ordered_map(
        _eval_task, todo, backend=backend, setup=_eval_setup,
        setup_args=(cfg,) if remote else (cfg, (agent, locator, vision_model)),
        teardown=_eval_teardown, describe=functools.partial(_describe_episodes, cfg))
    with progress_bar(total, "evaluate", unit="episodes", completed=len(records),
                      disable=not show_progress) as bar:
        for (g, _, _), (done, size) in zip(todo, results, strict=True):
            image_size = size
            for episode in done:
                records.append(episode)
                group_of.append(g)
                if episode.frames:
                    frames += episode_frames(episode, locator != "oracle",
                                             index=len(records) - 1)
            if kept is not None:
                kept.append(done, g, size)
            # One advance per range (its episodes arrive together): advancing once per
            # episode made rich's rate a burst's, ~10^5 episodes/s.
            bar.advance(len(done))
            rewards = [r.reward for r in records]
            bar.status(f"reward {np.mean(rewards):+.3f} ± {np.std(rewards):.3f}")
    # NaN rewards are no evaluation: refused before anything is printed or written
    require_finite([r.reward for r in records], f"{cfg.agent}: its episode rewards")
    retina = None
    if frames:
        retina = locator_retina(vision_model)
        video = write_video(frames, Path(cfg.video), retina=retina)  # type: ignore[arg-type]
    metrics = summarise(records, image_size)
    metrics.update(
        state=agent.state,
        locator=locator if agent.state == "dynamics" else "",
        object=cfg.object,
        second_object=cfg.second_object or "",
        table=cfg.table,
        randomise=",".join(cfg.randomise),
        agent_seed=agent.seed,
        snapshot=agent.attrs.get("snapshot", cfg.snapshot),  # a best copy says so
        # the training step the evaluated agent is from (the best snapshot's, or the last)
        snapshot_step=int(agent.attrs.get("seed_step", agent.attrs.get("seed_steps", 0))),
        fixations=cfg.fixations if locator == "vision" else 1,
        stereo=cfg.stereo if locator == "vision" else 0.0,
    )
    groups = np.asarray(group_of, dtype=np.int32)
    if len(cfg.groups) > 1:
        metrics["by_group"] = []
        for g, group in enumerate(cfg.groups):
            mine = [r for r, k in zip(records, groups, strict=True) if k == g]
            metrics["by_group"].append({"object": group, **summarise(mine, image_size),
                                        **by_table(mine)})
    metrics["by_object"] = by_object(records)
    metrics.update(by_family(records))
    metrics.update(by_table(records))
    two = two_object_measures(records)
    if two:
        metrics["two_objects"] = two
    final_uv = np.asarray([r.uv[-1] for r in records], dtype=np.float32)
    return AgentEvaluation(
        episode_rewards=np.asarray([r.reward for r in records], dtype=np.float32),
        success=np.asarray([r.success for r in records], dtype=bool),
        moves_needed=np.asarray([r.moves_needed for r in records], dtype=np.int32),
        final_uv=final_uv,
        final_error_px=np.linalg.norm(
            final_uv * np.array([image_size[0] / 2, image_size[1] / 2], dtype=np.float32), axis=1
        ).astype(np.float32),
        metrics=metrics,
        video=video,
        video_retina=retina,
        records=records,
        group=groups,
        groups=cfg.groups,
    )


#: The zoo models the baselines run (:func:`baseline_configs`): the dynamics agent, and the
#: any-object locator with the fixations its card asks for.
BASELINE_AGENT = "ddpg_dynamics"
BASELINE_LOCATOR = "resnet64_retina_anyobject"
BASELINE_FIXATIONS = 25


def baseline_configs(cfg: EvaluateAgentConfig, image_size: tuple[int, int],
                     zoo: str | Path | None = None) -> dict[str, EvaluateAgentConfig]:
    """What a reader compares an evaluation with, on the same episodes (seeds, objects, table,
    factors): ``"oracle"``, a dynamics agent given the oracle's (u, v) (the agent itself, or
    for a features agent the zoo's dynamics agent): what a perfect locator reaches, the ceiling
    the agent and the label convention set; ``"zoo locator"``, the zoo's dynamics agent on the
    zoo's any-object locator (25 fixations): what one gets without training anything. A
    baseline that is the evaluation itself is left out. ``image_size``: the evaluation's camera
    (the oracle's run keeps it, so its pixel errors compare)."""
    from dataclasses import replace

    from retinakit.zoo.registry import model_file

    agent = load(cfg.agent, seed=cfg.agent_seed, snapshot=cfg.snapshot)
    locator = None if is_features(agent.state) else (cfg.locator or agent.locator or "oracle")
    zoo_agent = str(model_file(BASELINE_AGENT, "baseline agent", zoo))
    zoo_locator = str(model_file(BASELINE_LOCATOR, "baseline locator", zoo))
    plain = dict(video=None, video_episodes=1, fixations=1, stereo=0.0, precision="")
    found = {}
    if locator != "oracle":
        oracle_agent = cfg.agent if locator is not None else zoo_agent
        found["oracle"] = replace(
            cfg, agent=oracle_agent, locator="oracle", vision=None,
            width=image_size[0], height=image_size[1], **plain,
            **({} if locator is not None else dict(agent_seed=None, snapshot="final")))
    same = (locator == "vision" and cfg.vision is not None
            and Path(cfg.vision).resolve() == Path(zoo_locator).resolve()
            and Path(cfg.agent).resolve() == Path(zoo_agent).resolve())
    if not same:
        found["zoo locator"] = replace(
            cfg, agent=zoo_agent, agent_seed=None, snapshot="final", locator="vision",
            vision=zoo_locator, width=None, height=None,
            **{**plain, "fixations": BASELINE_FIXATIONS})
    return found


def _evaluation_parents(cfg: EvaluateAgentConfig) -> list[dict[str, str]]:
    parents = [parent_record(cfg.agent)]
    if cfg.vision is not None:
        parents.append(parent_record(cfg.vision))
    return parents


def write_agent_evaluation(
    cfg: EvaluateAgentConfig, result: AgentEvaluation, out: str | Path,
    backend: Backend | None = None, on_existing: OnExisting | str = OnExisting.REFUSE,
) -> Path:
    """Write the ``evaluation`` artifact of an agent (layout in the module docstring);
    ``backend``: the one that ran it, recorded in the config. (``evaluate_agent(cfg, out=...)``
    writes the same file as it goes, resumably.)"""
    config = with_backend(config_to_dict(cfg), backend)
    with ArtifactWriter(out, "evaluation", config=config, seed=cfg.seed,
                        parents=_evaluation_parents(cfg), on_existing=on_existing) as writer:
        _write_evaluation(writer.file, result)
    return Path(out)


def _write_evaluation(fh: h5py.File, result: AgentEvaluation) -> None:
    """The datasets and attributes of an agent's ``evaluation`` artifact."""
    fh.attrs["subject"] = "agent"
    fh.attrs["metrics"] = json.dumps(result.metrics, sort_keys=True)
    for key in ("state", "locator", "object"):
        fh.attrs[key] = str(result.metrics.get(key, ""))
    fh.create_dataset("episode_rewards", data=result.episode_rewards)
    fh.create_dataset("success", data=result.success)
    fh.create_dataset("moves_needed", data=result.moves_needed)
    fh.create_dataset("final_uv", data=result.final_uv)
    fh.create_dataset("final_error_px", data=result.final_error_px)
    fh.create_dataset("step_rewards", data=step_rewards(result.records))
    fh.create_dataset("step_uv", data=step_uv(result.records))
    seen = seen_uv(result.records)
    if seen is not None:
        fh.create_dataset("seen_uv", data=seen)
    fh.attrs["groups"] = json.dumps(result.groups)
    fh.create_dataset("group", data=result.group)
    names = [str(r.final_info.get("object", "")).encode()[:OBJECT_NAME_BYTES]
             for r in result.records]
    fh.create_dataset("objects", data=np.asarray(names, dtype=f"S{OBJECT_NAME_BYTES}"))
    tables = [str(r.final_info.get("table", "")).encode()[:OBJECT_NAME_BYTES]
              for r in result.records]
    fh.create_dataset("tables", data=np.asarray(tables, dtype=f"S{OBJECT_NAME_BYTES}"))
    fh.create_dataset("final_ee_xy", data=final_ee_xy(result.records))
    fh.create_dataset("objects_xyz", data=objects_xyz(result.records))


#: The partial evaluation file's group of finished episodes.
RECORDS_GROUP = "episode_records"
#: Longest object or table name a partial file keeps (fixed-size rows: HDF5's variable-length
#: strings live in a heap that a kill can leave inconsistent); a longer one is cut there, so
#: only then a resumed run's ``by_object`` names differ from an uninterrupted run's.
KEPT_NAME_BYTES = 512


class _EpisodeRows:
    """The finished episodes of a partial evaluation file, one row each, exactly as
    :func:`run_episode` gave them (what the measures read of them): so a resumed run's
    measures are an uninterrupted run's. Rows are uncompressed (a checkpointed row never
    moves); the datasets are made with the first range (their shapes are its episodes')."""

    def __init__(self, fh: h5py.File, resumed: bool) -> None:
        self.fh = fh
        self.group = fh.require_group(RECORDS_GROUP)
        done = int(fh.attrs.get("rows_done", 0)) if resumed else 0
        for name in self.group:
            truncate_rows(self.group[name], done)
        if not resumed:
            fh.attrs["ranges_done"] = 0
        checkpoint(fh, rows_done=done)  # the layout (or the rows cut back to) is durable

    @staticmethod
    def check(fh: h5py.File) -> str | None:
        """Why a partial file's kept episodes cannot be resumed (see ``rows_intact``)."""
        done = int(fh.attrs.get("rows_done", 0))
        if done == 0:
            return None
        group = fh.get(RECORDS_GROUP)
        if group is None:
            return f"'{RECORDS_GROUP}' is missing"
        return rows_intact(group, list(group), done)

    @staticmethod
    def _fields(record: EpisodeRecord, g: int) -> dict[str, np.ndarray]:
        steps = len(record.rewards)
        info = record.final_info
        start = record.start_uv if record.start_uv is not None else (np.nan, np.nan)
        fields = {
            "group": np.int32(g),
            "steps": np.int32(steps),
            "reward": np.float64(record.reward),
            "rewards": np.asarray(record.rewards, np.float64),
            "uv": np.asarray(record.uv, np.float32).reshape(steps, 2),
            "centred": np.asarray(record.centred, np.uint8),
            "actions": np.asarray(record.actions, np.float32).reshape(steps, -1),
            "start_uv": np.asarray(start, np.float32),
            "has_start_uv": np.uint8(record.start_uv is not None),
            "object": np.bytes_(str(info.get("object", "")).encode()[:KEPT_NAME_BYTES]),
            "family": np.bytes_(str(info.get("family", "")).encode()[:KEPT_NAME_BYTES]),
            "table": np.bytes_(str(info.get("table", "")).encode()[:KEPT_NAME_BYTES]),
            "ee_xy": np.asarray(info.get("ee_xy", (np.nan, np.nan)), np.float32).reshape(2),
            "objects_xyz": np.asarray(info.get("objects_xyz", np.full((1, 3), np.nan)),
                                      np.float32),
        }
        if record.seen_uv:
            fields["seen_uv"] = np.asarray(record.seen_uv, np.float32)
        return fields

    def append(self, records: list[EpisodeRecord], g: int, image_size: tuple[int, int]) -> None:
        """Keep one finished range of group ``g`` and checkpoint it."""
        rows = [self._fields(r, g) for r in records]
        for name in rows[0]:
            values = [row[name] for row in rows]
            if name not in self.group:
                dtype = (f"S{KEPT_NAME_BYTES}" if name in ("object", "table", "family")
                         else values[0].dtype)
                create_rows(self.group, name, np.shape(values[0]), dtype, compression=None)
            append_rows(self.group[name], np.asarray(values, dtype=self.group[name].dtype))
        done = int(self.fh.attrs["rows_done"]) + len(records)
        checkpoint(self.fh, rows_done=done, ranges_done=int(self.fh.attrs["ranges_done"]) + 1,
                   image_width=image_size[0], image_height=image_size[1])

    def restore(self) -> tuple[list[EpisodeRecord], list[int], tuple[int, int], int]:
        """The kept episodes, their groups, the image size and how many ranges they fill."""
        done = int(self.fh.attrs["rows_done"])
        if done == 0:
            return [], [], (0, 0), 0
        col = {name: self.group[name][:done] for name in self.group}
        if "family" not in col:  # kept before families were: named by their objects
            col["family"] = col["object"]
        for name in ("object", "table", "family"):
            col[name] = [bytes(v).decode(errors="replace") for v in col[name]]
        records = []
        for i in range(done):
            steps = int(col["steps"][i])
            records.append(EpisodeRecord(
                reward=float(col["reward"][i]),
                rewards=[float(x) for x in col["rewards"][i][:steps]],
                uv=list(col["uv"][i][:steps]),
                centred=[bool(x) for x in col["centred"][i][:steps]],
                actions=list(col["actions"][i][:steps]),
                start_uv=col["start_uv"][i] if col["has_start_uv"][i] else None,
                seen_uv=list(col["seen_uv"][i]) if "seen_uv" in col else [],
                final_info={"object": col["object"][i], "table": col["table"][i],
                            "family": col["family"][i],
                            "ee_xy": col["ee_xy"][i], "objects_xyz": col["objects_xyz"][i]},
            ))
        size = (int(self.fh.attrs["image_width"]), int(self.fh.attrs["image_height"]))
        return records, [int(g) for g in col["group"]], size, int(self.fh.attrs["ranges_done"])

    def finish(self, result: AgentEvaluation) -> None:
        """Write the artifact's datasets and drop the kept episodes (and their bookkeeping)."""
        del self.fh[RECORDS_GROUP]
        for key in ("rows_done", "ranges_done", "image_width", "image_height"):
            if key in self.fh.attrs:
                del self.fh.attrs[key]
        _write_evaluation(self.fh, result)
