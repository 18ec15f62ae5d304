"""Track a moving object in closed loop: a dynamics agent follows a target that moves between
control steps (``HandEyeConfig.object_motion``), and every stage of the loop is timed.

One control step: the policy maps the state [u, v, x, y] to an action (``policy``); the world
advances by ``dt``, the target moving ``speed * dt`` along its path; the arm moves (clamp and
iterated IK: ``ik``, with the target's move); the camera renders (``render``); the locator gives
the new (u, v) (``retina`` + ``network`` for the vision locator; the oracle's and the threshold
locator's own work is counted as ``network``). The loop runs as fast as it can, or holds
``rate`` Hz by sleeping. The tracking error after each step is the target's distance from the
view centre, by the oracle: |(u, v)| in camera pixels, and the horizontal distance from the end
effector (the camera looks straight down) to the target's centre in metres. The first
``acquire_steps`` steps, where the agent first centres from its random start (what
``evaluate`` measures), are left out of the tracking metrics (``*_all`` metrics keep them).

The ``evaluation`` artifact (schema 1, ``subject`` "tracking")::

    /time          float64 (E, T)     seconds since the episode's reset at each new state
    /object_uv     float32 (E, T, 2)  oracle (u, v) of the target after each step
    /seen_uv       float32 (E, T, 2)  (u, v) the locator gave the agent after each step
    /action        float32 (E, T, 2)  the action of each step
    /error_px      float32 (E, T)     |oracle (u, v)| in camera pixels
    /error_m       float32 (E, T)     view centre to target centre, metres (horizontal)
    /object_xyz    float32 (E, T, 3)  the target's centre after each step
    /ee_xy         float32 (E, T, 2)  the end effector (view centre) after each step
    /stage_ms      float32 (E, T, S)  each stage's latency, ms (attrs["stages"] names them)
    /start_uv      float32 (E, 2)     oracle (u, v) at the reset
    root attrs: subject ("tracking"), metrics (JSON), locator, motion, stages (JSON)
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.agent.artifact import load
from retinakit.agent.evaluate import DEFAULT_EVAL_SEED
from retinakit.agent.states import LOCATORS, load_vision_model, make_state_env
from retinakit.artifacts import ArtifactWriter, OnExisting, parent_record
from retinakit.config import require
from retinakit.integrity import require_finite
from retinakit.sim.motion import MOTIONS
from retinakit.video import VideoFrame, check_video_path, locator_retina, write_video

STAGES = ("render", "retina", "network", "policy", "ik")
#: |u| and |v| below this: the target is inside the fovea.
FOVEA = 0.1
#: The paper's robot: about one CNN pass per second.
PAPER_RATE_HZ = 1.0
#: Default control period when the loop runs as fast as it can: the 25 Hz target's 40 ms.
DEFAULT_DT = 0.04


@dataclass
class TrackConfig:
    """Options of :func:`track`."""

    #: The ``agent`` artifact (a dynamics agent).
    agent: str
    #: What gives (u, v): "oracle", "threshold" or "vision"; None: the one it was trained with.
    locator: str | None = None
    #: A ``vision_model`` artifact for ``locator="vision"``.
    vision: str | None = None
    #: How the target moves: static, linear, circle or random-walk (``retinakit.sim.motion``).
    motion: str = "circle"
    #: The target's speed, m/s.
    speed: float = 0.05
    #: Control steps per episode, and episodes (episode i uses seed + i).
    steps: int = 200
    episodes: int = 1
    #: The target (an object spec, as ``evaluate --object``).
    object: str = "cube"
    #: Hold the loop at this many steps per second (None: as fast as it can).
    rate: float | None = None
    #: The control period: world time between two steps, seconds; None: 1 / rate, or 0.04 s
    #: (the 25 Hz target) when the loop runs as fast as it can.
    dt: float | None = None
    #: Radius of the circle path, metres.
    radius: float = 0.05
    seed: int = DEFAULT_EVAL_SEED
    #: Camera image size; None: the vision model's, else the agent's training size.
    width: int | None = None
    height: int | None = None
    #: Numerics of the vision model ("fp32" or "bf16"); "": those it was trained in.
    precision: str = ""
    #: CPU threads for torch (the loop is one image at a time).
    threads: int = 1
    #: Steps left out of the tracking metrics: the first centring from the random start.
    acquire_steps: int = 5
    #: A video (.mp4, H.264) of the first episodes (:mod:`retinakit.video`): camera view with
    #: marks, cortical and back-projected images, and the error over time.
    video: str | None = None
    #: How many episodes the video shows.
    video_episodes: int = 1
    #: "auto", "egl" or "tiny".
    renderer: str = "auto"
    #: ``locator="vision"``: fixations per frame and their spacing (``retinakit.vision.fixations``).
    fixations: int = 1
    saccade: float = 0.05
    #: ``locator="vision"``: the stereo view's table disparity (``retinakit.vision.stereo``).
    stereo: float = 0.0

    def validate(self) -> None:
        require(self.motion in MOTIONS,
                f"--motion: expected one of {', '.join(MOTIONS)}, found {self.motion!r}")
        require(np.isfinite(self.speed) and self.speed >= 0,
                f"--speed: expected a speed >= 0 m/s, found {self.speed}")
        require(self.locator is None or self.locator in LOCATORS,
                f"--locator: expected one of {', '.join(LOCATORS)}, found {self.locator!r}")
        require(self.steps >= 1, f"--steps: expected >= 1, found {self.steps}")
        require(self.episodes >= 1, f"--episodes: expected >= 1, found {self.episodes}")
        require(self.rate is None or self.rate > 0,
                f"--rate: expected a rate > 0 Hz, found {self.rate}")
        require(self.dt is None or self.dt > 0, f"--dt: expected > 0 s, found {self.dt}")
        require(self.radius > 0, f"--radius: expected > 0 m, found {self.radius}")
        require(self.threads >= 1, f"--threads: expected >= 1, found {self.threads}")
        require(0 <= self.acquire_steps < self.steps,
                f"--acquire-steps: expected 0 to steps - 1 ({self.steps - 1}), "
                f"found {self.acquire_steps}")
        check_video_path(self.video, strip=False)
        require(self.video_episodes >= 1,
                f"--video-episodes: expected >= 1, found {self.video_episodes}")
        from retinakit.vision.fixations import check_locator_fixations

        check_locator_fixations(self.locator, self.fixations, self.saccade, self.stereo)

    @property
    def control_period(self) -> float:
        """``dt``, or 1 / ``rate``, or :data:`DEFAULT_DT`."""
        if self.dt is not None:
            return float(self.dt)
        return 1.0 / float(self.rate) if self.rate else DEFAULT_DT


@dataclass
class TrackResult:
    """Traces (episodes x steps) and the summary metrics."""

    traces: dict[str, np.ndarray]
    metrics: dict[str, Any]
    video: Path | None = None
    #: The video's frames (the first ``video_episodes`` episodes), when one was asked for.
    frames: list[VideoFrame] = field(default_factory=list, repr=False)


def _stats(values: np.ndarray) -> dict[str, float]:
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    return {"mean": float(values.mean()), "p95": float(np.percentile(values, 95))}


def summarise_tracking(traces: dict[str, np.ndarray], image_size: tuple[int, int],
                       acquire_steps: int) -> dict[str, Any]:
    """Tracking error (mean, p95; px and cm) after the first ``acquire_steps`` steps and over
    all steps, the fraction inside the fovea, the loop rate and each stage's latency."""
    err_px, err_m = traces["error_px"], traces["error_m"]
    uv = traces["object_uv"]
    inside = np.all(np.abs(uv) < FOVEA, axis=-1)
    later = slice(acquire_steps, None)
    seen_err = np.linalg.norm((traces["seen_uv"] - np.clip(uv, -1, 1))
                              * np.array([image_size[0] / 2, image_size[1] / 2]), axis=-1)
    stage_ms = traces["stage_ms"]
    step_ms = stage_ms.sum(axis=-1)
    periods = np.diff(np.concatenate([np.zeros((len(traces["time"]), 1)), traces["time"]],
                                     axis=1), axis=1)
    px, cm = _stats(err_px[:, later]), _stats(err_m[:, later] * 100)
    px_all, cm_all = _stats(err_px), _stats(err_m * 100)
    return {
        "episodes": int(err_px.shape[0]),
        "steps": int(err_px.shape[1]),
        "acquire_steps": int(acquire_steps),
        "image_width": int(image_size[0]),
        "image_height": int(image_size[1]),
        "error_px_mean": px["mean"], "error_px_p95": px["p95"],
        "error_cm_mean": cm["mean"], "error_cm_p95": cm["p95"],
        "error_px_mean_all": px_all["mean"], "error_px_p95_all": px_all["p95"],
        "error_cm_mean_all": cm_all["mean"], "error_cm_p95_all": cm_all["p95"],
        "in_fovea": float(inside[:, later].mean()),
        "in_fovea_all": float(inside.mean()),
        "locator_error_px_mean": float(seen_err[:, later].mean()),
        # the loop's own rate: 1 / the mean time from one state to the next (sleeps of --rate
        # included), and its compute alone (the stages, with the environment's bookkeeping)
        "loop_rate_hz": float(1.0 / periods.mean()),
        "compute_rate_hz": float(1000.0 / step_ms.mean()),
        "paper_rate_hz": PAPER_RATE_HZ,
        "latency_ms": {
            **{s: _stats(stage_ms[..., i]) for i, s in enumerate(STAGES)},
            "total": _stats(step_ms),
        },
    }


def _camera_size(cfg: TrackConfig, agent: Any, vision_model: Any) -> tuple[int | None, ...]:
    from retinakit.agent.states import vision_image_size

    size = vision_image_size(vision_model) if vision_model is not None else None
    width = cfg.width or (size[0] if size else None) or int(agent.attrs.get("image_width") or 0)
    height = cfg.height or (size[1] if size else None) or int(agent.attrs.get("image_height") or 0)
    return width or None, height or None


def track(cfg: TrackConfig, *, vision_model: Any = None, show_progress: bool = True,
          agent: Any = None) -> TrackResult:
    """Run the closed loop (see the module docstring); ``vision_model`` / ``agent`` may be
    given loaded (``retinakit bench loop`` passes untrained ones of other sizes)."""
    import torch

    from retinakit.progress import progress_bar

    cfg.validate()
    torch.set_num_threads(int(cfg.threads))
    agent = agent if agent is not None else load(cfg.agent)
    require(agent.state == "dynamics",
            f"{cfg.agent}: track runs a dynamics agent ([u, v, x, y] states); this one reads "
            f"{agent.state}")
    locator = cfg.locator or agent.locator or "oracle"
    require(locator != "vision" or cfg.vision is not None or vision_model is not None,
            "--locator vision needs a vision model: pass --vision vision.h5")
    if locator == "vision" and vision_model is None:
        vision_model = load_vision_model(cfg.vision, cfg.precision or None)
    elif vision_model is not None and cfg.precision:
        vision_model.precision = cfg.precision
    require(locator == "vision" or cfg.vision is None,
            "--vision: only used with --locator vision")
    width, height = _camera_size(cfg, agent, vision_model if locator == "vision" else None)
    dt = cfg.control_period
    from retinakit.vision.fixations import locator_options

    env = make_state_env(
        "dynamics", locator, vision_model if locator == "vision" else None, width=width,
        height=height, episode_steps=cfg.steps, obj=cfg.object,
        extra={"object_motion": cfg.motion, "object_speed": float(cfg.speed), "dt": dt,
               "motion_radius": float(cfg.radius), "renderer": cfg.renderer},
        locator_options=locator_options(locator, cfg.fixations, cfg.saccade, cfg.stereo),
    )
    base = env.unwrapped
    size = (base.config.width, base.config.height)
    half = np.array([size[0] / 2, size[1] / 2])
    E, T = cfg.episodes, cfg.steps
    tr = {
        "time": np.zeros((E, T)), "object_uv": np.zeros((E, T, 2), np.float32),
        "seen_uv": np.zeros((E, T, 2), np.float32), "action": np.zeros((E, T, 2), np.float32),
        "error_px": np.zeros((E, T), np.float32), "error_m": np.zeros((E, T), np.float32),
        "object_xyz": np.zeros((E, T, 3), np.float32), "ee_xy": np.zeros((E, T, 2), np.float32),
        "stage_ms": np.zeros((E, T, len(STAGES)), np.float32),
        "start_uv": np.zeros((E, 2), np.float32),
    }
    frames: list[VideoFrame] = []
    want_video = cfg.video is not None
    try:
        with progress_bar(E * T, "track", unit="steps", disable=not show_progress) as bar:
            for e in range(E):
                obs, info = env.reset(seed=cfg.seed + e)
                tr["start_uv"][e] = info["oracle_uv"]
                filmed = want_video and e < cfg.video_episodes
                total = 0.0
                if filmed:
                    frames.append(VideoFrame(_frame(base), tr["start_uv"][e].copy(), None, e, 0,
                                             T))
                start = time.perf_counter()
                for k in range(T):
                    t0 = time.perf_counter()
                    action = np.asarray(agent.act(obs), dtype=np.float32).reshape(2)
                    t1 = time.perf_counter()
                    obs, reward, _, _, info = env.step(action)
                    timings = base.timings
                    split = getattr(base.locator, "timings", None) if locator == "vision" else None
                    retina_s = split["retina"] if split else 0.0
                    network_s = split["network"] if split else timings.get("locate", 0.0)
                    # a stereo locator's second view is a render too
                    render_s = timings.get("render", 0.0) + (split or {}).get("stereo", 0.0)
                    tr["stage_ms"][e, k] = np.array(
                        [render_s, retina_s, network_s, t1 - t0,
                         timings.get("ik", 0.0) + timings.get("object", 0.0)]) * 1000
                    uv = np.asarray(info["oracle_uv"], dtype=np.float64)
                    tr["object_uv"][e, k] = uv
                    tr["seen_uv"][e, k] = obs[:2]
                    tr["action"][e, k] = action
                    tr["error_px"][e, k] = np.linalg.norm(uv * half)
                    tr["error_m"][e, k] = np.linalg.norm(info["ee_xy"] - info["object_xyz"][:2])
                    tr["object_xyz"][e, k] = info["object_xyz"]
                    tr["ee_xy"][e, k] = info["ee_xy"]
                    if filmed:
                        t2 = time.perf_counter()
                        total += float(reward)
                        frames.append(VideoFrame(_frame(base), tr["object_uv"][e, k].copy(),
                                                 tr["seen_uv"][e, k].copy(), e, k + 1, T,
                                                 float(reward), total))
                        start += time.perf_counter() - t2  # the video is not the loop's work
                    if cfg.rate:
                        wait = start + (k + 1) / cfg.rate - time.perf_counter()
                        if wait > 0:
                            time.sleep(wait)
                    tr["time"][e, k] = time.perf_counter() - start
                    bar.advance(1)
                    if k % 20 == 19:
                        done = tr["error_px"][e, : k + 1]
                        bar.status(f"error {done.mean():.1f} px, "
                                   f"{(k + 1) / tr['time'][e, k]:.1f} Hz")
    finally:
        env.close()
    # a NaN tracking error is no result: refused before anything is printed or written
    require_finite(tr["error_px"], f"{cfg.agent}: its tracking error")
    metrics = summarise_tracking(tr, size, cfg.acquire_steps)
    speed = 0.0 if cfg.motion == "static" else float(cfg.speed)
    metrics.update(locator=locator, motion=cfg.motion, speed_m_s=speed, dt_s=dt,
                   rate_hz=float(cfg.rate or 0.0), object=cfg.object,
                   renderer=base.renderer, threads=int(cfg.threads),
                   precision=(vision_model.precision if locator == "vision" else ""),
                   step_m=speed * dt)
    result = TrackResult(tr, metrics, frames=frames)
    if want_video and frames:
        result.video = write_tracking_video(
            frames, tr, Path(cfg.video), dt,
            locator_retina(vision_model) if locator == "vision" else None)
    return result


def _frame(base: Any) -> np.ndarray:
    """The camera view now (the observation's image when it rendered one), at most 480 wide
    (kept for the video; the copy is not part of any timed stage)."""
    import cv2

    image = base.last_image if base.last_image is not None else base.render_camera()
    h, w = image.shape[:2]
    if w > 480:
        image = cv2.resize(image, (480, round(h * 480 / w)), interpolation=cv2.INTER_AREA)
    return np.array(image, copy=True)


def _error_plot(error: np.ndarray, upto: int, height: int, width: int, dt: float) -> np.ndarray:
    """A white panel with the error (px) against time up to step ``upto``."""
    import cv2

    panel = np.full((height, width, 3), 255, np.uint8)
    left, right, top, bottom = 34, width - 8, 16, height - 18
    top_px = max(10.0, float(np.percentile(error, 99)) * 1.1)
    cv2.rectangle(panel, (left, top), (right, bottom), (160, 160, 160), 1)
    for value in (0.0, top_px / 2, top_px):
        y = int(bottom - value / top_px * (bottom - top))
        cv2.putText(panel, f"{value:.0f}", (2, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(panel, "error (px)", (left + 4, top - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(panel, f"t = {upto * dt:.2f} s", (left + 4, height - 4),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    n = len(error)
    if upto > 0:
        xs = left + np.arange(upto) / max(n - 1, 1) * (right - left)
        ys = bottom - np.clip(error[:upto] / top_px, 0, 1) * (bottom - top)
        points = np.stack([xs, ys], axis=1).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(panel, [points], False, (200, 0, 0), 1, cv2.LINE_AA)
    return panel


def write_tracking_video(frames: list[VideoFrame], tr: dict[str, np.ndarray], path: Path,
                         dt: float, retina: Any = None) -> Path:
    """The H.264 MP4 of :mod:`retinakit.video` at 1/dt frames per second (at most 60): each
    frame's camera view, cortical and back-projected images (``retina``: the locator's, None:
    the display retina), beside the error over time of its episode."""
    height = 200
    for frame in frames:
        error = tr["error_px"][frame.episode]
        frame.extra = _error_plot(error, frame.step, height, 240, dt)
        frame.extra_label = "tracking error"
    fps = max(1.0, min(60.0, 1.0 / dt))
    return write_video(frames, path, fps=fps, retina=retina)


def write_tracking(cfg: TrackConfig, result: TrackResult, out: str | Path,
                   on_existing: OnExisting | str = OnExisting.REFUSE) -> Path:
    """Write the ``evaluation`` artifact of a tracking run (layout in the module docstring);
    an existing ``out`` is refused unless ``on_existing`` is ``force``."""
    parents = [parent_record(cfg.agent)]
    if cfg.vision is not None:
        parents.append(parent_record(cfg.vision))
    with ArtifactWriter(out, "evaluation", config=cfg, seed=cfg.seed, parents=parents,
                        on_existing=on_existing) as writer:
        fh = writer.file
        fh.attrs["subject"] = "tracking"
        fh.attrs["metrics"] = json.dumps(result.metrics, sort_keys=True)
        fh.attrs["locator"] = str(result.metrics["locator"])
        fh.attrs["motion"] = str(result.metrics["motion"])
        fh.attrs["stages"] = json.dumps(list(STAGES))
        for name, data in result.traces.items():
            fh.create_dataset(name, data=data, compression="gzip", compression_opts=4)
    return Path(out)
