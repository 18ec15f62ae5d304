"""The zoo's any-object locator (``resnet64_retina_anyobject``) on what it never trained on: the
held-out objects (``random-test``) and the held-out table tops (``--table test``), at a tiny
scale (32 camera frames each, 320x200, the tiny renderer), one fixation per frame.

The bounds are set from a measurement with margin, and checked to separate the locator from
one that does not work: the zoo's cube-only ResNet (trained on the blue cube alone) and the
predictor of the image centre both miss them.

Measured (this file's frames): held-out objects, default table: mean abs (u, v) error 0.021,
88 % of frames within 0.05 (RESULTS.md: 0.024 on 2,000 images); the cube-only ResNet 0.37
(0 %), the centre 0.35 (0 %). Held-out tables (random colours, light and camera height):
median 0.12, 47 % within 0.1 (one fixation; ``--fixations 25 --stereo 0.075`` is the locator's
setting on such tables); the cube-only ResNet median 0.99, 0 %; the centre median 0.32, 3 %.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from retinakit.data.collect import CollectConfig, collect

ZOO = Path(__file__).resolve().parents[1] / "model_cards"
ANYOBJECT = ZOO / "resnet64_retina_anyobject/resnet64_retina_anyobject.h5"
CUBE_ONLY = ZOO / "resnet64_retina/resnet64_retina.h5"
#: The test scenes, with the seeds of experiments/any_object.yaml's held-out test sets.
SCENES = {
    "objects": dict(seed=30, object="random-test"),
    "tables": dict(seed=31, object="random-test", table="test",
                   randomise=("colours", "light", "camera")),
}


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(camera frames, oracle (u, v) clipped to the view) of each test scene."""
    folder = tmp_path_factory.mktemp("anyobject")
    out = {}
    for name, scene in SCENES.items():
        path = collect(CollectConfig(n=32, width=320, height=200, episode_length=4,
                                     renderer="tiny", **scene), folder / f"{name}.h5",
                       progress=False)
        with h5py.File(path, "r") as fh:
            out[name] = fh["images"][()], np.clip(fh["labels/target_uv"][()], -1, 1)
    return out


def errors(model, images: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Per frame: the mean over u and v of |predicted - true|."""
    with torch.no_grad():
        return np.abs(model.predict_images(images) - uv).mean(axis=1)


def locates_held_out_objects(err: np.ndarray) -> bool:
    return float(err.mean()) < 0.05 and float(np.mean(err < 0.05)) >= 0.75


def locates_on_held_out_tables(err: np.ndarray) -> bool:
    return float(np.median(err)) < 0.2 and float(np.mean(err < 0.1)) >= 0.3


def test_anyobject_locator_finds_held_out_objects_and_works_on_held_out_tables(frames):
    import retinakit.vision as rv

    torch.set_num_threads(1)
    anyobject, cube_only = rv.load(ANYOBJECT), rv.load(CUBE_ONLY)
    images, uv = frames["objects"]
    assert locates_held_out_objects(errors(anyobject, images, uv))
    # what a locator that does not work gets: it would fail this test
    assert not locates_held_out_objects(errors(cube_only, images, uv))
    assert not locates_held_out_objects(np.abs(uv).mean(axis=1))  # always the centre
    images, uv = frames["tables"]
    assert locates_on_held_out_tables(errors(anyobject, images, uv))
    assert not locates_on_held_out_tables(errors(cube_only, images, uv))
    assert not locates_on_held_out_tables(np.abs(uv).mean(axis=1))
