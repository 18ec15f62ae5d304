"""Videos of episodes, as ``evaluate --video`` and ``track --video`` write them, and the PNG
strips of the zoo's cards.

Each video frame shows, side by side: the camera image with the fixation (white cross), the
target's true position (red dot, the oracle) and where the locator put it (yellow ring); the
cortical image the retina makes of it; the back-projected image (what the retina keeps of the
camera image); and optionally one more panel (``track``'s error over time). Below them: the
episode, the step and its reward. The retina is the vision model's where the locator runs one
through a retina, else a display retina (:data:`DISPLAY_TESSELLATION` nodes built for the
displayed frame, :func:`display_retina`).

MP4 files are H.264 in yuv420p (libx264 through imageio-ffmpeg's ffmpeg; ``+faststart``), which
browsers play; frame sizes are made even (yuv420p needs them so).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from retinakit.errors import ConfigError

if TYPE_CHECKING:
    from retinakit.retina.retina import Retina

#: The camera panel's width in pixels (its height keeps the camera's aspect).
DISPLAY_WIDTH = 320
#: The display retina's tessellation (a shipped one) when the locator runs no retina.
DISPLAY_TESSELLATION = "8k"
#: The frame rate of an evaluation's video (its steps are moves, not time).
EPISODE_FPS = 2.0
#: H.264 quality for imageio-ffmpeg (0-10; 10 best).
QUALITY = 5
VIDEO_SUFFIXES = (".mp4",)
STRIP_SUFFIXES = (".png",)

_WHITE, _RED, _YELLOW, _GREY = (255, 255, 255), (230, 30, 30), (255, 220, 0), (90, 90, 90)
_FONT_SCALE = 0.4
_HEADER, _FOOTER, _GAP = 16, 18, 4


@dataclass
class VideoFrame:
    """One frame's contents: the camera image and what is marked on it."""

    image: np.ndarray
    """The camera image, uint8 (H, W, 3) RGB."""
    true_uv: np.ndarray | None = None
    """The target's (u, v) by the oracle (None: not marked)."""
    seen_uv: np.ndarray | None = None
    """Where the locator put it (None: not marked, e.g. the oracle itself)."""
    episode: int = 0
    step: int = 0
    """0 at the reset, then the step just taken."""
    steps: int = 0
    """Steps in the episode (0: unknown)."""
    reward: float | None = None
    """The reward of the step just taken (None at the reset)."""
    total: float | None = None
    """The episode's reward so far."""
    extra: np.ndarray | None = None
    """One more panel, uint8 (h, w, 3), shown at the camera panel's height."""
    extra_label: str = ""


@functools.lru_cache(maxsize=4)
def display_retina(width: int, height: int) -> Retina:
    """The retina shown when the locator runs none: the shipped :data:`DISPLAY_TESSELLATION`
    built for (width, height) images (about a third of a second; kept for the process)."""
    from retinakit.retina.retina import Retina

    return Retina.build(DISPLAY_TESSELLATION, image_size=(width, height))


def locator_retina(vision_model: Any) -> Retina | None:
    """The retina the vision model's locator sees through (the cortical images its network
    reads), or None for no model or a "downscale" one."""
    if vision_model is None or getattr(vision_model, "transform", "") != "retina":
        return None
    from retinakit.vision.api import network_retina

    return network_retina(vision_model)


def _text(img: np.ndarray, text: str, at: tuple[int, int], colour=(0, 0, 0)) -> None:
    import cv2

    cv2.putText(img, text, at, cv2.FONT_HERSHEY_SIMPLEX, _FONT_SCALE, colour, 1, cv2.LINE_AA)


def _resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    if image.shape[:2] == (height, width):
        return image
    shrink = width < image.shape[1]
    return cv2.resize(image, (width, height),
                      interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def mark_camera(image: np.ndarray, true_uv: np.ndarray | None, seen_uv: np.ndarray | None,
                fixation: tuple[float, float] | None = None) -> np.ndarray:
    """A copy of ``image`` with the fixation (white cross; default the image centre), the true
    target (red dot) and the locator's (yellow ring) marked."""
    import cv2

    img = np.ascontiguousarray(np.array(image, dtype=np.uint8, copy=True))
    h, w = img.shape[:2]
    s = max(4, min(h, w) // 25)
    fx, fy = fixation if fixation is not None else ((w - 1) / 2, (h - 1) / 2)
    fx, fy = int(round(fx)), int(round(fy))
    cv2.line(img, (fx - s, fy), (fx + s, fy), _WHITE, 1, cv2.LINE_AA)
    cv2.line(img, (fx, fy - s), (fx, fy + s), _WHITE, 1, cv2.LINE_AA)

    def pixel(uv: np.ndarray) -> tuple[int, int]:
        return int((uv[0] + 1) * w / 2), int((uv[1] + 1) * h / 2)

    if true_uv is not None and np.all(np.isfinite(true_uv)):
        cv2.circle(img, pixel(true_uv), max(2, s // 2), _RED, -1, cv2.LINE_AA)
    if seen_uv is not None and np.all(np.isfinite(seen_uv)):
        cv2.circle(img, pixel(seen_uv), s, _YELLOW, 1, cv2.LINE_AA)
    return img


class FrameComposer:
    """Turns :class:`VideoFrame` s into the panels side by side (the module docstring).

    ``retina``: the one to show (None: :func:`display_retina` of the displayed frame); a camera
    image of another size is resized to the retina's image size first."""

    def __init__(self, retina: Retina | None = None, display_width: int = DISPLAY_WIDTH,
                 retina_label: str = "") -> None:
        self.retina = retina
        self.display_width = int(display_width)
        self.retina_label = retina_label or ("the locator's retina" if retina is not None
                                             else f"{DISPLAY_TESSELLATION} display retina")

    def panels(self, frame: VideoFrame) -> tuple[list[np.ndarray], list[str]]:
        """The frame's panels (uint8, one height) and their labels."""
        image = np.asarray(frame.image, dtype=np.uint8)
        h, w = image.shape[:2]
        dw = min(self.display_width, w)
        dh = max(2, int(round(h * dw / w)))
        shown = _resize(image, dw, dh)
        retina = self.retina if self.retina is not None else display_retina(dw, dh)
        rw, rh = retina.image_size
        seen_by_retina = _resize(image, rw, rh)
        samples = retina.sample(seen_by_retina)
        back = np.clip(np.asarray(retina.backproject(samples)), 0, 255).astype(np.uint8)
        cortical = np.asarray(retina.cortical(samples, dtype=np.uint8))
        fx, fy = retina.fixation
        camera = mark_camera(shown, frame.true_uv, frame.seen_uv,
                             (fx * dw / rw, fy * dh / rh))
        cw = max(2, int(round(cortical.shape[1] * dh / cortical.shape[0])))
        panels = [camera, _resize(cortical, cw, dh), _resize(back, dw, dh)]
        labels = ["camera: + fixation, red target, ring located",
                  f"cortical image ({self.retina_label})", "back-projected"]
        if frame.extra is not None:
            extra = np.asarray(frame.extra, dtype=np.uint8)
            ew = max(2, int(round(extra.shape[1] * dh / extra.shape[0])))
            panels.append(_resize(extra, ew, dh))
            labels.append(frame.extra_label)
        return panels, labels

    def compose(self, frame: VideoFrame) -> np.ndarray:
        """One video frame, uint8 (H, W, 3) with H and W even."""
        panels, labels = self.panels(frame)
        dh = panels[0].shape[0]
        width = sum(p.shape[1] for p in panels) + _GAP * (len(panels) + 1)
        height = _HEADER + dh + _FOOTER
        out = np.full((height + height % 2, width + width % 2, 3), 255, np.uint8)
        x = _GAP
        for panel, label in zip(panels, labels, strict=True):
            out[_HEADER : _HEADER + dh, x : x + panel.shape[1]] = panel
            _text(out, _fit(label, panel.shape[1]), (x, _HEADER - 4), _GREY)
            x += panel.shape[1] + _GAP
        _text(out, _caption(frame), (_GAP, _HEADER + dh + 13))
        return out


def _fit(label: str, width: int) -> str:
    """``label`` cut to about what fits ``width`` pixels at the font used."""
    most = max(4, width // 7)
    return label if len(label) <= most else label[: most - 1] + "."


def _caption(frame: VideoFrame) -> str:
    of = f"/{frame.steps}" if frame.steps else ""
    parts = [f"episode {frame.episode + 1}", f"step {frame.step}{of}"]
    if frame.reward is not None:
        parts.append(f"reward {frame.reward:+.3f}")
    if frame.total is not None:
        parts.append(f"episode reward {frame.total:+.3f}")
    if frame.true_uv is not None and np.all(np.isfinite(frame.true_uv)):
        parts.append(f"target (u, v) {frame.true_uv[0]:+.2f} {frame.true_uv[1]:+.2f}")
    return "   ".join(parts)


def check_video_path(path: str | os.PathLike | None, option: str = "--video",
                     strip: bool = True) -> None:
    """One-line ConfigError unless ``path`` is None, a .mp4 or (with ``strip``) a .png."""
    if path is None:
        return
    allowed = VIDEO_SUFFIXES + (STRIP_SUFFIXES if strip else ())
    if Path(path).suffix.lower() not in allowed:
        raise ConfigError(f"{option}: expected a {' or '.join(allowed)} path, found {str(path)!r}")


class VideoWriter:
    """An H.264 (yuv420p) MP4 written frame by frame; a context manager. Every frame must have
    the first one's size."""

    def __init__(self, path: str | os.PathLike, fps: float, *, quality: float | None = QUALITY,
                 encoder_params: tuple[str, ...] = ()) -> None:
        """``quality``: imageio-ffmpeg's 0-10 scale, or None to leave the rate to
        ``encoder_params`` (extra ffmpeg output options, e.g. ``("-crf", "10", "-g", "2")``)."""
        self.path = Path(path)
        self.fps = float(fps)
        self.quality = quality
        self.encoder_params = tuple(encoder_params)
        self._writer: Any = None
        self._size: tuple[int, int] | None = None
        self.frames = 0

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add(self, frame: np.ndarray) -> None:
        """Append one uint8 (H, W, 3) RGB frame (H and W even)."""
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        h, w = frame.shape[:2]
        if self._writer is None:
            try:
                import imageio_ffmpeg
            except ImportError:
                raise ConfigError("videos need the imageio-ffmpeg package: "
                                  "pip install imageio-ffmpeg") from None
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._size = (w, h)
            self._writer = imageio_ffmpeg.write_frames(
                str(self.path), (w, h), fps=self.fps, codec="libx264", pix_fmt_out="yuv420p",
                quality=self.quality, macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-movflags", "+faststart", *self.encoder_params])
            self._writer.send(None)
        if (w, h) != self._size:
            raise ValueError(f"video frames must all be {self._size}, found {(w, h)}")
        self._writer.send(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def write_video(frames: list[VideoFrame], path: str | os.PathLike, *, fps: float = EPISODE_FPS,
                retina: Retina | None = None, retina_label: str = "") -> Path:
    """The frames as an H.264 MP4 (``.mp4``) or a PNG strip (``.png``, :func:`write_strip`)."""
    path = Path(path)
    check_video_path(path)
    if not frames:
        raise ValueError("no frames to write")
    if path.suffix.lower() in STRIP_SUFFIXES:
        return write_strip(frames, path, retina=retina, retina_label=retina_label)
    composer = FrameComposer(retina, retina_label=retina_label)
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.add(composer.compose(frame))
    return path


def write_strip(frames: list[VideoFrame], path: str | os.PathLike, *,
                retina: Retina | None = None, retina_label: str = "",
                display_width: int = 200) -> Path:
    """A PNG of the frames in columns (one per step), each column the camera image with its
    marks above the cortical and the back-projected image, captioned with step and reward
    (:func:`save_palette_png`)."""
    composer = FrameComposer(retina, display_width=display_width, retina_label=retina_label)
    columns = []
    for frame in frames:
        camera, cortical, back = composer.panels(frame)[0][:3]
        width = camera.shape[1]
        ch = max(2, int(round(cortical.shape[0] * width / cortical.shape[1])))
        caption = np.full((_FOOTER, width, 3), 255, np.uint8)
        reward = f" {frame.reward:+.3f}" if frame.reward is not None else " (reset)"
        _text(caption, f"step {frame.step}{reward}", (2, 13))
        gap = np.full((_GAP, width, 3), 255, np.uint8)
        columns.append(np.concatenate([caption, camera, gap, _resize(cortical, width, ch), gap,
                                       back], axis=0))
    gap = np.full((columns[0].shape[0], _GAP, 3), 255, np.uint8)
    strip = np.concatenate([x for c in columns for x in (c, gap)][:-1], axis=1)
    return save_palette_png(strip, path)


def save_palette_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """``image`` (uint8 RGB) as a 256-colour PNG: about an eighth of the RGB file for these
    pictures (the zoo's cards carry them), the marks' colours kept (octree quantisation)."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).quantize(
        colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
    ).save(path, optimize=True)
    return path


def read_video(path: str | os.PathLike) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Decode an MP4 back: its frames (uint8 (H, W, 3)) and ffmpeg's description of it
    (``size``, ``fps``, ``codec``)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = reader.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return frames, meta
