"""`retinakit export-dataset`: LeRobot v3.0 folders and Minari datasets from collected episodes.

The LeRobot layout is checked here with pyarrow and the video decoded with imageio-ffmpeg;
``make lerobot-check`` (run by .ci/run) loads the same kind of export with LeRobot's own
``LeRobotDataset`` in an environment of its own (tests/lerobot_reader_check.py). Minari's is
loaded back with ``minari.load_dataset``.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from retinakit.data.collect import CollectConfig, collect
from retinakit.dataset_formats import DatasetExportConfig, export_dataset
from retinakit.errors import ArtifactError, ConfigError
from retinakit.sim.reward import centring_reward
from tests.cli_entry import COMMAND

#: Four episodes of 5 frames and one cut after 2 (n = 22), 64x40 with the tiny renderer.
COLLECT = {"n": 22, "seed": 5, "width": 64, "height": 40, "renderer": "tiny",
           "episode_length": 5}


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("collect") / "images.h5"
    return collect(CollectConfig(**COLLECT), out, progress=False)


def _labels(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as fh:
        return {k: fh["labels"][k][()] for k in fh["labels"]} | {"images": fh["images"][()]}


def test_collect_records_the_move_and_the_reward_of_every_frame(images: Path) -> None:
    lab = _labels(images)
    first = lab["step"] == 0
    assert np.all(lab["action"][first] == 0)  # a reset frame: no move led to it
    moves = lab["action"][~first]
    assert np.all(np.abs(moves) <= 1) and np.all(np.abs(moves).sum(1) > 0)
    expected = [centring_reward(uv) for uv in lab["target_uv"]]
    np.testing.assert_allclose(lab["reward"], expected, rtol=0, atol=1e-6)
    # the move made between two frames shows in the end effector's position
    step_xy = np.diff(lab["ee_xy"], axis=0)[~first[1:]]
    corr = np.corrcoef(step_xy[:, 0], moves[:, 0])[0, 1]
    assert corr > 0.9


def _read_parquet(path: Path) -> dict[str, list]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pydict()


def test_lerobot_layout_frames_labels_and_episode_boundaries(images: Path,
                                                             tmp_path: Path) -> None:
    import imageio_ffmpeg

    out = tmp_path / "lerobot"
    written = export_dataset(DatasetExportConfig(source=str(images), format="lerobot",
                                                 out=str(out), fps=10))
    assert written == out
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert (info["total_episodes"], info["total_frames"], info["fps"]) == (5, 22, 10)
    key = "observation.images.wrist"
    assert info["features"][key]["dtype"] == "video"
    assert info["features"][key]["shape"] == [40, 64, 3]
    assert info["retinakit"]["camera"]["camera_height"] > 0
    assert set(info["features"]) >= {"observation.state", "observation.target_uv", "action",
                                     "next.reward", "timestamp", "frame_index",
                                     "episode_index", "index", "task_index"}

    lab = _labels(images)
    data = _read_parquet(out / "data/chunk-000/file-000.parquet")
    np.testing.assert_array_equal(np.array(data["observation.target_uv"], np.float32),
                                  lab["target_uv"])
    np.testing.assert_array_equal(np.array(data["observation.state"], np.float32), lab["ee_xy"])
    np.testing.assert_array_equal(data["frame_index"], lab["step"])
    np.testing.assert_array_equal(data["index"], np.arange(22))
    # the action at frame t is the move recorded with frame t + 1 (none after the last)
    action = np.array(data["action"], np.float32)
    np.testing.assert_array_equal(action[:4], lab["action"][1:5])
    np.testing.assert_array_equal(action[4], [0, 0])
    np.testing.assert_allclose(data["timestamp"], lab["step"] / 10, atol=1e-6)

    episodes = _read_parquet(out / "meta/episodes/chunk-000/file-000.parquet")
    assert episodes["length"] == [5, 5, 5, 5, 2]
    assert episodes["dataset_from_index"] == [0, 5, 10, 15, 20]
    assert episodes["dataset_to_index"] == [5, 10, 15, 20, 22]
    np.testing.assert_allclose(episodes[f"videos/{key}/from_timestamp"], [0, .5, 1, 1.5, 2])
    tasks = _read_parquet(out / "meta/tasks.parquet")
    assert tasks["task_index"] == [0]

    # the video: every frame, in order, close to its source frame and not to its neighbours
    video = out / f"videos/{key}/chunk-000/file-000.mp4"
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert tuple(meta["size"]) == (64, 40)
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(40, 64, 3) for f in reader])
    assert frames.shape[0] == 22
    src = lab["images"].astype(np.int16)
    err = np.abs(frames.astype(np.int16) - src).mean(axis=(1, 2, 3))
    assert err.max() < 3.0, err
    shifted = np.abs(frames[1:].astype(np.int16) - src[:-1]).mean(axis=(1, 2, 3))
    assert np.all(err[1:] < shifted)


def test_minari_round_trip(images: Path, tmp_path: Path) -> None:
    pytest.importorskip("minari")
    from retinakit.dataset_formats.minari_format import load, source_metadata

    out = tmp_path / "minari"
    folder = export_dataset(DatasetExportConfig(source=str(images), format="minari",
                                                out=str(out), repo_id="retinakit/centring-v0"))
    assert folder.is_dir() and folder.is_relative_to(out)
    dataset = load(out, "retinakit/centring-v0")
    lab = _labels(images)
    episodes = list(dataset.iterate_episodes())
    assert [len(ep) for ep in episodes] == [4, 4, 4, 4, 1]
    assert dataset.total_steps == 17
    for i, ep in enumerate(episodes):
        a, b = 5 * i, min(5 * i + 5, 22)
        np.testing.assert_array_equal(ep.observations["image"], lab["images"][a:b])
        np.testing.assert_array_equal(ep.observations["target_uv"], lab["target_uv"][a:b])
        np.testing.assert_array_equal(ep.actions, lab["action"][a + 1:b])
        np.testing.assert_allclose(ep.rewards, lab["reward"][a + 1:b], atol=1e-6)
        assert not ep.terminations.any()
        assert list(ep.truncations) == [False] * (b - a - 2) + [True]
    assert source_metadata(dataset)["source_kind"] == "images"


def test_refusals_are_one_line(images: Path, tmp_path: Path) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(ConfigError, match="--force"):
        export_dataset(DatasetExportConfig(source=str(images), out=str(out)))
    assert (out / "keep.txt").read_text() == "mine"
    with pytest.raises(ConfigError, match="--format"):
        export_dataset(DatasetExportConfig(source=str(images), format="rlds", out=str(out)))
    # a file collected before actions and rewards were recorded
    old = tmp_path / "old.h5"
    old.write_bytes(images.read_bytes())
    with h5py.File(old, "a") as fh:
        del fh["labels/action"], fh["labels/reward"]
        fh.attrs["schema_version"] = 1
    with pytest.raises(ArtifactError, match="collect it again"):
        export_dataset(DatasetExportConfig(source=str(old), out=str(tmp_path / "o")))
    res = subprocess.run([*COMMAND, "export-dataset", str(old), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "schema 1" in res.stderr
