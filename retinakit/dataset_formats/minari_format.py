"""A Minari dataset from an images or cortical artifact, written and read through ``minari``.

Each episode of L frames is one Minari episode: L observations (a dict of ``image``, the frame;
``state``, the end effector's (x, y); ``target_uv``, the label) and L - 1 actions, rewards,
terminations (never: the task has no terminal state) and truncations (the last step: the
collection's episode length); an episode of a single frame (a collection cut there) has no
step and is left out. Images are stored losslessly (no JPEG). The source's settings
(camera, retina, config, id) are in the dataset's metadata under ``retinakit``.
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from retinakit.dataset_formats.source import Source, metadata_json
from retinakit.errors import ConfigError


def _minari():
    try:
        import minari
    except ImportError:
        raise ConfigError("--format minari needs the minari package: "
                          "pip install 'retinakit[minari]'") from None
    return minari


@contextlib.contextmanager
def datasets_root(folder: Path) -> Iterator[None]:
    """Minari finds its datasets under ``MINARI_DATASETS_PATH``: point it at ``folder``."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(folder)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def spaces(source: Source):
    """The observation and action spaces of the exported episodes."""
    from gymnasium import spaces as gs

    h, w, c = source.frame_shape
    observation = gs.Dict({
        "image": gs.Box(0, 255, (h, w, c), np.uint8),
        "state": gs.Box(-np.inf, np.inf, (2,), np.float32),
        "target_uv": gs.Box(-np.inf, np.inf, (2,), np.float32),
    })
    return observation, gs.Box(-1.0, 1.0, (2,), np.float32)


def write_minari(source: Source, out: Path, dataset_id: str, description: str) -> Path:
    """Write ``source`` as the Minari dataset ``dataset_id`` under the folder ``out`` (Minari's
    datasets root); returns the dataset's folder."""
    minari = _minari()
    from minari.data_collector.episode_buffer import EpisodeBuffer

    observation_space, action_space = spaces(source)
    lab = source.labels
    buffers = []
    # a collection cut mid-episode can end in an episode of one frame: no step to record
    whole = [ep for ep in source.episodes if ep.length >= 2]
    if not whole:
        raise ConfigError(f"{source.path}: no episode of two frames or more (nothing to step)")
    for i, ep in enumerate(whole):
        a, b = ep.start, ep.stop
        steps = b - a - 1
        buffers.append(EpisodeBuffer(
            id=i,
            observations={"image": source.episode_frames(ep),
                          "state": lab["ee_xy"][a:b].astype(np.float32),
                          "target_uv": lab["target_uv"][a:b].astype(np.float32)},
            actions=lab["action"][a + 1:b].astype(np.float32),
            rewards=lab["reward"][a + 1:b].astype(np.float64),
            terminations=np.zeros(steps, dtype=bool),
            truncations=np.arange(steps) == steps - 1,
            infos={"source_episode": np.full(steps + 1, ep.index, dtype=np.int64)}))
    out.mkdir(parents=True, exist_ok=True)
    with datasets_root(out), warnings.catch_warnings():
        # minari asks for a code link, an e-mail and an eval env: none applies to a local export
        warnings.simplefilter("ignore", UserWarning)
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, observation_space=observation_space,
            action_space=action_space, algorithm_name="retinakit collect", author="retinakit",
            description=description, jpeg_encoding=False)
        dataset.storage.update_metadata({"retinakit": metadata_json(source)})
        return Path(dataset.storage.data_path).parent


def load(out: Path, dataset_id: str):
    """The Minari dataset ``dataset_id`` under ``out``, loaded by ``minari.load_dataset``."""
    minari = _minari()
    with datasets_root(out):
        return minari.load_dataset(dataset_id)


def source_metadata(dataset) -> dict:
    """The ``retinakit`` metadata of a loaded dataset (the source's settings)."""
    return json.loads(dataset.storage.metadata["retinakit"])
