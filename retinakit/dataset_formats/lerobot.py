"""A LeRobot dataset folder (format v3.0) from an images or cortical artifact.

Written to LeRobot's documented layout with pyarrow and retinakit's H.264 writer
(:class:`retinakit.video.VideoWriter`, imageio-ffmpeg) (LeRobot itself needs
another torch and Python than retinakit's; ``make lerobot-check`` loads the result with
LeRobot's ``LeRobotDataset`` in an environment of its own)::

    meta/info.json                      codebase_version v3.0, fps, features, paths
    meta/stats.json                     min / max / mean / std / count per feature
    meta/tasks.parquet                  the task string (index) -> task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: its frames and video span
    data/chunk-000/file-000.parquet     one row per frame
    videos/<camera>/chunk-000/file-000.mp4     every episode's frames, H.264 yuv420p

Features: ``observation.images.<camera>`` (``wrist`` for camera images, ``cortical`` for a
cortical artifact's), ``observation.state`` (the end effector's (x, y)),
``observation.target_uv`` (the label: the target's (u, v) in the image), ``action`` (the move
made after the frame; zeros after an episode's last frame, where none was made),
``next.reward`` (the reward of the frame the action led to; after the last frame, that
frame's own), ``next.done``. ``info.json``
also holds ``retinakit``: the source artifact's id, config, camera and retina settings.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from retinakit.dataset_formats.source import Source
from retinakit.errors import ConfigError

CODEBASE_VERSION = "v3.0"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE + ".parquet"
#: LeRobot's defaults for the chunking keys of info.json (one chunk, one file here).
CHUNKS_SIZE, DATA_FILES_MB, VIDEO_FILES_MB = 1000, 100, 200
#: x264's constant-rate factor: 0 is lossless in luma but yuv420p halves the colour resolution
#: whatever the rate, so the frames come back within a few grey levels, not exactly.
DEFAULT_CRF = 10


def camera_key(source: Source) -> str:
    """The image feature's name: ``observation.images.wrist`` or ``.cortical``."""
    return "observation.images." + ("wrist" if source.transform == "camera" else "cortical")


def _features(source: Source, fps: int, crf: int) -> dict[str, dict[str, Any]]:
    h, w, c = source.frame_shape
    return {
        camera_key(source): {
            "dtype": "video", "shape": [h, w, c], "names": ["height", "width", "channels"],
            "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                     "video.pix_fmt": "yuv420p", "video.is_depth_map": False,
                     "video.fps": fps, "video.channels": c, "video.crf": crf,
                     "has_audio": False}},
        "observation.state": {"dtype": "float32", "shape": [2], "names": ["ee_x", "ee_y"]},
        "observation.target_uv": {"dtype": "float32", "shape": [2], "names": ["u", "v"]},
        "action": {"dtype": "float32", "shape": [2], "names": ["dx", "dy"]},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def frame_table(source: Source, fps: int) -> dict[str, np.ndarray]:
    """Every frame's columns (the episodes renumbered 0..E-1 in source order): the action made
    after frame t is the one recorded with frame t + 1, so ``next.reward`` is t + 1's reward."""
    lab = source.labels
    n = len(lab["episode"])
    action = np.zeros((n, 2), dtype=np.float32)
    reward = np.zeros(n, dtype=np.float32)
    done = np.zeros(n, dtype=bool)
    episode_index = np.empty(n, dtype=np.int64)
    frame_index = np.empty(n, dtype=np.int64)
    for i, ep in enumerate(source.episodes):
        a, b = ep.start, ep.stop
        action[a:b - 1] = lab["action"][a + 1:b]
        reward[a:b - 1] = lab["reward"][a + 1:b]
        reward[b - 1] = lab["reward"][b - 1]  # no next frame: the last frame's own reward
        done[b - 1] = True
        episode_index[a:b] = i
        frame_index[a:b] = np.arange(b - a)
    return {"observation.state": lab["ee_xy"].astype(np.float32),
            "observation.target_uv": lab["target_uv"].astype(np.float32),
            "action": action, "next.reward": reward, "next.done": done,
            "timestamp": (frame_index / fps).astype(np.float32),
            "frame_index": frame_index, "episode_index": episode_index,
            "index": np.arange(n, dtype=np.int64), "task_index": np.zeros(n, dtype=np.int64)}


def _stats(values: np.ndarray) -> dict[str, list]:
    v = values.reshape(len(values), -1).astype(np.float64)
    return {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(), "count": [len(values)]}


def _image_stats(source: Source) -> dict[str, list]:
    """Per-channel stats of the frames in [0, 1], shaped (C, 1, 1) as LeRobot keeps them."""
    c = source.frame_shape[2]
    total = np.zeros(c)
    total_sq = np.zeros(c)
    low, high = np.full(c, np.inf), np.full(c, -np.inf)
    pixels = 0
    for frame in source.iter_frames():
        f = frame.reshape(-1, c).astype(np.float64) / 255.0
        total += f.sum(0)
        total_sq += (f * f).sum(0)
        low, high = np.minimum(low, f.min(0)), np.maximum(high, f.max(0))
        pixels += f.shape[0]
    mean = total / pixels
    std = np.sqrt(np.maximum(total_sq / pixels - mean * mean, 0.0))

    def shaped(x):
        return [[[float(v)]] for v in x]

    return {"min": shaped(low), "max": shaped(high), "mean": shaped(mean), "std": shaped(std),
            "count": [len(source.labels["episode"])]}


def _write_video(source: Source, path: Path, fps: int, crf: int) -> None:
    from retinakit.video import VideoWriter

    h, w, _ = source.frame_shape
    if h % 2 or w % 2:
        raise ConfigError(f"{source.path}: frames are {w}x{h}; H.264 in yuv420p needs an even "
                          "width and height (collect or convert at an even size)")
    # -g 2: a keyframe every other frame, as LeRobot encodes, so a reader seeks to any frame
    with VideoWriter(path, fps, quality=None,
                     encoder_params=("-crf", str(crf), "-g", "2", "-preset", "medium")) as video:
        for frame in source.iter_frames():
            video.add(frame)


def _arrow_column(values: np.ndarray, feature: dict[str, Any]):
    import pyarrow as pa

    dtype = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_()}[feature["dtype"]]
    if feature["shape"] == [1]:
        return pa.array(values.reshape(-1), type=dtype)
    width = feature["shape"][0]
    flat = pa.array(values.reshape(-1), type=dtype)
    return pa.FixedSizeListArray.from_arrays(flat, width)


def write_lerobot(source: Source, out: Path, repo_id: str, task: str, fps: int,
                  crf: int = DEFAULT_CRF, robot_type: str = "retinakit-pybullet-arm") -> Path:
    """Write ``source`` as a LeRobot v3.0 dataset folder ``out``; returns ``out``."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    features = _features(source, fps, crf)
    key = camera_key(source)
    columns = frame_table(source, fps)
    n = len(columns["index"])
    where = {"chunk_index": 0, "file_index": 0}

    _write_video(source, out / VIDEO_PATH.format(video_key=key, **where), fps, crf)

    data = pa.table({name: _arrow_column(columns[name], features[name])
                     for name in features if features[name]["dtype"] != "video"})
    data_path = out / DATA_PATH.format(**where)
    data_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(data, data_path, compression="snappy")

    episodes = source.episodes
    ep_rows = {
        "episode_index": pa.array(range(len(episodes)), type=pa.int64()),
        "tasks": pa.array([[task]] * len(episodes), type=pa.list_(pa.string())),
        "length": pa.array([e.length for e in episodes], type=pa.int64()),
        "data/chunk_index": pa.array([0] * len(episodes), type=pa.int64()),
        "data/file_index": pa.array([0] * len(episodes), type=pa.int64()),
        "dataset_from_index": pa.array([e.start for e in episodes], type=pa.int64()),
        "dataset_to_index": pa.array([e.stop for e in episodes], type=pa.int64()),
        f"videos/{key}/chunk_index": pa.array([0] * len(episodes), type=pa.int64()),
        f"videos/{key}/file_index": pa.array([0] * len(episodes), type=pa.int64()),
        # the episodes lie one after another in the one mp4, a frame every 1 / fps seconds
        f"videos/{key}/from_timestamp": pa.array([e.start / fps for e in episodes],
                                                 type=pa.float64()),
        f"videos/{key}/to_timestamp": pa.array([e.stop / fps for e in episodes],
                                               type=pa.float64()),
        "meta/episodes/chunk_index": pa.array([0] * len(episodes), type=pa.int64()),
        "meta/episodes/file_index": pa.array([0] * len(episodes), type=pa.int64()),
        "retinakit/source_episode": pa.array([e.index for e in episodes], type=pa.int64()),
    }
    episodes_path = out / EPISODES_PATH.format(**where)
    episodes_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(ep_rows), episodes_path)

    tasks = pd.DataFrame({"task_index": [0]}, index=pd.Index([task], name="task"))
    tasks.to_parquet(out / "meta" / "tasks.parquet")

    stats = {name: _stats(columns[name]) for name in features
             if features[name]["dtype"] != "video"}
    stats[key] = _image_stats(source)
    (out / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))

    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": robot_type,
        "total_episodes": len(episodes), "total_frames": n, "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILES_MB,
        "video_files_size_in_mb": VIDEO_FILES_MB, "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": DATA_PATH, "video_path": VIDEO_PATH, "features": features,
        "repo_id": repo_id, "retinakit": source.metadata(),
    }
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2, default=str))
    return out
