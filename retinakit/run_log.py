"""Logs a user can watch while a run trains: TensorBoard event files (and, optionally, a
Weights & Biases run mirroring them).

``retinakit train-agent`` and ``retinakit train-vision`` write them by default beside their
output artifact (:func:`default_log_dir`: ``<out stem>_tb/``); ``tensorboard --logdir`` on a run
folder shows every stage's curves.

- Agents (:func:`agent_logger`): SB3's own logger with its TensorBoard output, so the keys are
  SB3's (``rollout/ep_rew_mean``, ``rollout/success_rate``, ``train/actor_loss``,
  ``train/critic_loss``, ``time/fps``, ``eval/mean_reward``, ``eval/success_rate``), at the
  environment step; one folder per seed (``seed_<s>/``). :class:`SuccessMonitor` gives SB3 the
  episode returns and successes (the target centred after the last step) it reads them from.
- Vision models (:class:`VisionRunLog`): ``train/loss`` (the mean over a few batches),
  ``train/epoch_loss``, ``val/mse``, ``val/px_error`` (mean |predicted - true (u, v)| in camera
  pixels), ``lr`` and ``time/images_per_s`` at every epoch, and every few epochs an image of a
  few validation cortical images with their true (green) and predicted (red) (u, v) drawn;
  the step is the count of training images seen.

A resumed run appends to the same folder and purges what was logged after its checkpoint
(SummaryWriter's ``purge_step``), so TensorBoard shows one curve.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.errors import ConfigError

#: The default log folder is the output's stem with this suffix, beside it.
LOG_DIR_SUFFIX = "_tb"
#: Agents: SB3's rollout/train/time scalars are written about this often (environment steps).
AGENT_LOG_EVERY_STEPS = 1000
#: Vision: about this many train/loss points per epoch.
LOSS_POINTS_PER_EPOCH = 20
#: Vision: the image summary every this many epochs (and after the first).
IMAGE_EVERY_EPOCHS = 5
#: Vision: validation images in the summary.
SUMMARY_IMAGES = 4
WANDB_EXTRA = "pip install 'retinakit[wandb]'"


def default_log_dir(out: str | os.PathLike) -> Path:
    """Where a stage writing ``out`` logs by default: ``<out dir>/<out stem>_tb``."""
    out = Path(out)
    return out.with_name(out.stem + LOG_DIR_SUFFIX)


def resolve_log_dir(out: str | os.PathLike, log_dir: str | os.PathLike | None,
                    enabled: bool = True) -> Path | None:
    """The log folder a command uses: None when ``enabled`` is False, ``log_dir`` when given,
    else :func:`default_log_dir`."""
    if not enabled:
        return None
    return Path(log_dir) if log_dir else default_log_dir(out)


def summary_writer(folder: str | os.PathLike, purge_step: int | None = None):
    """torch's ``SummaryWriter`` on ``folder``; ``purge_step``: a resumed run's first new step
    (TensorBoard drops what earlier files logged from there on). One-line error without the
    ``tensorboard`` package."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as err:  # a core dependency, but an install may lack it
        raise ConfigError(f"TensorBoard logs need the tensorboard package ({err}): "
                          "pip install tensorboard, or pass --no-tensorboard") from None
    Path(folder).mkdir(parents=True, exist_ok=True)
    _wait_past_earlier_event_files(Path(folder))
    return SummaryWriter(log_dir=str(folder), purge_step=purge_step)


def _wait_past_earlier_event_files(folder: Path) -> None:
    """TensorBoard reads a folder's event files in name order, and a name starts with the second
    the file was made (``events.out.tfevents.<s>.<host>.<pid>.<n>``): a resumed run's file made
    in the same second as an earlier one would be ordered by the pid and a counter compared as
    text (".10" before ".9"), its steps read before the earlier ones. Start in a later second."""
    made = [int(fields[3]) for p in folder.glob("events.out.tfevents.*")
            if len(fields := p.name.split(".")) > 3 and fields[3].isdigit()]
    if made:
        time.sleep(max(0.0, max(made) + 1 - time.time()))


def start_wandb(project: str | None, log_dir: Path | None, name: str,
                config: dict[str, Any]) -> Any:
    """A Weights & Biases run mirroring the TensorBoard files of ``log_dir`` (None without a
    ``project``). Call it before the SummaryWriter is made. Its mode follows ``WANDB_MODE``
    (``offline`` works without a network; ``wandb sync`` uploads later)."""
    if not project:
        return None
    if log_dir is None:
        raise ConfigError("--wandb mirrors the TensorBoard logs: drop --no-tensorboard")
    try:
        import wandb
    except ImportError:
        raise ConfigError(f"--wandb needs the wandb package: {WANDB_EXTRA}") from None
    log_dir.mkdir(parents=True, exist_ok=True)
    return wandb.init(project=project, name=name, dir=str(log_dir), config=config,
                      sync_tensorboard=True)


def finish_wandb(run: Any) -> None:
    """End a run of :func:`start_wandb` (None: nothing), and wandb's patch of TensorBoard's
    writers with it (the next run of the process, e.g. a multi-seed run's next seed, patches
    them again; wandb refuses a second patch)."""
    if run is not None:
        import wandb

        run.finish()
        wandb.tensorboard.unpatch()


# --------------------------------------------------------------------------------------------
# Agents
# --------------------------------------------------------------------------------------------


def agent_log_dir(log_dir: str | os.PathLike, seed: int) -> Path:
    """One seed's folder under a train-agent log folder."""
    return Path(log_dir) / f"seed_{seed}"


def agent_logger(folder: str | os.PathLike, purge_step: int | None = None):
    """SB3's ``Logger`` writing TensorBoard event files into ``folder`` (see
    :func:`summary_writer` for ``purge_step``); give it to the model with ``set_logger``."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat

    class _Output(TensorBoardOutputFormat):
        # SB3's own output, on a writer that can purge a resumed run's overlap
        def __init__(self) -> None:
            self.writer = summary_writer(folder, purge_step)
            self._is_closed = False

    return Logger(str(folder), [_Output()])


def agent_log_interval(episode_steps: int, eval_every: int) -> int:
    """``learn(log_interval=...)``, in episodes: SB3's scalars about every
    :data:`AGENT_LOG_EVERY_STEPS` steps, or every evaluation when they come more often."""
    every = min(AGENT_LOG_EVERY_STEPS, int(eval_every))
    return max(1, every // max(1, int(episode_steps)))


def log_agent_eval(logger: Any, step: int, mean_reward: float, success_rate: float) -> None:
    """One evaluation's ``eval/*`` scalars at environment step ``step`` (as SB3's
    EvalCallback records them), written now with whatever else is pending."""
    if logger is None:
        return
    logger.record("eval/mean_reward", float(mean_reward))
    logger.record("eval/success_rate", float(success_rate))
    logger.dump(int(step))


def success_monitor(venv: Any) -> Any:
    """``venv`` under a :class:`SuccessMonitor`."""
    from stable_baselines3.common.vec_env import VecMonitor

    class SuccessMonitor(VecMonitor):
        """SB3's VecMonitor (episode returns and lengths in ``info["episode"]``), which also
        sets ``info["is_success"]`` at an episode's end from ``info["centred"]``: what SB3
        averages into ``rollout/success_rate``."""

        def step_wait(self):
            obs, rewards, dones, infos = super().step_wait()
            for done, info in zip(dones, infos, strict=True):
                if done and "centred" in info:
                    info["is_success"] = bool(info["centred"])
            return obs, rewards, dones, infos

    return SuccessMonitor(venv)


# --------------------------------------------------------------------------------------------
# Vision models
# --------------------------------------------------------------------------------------------


class VisionRunLog:
    """train-vision's TensorBoard log (see the module docstring).

    ``n_train``: training images per epoch (the step is ``epoch * n_train + images``);
    ``image_size``: the camera image's (width, height), for pixel errors; ``positions``: the
    (3, Hc, Wc) camera (u, v) and coverage of each cortical pixel
    (:func:`retinakit.vision.positions.cortical_positions`), to draw (u, v) on cortical images
    (None: the summary prints them only); ``batches_per_epoch`` sets how often train/loss is
    written.
    """

    def __init__(self, folder: str | os.PathLike, *, n_train: int, batches_per_epoch: int,
                 image_size: tuple[int, int], positions: np.ndarray | None,
                 purge_step: int | None = None, image_every: int = IMAGE_EVERY_EPOCHS) -> None:
        self.folder = Path(folder)
        self.writer = summary_writer(self.folder, purge_step)
        self.n_train = int(n_train)
        self.loss_every = max(1, int(batches_per_epoch) // LOSS_POINTS_PER_EPOCH)
        self.half = np.array([image_size[0] / 2, image_size[1] / 2], dtype=np.float64)
        self.positions = positions
        self.image_every = max(1, int(image_every))
        self._losses: list[float] = []
        self._reset_validation()

    def _reset_validation(self) -> None:
        self._px_sum = 0.0
        self._count = 0
        self._kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def step(self, epoch: int, images: int) -> int:
        """The global step ``images`` training images into epoch ``epoch`` (0-based)."""
        return int(epoch) * self.n_train + int(images)

    def train_batch(self, epoch: int, images: int, batch: int, loss: float) -> None:
        """After training batch ``batch`` (1-based) of ``epoch``, ``images`` images into it."""
        self._losses.append(float(loss))
        if batch % self.loss_every == 0:
            self.writer.add_scalar("train/loss", float(np.mean(self._losses)),
                                   self.step(epoch, images))
            self._losses = []

    def validation_batch(self, cortical: np.ndarray, target: np.ndarray,
                         prediction: np.ndarray) -> None:
        """One validation batch: its pixel errors, and its first images for the summary."""
        target = np.asarray(target, dtype=np.float64)
        prediction = np.asarray(prediction, dtype=np.float64)
        self._px_sum += float(np.linalg.norm((prediction - target) * self.half, axis=1).sum())
        self._count += len(target)
        for i in range(min(len(target), SUMMARY_IMAGES - len(self._kept))):
            self._kept.append((np.array(cortical[i]), target[i], prediction[i]))

    def epoch(self, epoch: int, *, train_loss: float, val_mse: float, lr: float,
              images_per_s: float) -> None:
        """Epoch ``epoch``'s (0-based) scalars, after its validation, and the image summary
        when due."""
        step = self.step(epoch + 1, 0)
        self._losses = []
        for key, value in (("train/epoch_loss", train_loss), ("val/mse", val_mse), ("lr", lr),
                           ("time/images_per_s", images_per_s)):
            self.writer.add_scalar(key, float(value), step)
        if self._count:
            self.writer.add_scalar("val/px_error", self._px_sum / self._count, step)
        if self._kept and (epoch == 0 or (epoch + 1) % self.image_every == 0):
            self.writer.add_image("val/predictions", self.summary_image(), step,
                                  dataformats="HWC")
        self.writer.flush()
        self._reset_validation()

    def summary_image(self) -> np.ndarray:
        """The kept validation images side by side, each with its true (green) and predicted
        (red) (u, v) marked and written below it."""
        import cv2

        panels = []
        for cortical, truth, prediction in self._kept:
            scale = max(1, int(np.ceil(160 / max(cortical.shape[:2]))))
            img = cv2.resize(cortical, None, fx=scale, fy=scale,
                             interpolation=cv2.INTER_NEAREST)
            for uv, colour in ((truth, (0, 255, 0)), (prediction, (255, 0, 0))):
                at = self._cortical_pixel(uv)
                if at is not None:
                    centre = (int((at[1] + 0.5) * scale), int((at[0] + 0.5) * scale))
                    cv2.circle(img, centre, max(3, scale * 2), colour, 1, cv2.LINE_AA)
            text = np.full((30, img.shape[1], 3), 255, np.uint8)
            for row, (name, uv, colour) in enumerate((("true", truth, (0, 140, 0)),
                                                       ("pred", prediction, (200, 0, 0)))):
                cv2.putText(text, f"{name} {uv[0]:+.2f} {uv[1]:+.2f}", (2, 12 + 14 * row),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.38, colour, 1, cv2.LINE_AA)
            panels.append(np.concatenate([img, text], axis=0))
        height = max(p.shape[0] for p in panels)
        gap = np.full((height, 4, 3), 255, np.uint8)
        padded = [np.pad(p, ((0, height - p.shape[0]), (0, 0), (0, 0)), constant_values=255)
                  for p in panels]
        return np.concatenate([x for p in padded for x in (p, gap)][:-1], axis=1)

    def _cortical_pixel(self, uv: np.ndarray) -> tuple[int, int] | None:
        """(row, column) of the covered cortical pixel that looks nearest to camera (u, v)."""
        if self.positions is None or not np.all(np.isfinite(uv)):
            return None
        u, v, covered = self.positions
        distance = np.where(covered > 0, (u - uv[0]) ** 2 + (v - uv[1]) ** 2, np.inf)
        row, col = np.unravel_index(int(np.argmin(distance)), distance.shape)
        return int(row), int(col)

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.close()
