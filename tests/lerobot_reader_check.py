"""LeRobot's own reader on a dataset ``retinakit export-dataset --format lerobot`` wrote.

Run by ``make lerobot-check`` with the Python of ``.venv-lerobot`` (lerobot 0.4.4 and its own
torch, which retinakit's environment cannot hold), so it imports no retinakit::

    python tests/lerobot_reader_check.py EXPORT_DIR SOURCE.h5

It loads EXPORT_DIR with ``LeRobotDataset(repo_id, root=EXPORT_DIR)`` and compares with the
HDF5 source (read with h5py): the number of frames and episodes, each episode's boundaries,
every frame's label (u, v), state and index exactly, and every decoded video frame within a few
grey levels of its source frame (H.264 in yuv420p) and, where the frame before it differs
clearly, closer to its own frame than to that one.
Exit 0 and one summary line when all agree; an AssertionError naming what differs otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np

#: Largest mean |difference| (grey levels) of a decoded frame to its source frame.
MAX_MEAN_ERROR = 3.0


def main(export_dir: str, source: str) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(export_dir)
    info = json.loads((root / "meta" / "info.json").read_text())
    dataset = LeRobotDataset(info["repo_id"], root=root, video_backend="pyav")
    with h5py.File(source, "r") as fh:
        name = "images" if "images" in fh else "cortical"
        frames = fh[name]
        uv = fh["labels/target_uv"][()]
        ee = fh["labels/ee_xy"][()]
        episode = fh["labels/episode"][()]
        n = len(uv)
        assert len(dataset) == n, f"{len(dataset)} frames read, {n} in {source}"
        starts = np.concatenate([[0], np.flatnonzero(np.diff(episode) != 0) + 1])
        assert dataset.num_episodes == len(starts), (dataset.num_episodes, len(starts))
        bounds = dataset.meta.episodes
        for i, start in enumerate(starts):
            stop = starts[i + 1] if i + 1 < len(starts) else n
            got = (bounds[i]["dataset_from_index"], bounds[i]["dataset_to_index"])
            assert got == (start, stop), f"episode {i}: rows {got}, expected {(start, stop)}"
        key = next(k for k in dataset.meta.video_keys)
        errors, neighbour, moved = [], [], []
        previous = None
        for i in range(n):
            item = dataset[i]
            assert int(item["index"]) == i and int(item["episode_index"]) == int(
                np.searchsorted(starts, i, side="right") - 1), f"frame {i}: wrong indices"
            np.testing.assert_array_equal(item["observation.target_uv"].numpy(), uv[i])
            np.testing.assert_array_equal(item["observation.state"].numpy(), ee[i])
            # LeRobot gives float (C, H, W) in [0, 1]
            frame = np.rint(item[key].numpy().transpose(1, 2, 0) * 255).astype(np.int16)
            src = frames[i].astype(np.int16)
            assert frame.shape == src.shape, f"frame {i}: shape {frame.shape} != {src.shape}"
            errors.append(np.abs(frame - src).mean())
            if previous is not None:
                neighbour.append(np.abs(frame - previous).mean())
                moved.append(np.abs(src - previous).mean())
            previous = src
    errors = np.array(errors)
    assert errors.max() < MAX_MEAN_ERROR, f"frame {errors.argmax()}: mean error {errors.max()}"
    # the order: where a frame differs clearly from the one before it (a move, a new episode),
    # its decoded frame must be closer to it than to that one
    clear = np.array(moved) > 2 * MAX_MEAN_ERROR
    assert clear.sum() >= len(clear) // 2, f"only {clear.sum()} of {len(clear)} frames moved"
    wrong = np.flatnonzero(clear & (errors[1:] >= np.array(neighbour))) + 1
    assert len(wrong) == 0, f"decoded frames {wrong[:10].tolist()} are closer to the frame before"
    print(f"lerobot {__import__('lerobot').__version__} read {n} frames in "
          f"{len(starts)} episodes of {root}: labels and boundaries equal, video frames within "
          f"{errors.max():.2f} grey levels (mean {errors.mean():.2f}), each of the "
          f"{clear.sum()} that moved closer to its own frame than to the one before")


if __name__ == "__main__":
    main(*sys.argv[1:3])
