"""Tests of retinakit.vision.fixations: a locator that looks at a frame from several fixations."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from retinakit.errors import ConfigError
from retinakit.vision import VisionLocator, load
from retinakit.vision.fixations import (
    fixation_looks,
    fixation_shifts,
    shift_image,
    shifted_views,
    shifts_in_uv,
)
from tests.test_vision_evaluate import _train
from tests.test_vision_train import write_blob_cortical

torch.set_num_threads(1)


def test_the_grid_of_fixations():
    shifts = fixation_shifts(9, 0.05, 200)
    assert shifts.shape == (9, 2) and tuple(shifts[0]) == (0, 0)
    assert {tuple(s) for s in shifts} == {(dx, dy) for dx in (-10, 0, 10) for dy in (-10, 0, 10)}
    assert len({tuple(s) for s in fixation_shifts(25, 0.05, 800)}) == 25
    assert np.abs(fixation_shifts(25, 0.05, 800)).max() == 80
    assert fixation_shifts(1, 0.05, 200).tolist() == [[0, 0]]
    with pytest.raises(ConfigError, match="--fixations: expected one of 1, 9, 25, found 4"):
        fixation_shifts(4, 0.05, 200)
    with pytest.raises(ConfigError, match="--saccade"):
        fixation_shifts(9, -0.1, 200)


@pytest.mark.parametrize("dx, dy", [(3, 0), (0, -5), (-7, 4), (12, 12)])
def test_a_shift_is_opencv_translation_with_replicated_edges(dx, dy):
    image = np.random.default_rng(1).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    expected = cv2.warpAffine(image, np.float32([[1, 0, dx], [0, 1, dy]]), (30, 20),
                              borderMode=cv2.BORDER_REPLICATE)
    assert np.array_equal(shift_image(image, dx, dy), expected)
    views = shifted_views(image, np.array([[0, 0], [dx, dy]]))
    assert np.array_equal(views[0], image) and np.array_equal(views[1], expected)


class CentroidLocator:
    """An exact, shift-equivariant stand-in for a vision model: the centroid of bright pixels
    in (u, v), so every corrected look must give the same (u, v) (this checks the sign and the
    scale of the correction, which a symmetric grid's mean alone would hide)."""

    def to_cortical(self, images, batch_size=16):  # noqa: ARG002
        return np.asarray(images)

    def predict_cortical(self, images, batch_size=64):  # noqa: ARG002
        out = []
        for image in images:
            rows, cols = np.nonzero(image[..., 0] > 128)
            h, w = image.shape[:2]
            out.append([(cols + 0.5).mean() / (w / 2) - 1, (rows + 0.5).mean() / (h / 2) - 1])
        return np.asarray(out, np.float32)


def test_every_look_is_moved_back_by_its_own_shift():
    frame = np.zeros((64, 96, 3), np.uint8)
    frame[20:26, 50:58] = 255
    truth = CentroidLocator().predict_cortical(frame[None])[0]
    shifts = fixation_shifts(9, 0.1, 64)
    timings: dict[str, float] = {}
    looks = fixation_looks(CentroidLocator(), frame, shifts, timings)
    assert looks.shape == (9, 2) and looks.dtype == np.float32
    assert np.allclose(looks, truth, atol=1e-6)
    assert set(timings) == {"retina", "network"}
    assert np.allclose(shifts_in_uv(np.array([[48, 32]]), 96, 64), [[1.0, 1.0]])


def test_the_locator_averages_its_looks_with_a_real_model(tmp_path):
    data = write_blob_cortical(
        tmp_path / "down.h5", n=32, size=(16, 24), transform="downscale", image_size=(96, 64)
    )
    model = load(_train(data, tmp_path / "vision.h5"))
    frame = np.random.default_rng(2).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    locator = VisionLocator(model, fixations=9, saccade=0.1)
    looks = locator.looks(frame)
    # the same looks by hand: OpenCV's translation, the model on each, the shift taken off
    expected = []
    for dx, dy in fixation_shifts(9, 0.1, 64):
        moved = cv2.warpAffine(frame, np.float32([[1, 0, dx], [0, 1, dy]]), (96, 64),
                               borderMode=cv2.BORDER_REPLICATE)
        expected.append(model.predict_images(moved)[0] - [dx / 48, dy / 32])
    assert np.allclose(looks, expected, atol=1e-5)
    uv = locator.locate(frame)
    assert uv.shape == (2,) and np.allclose(uv, np.mean(expected, axis=0), atol=1e-5)
    assert np.array_equal(VisionLocator(model).locate(frame), model.predict_images(frame)[0])
    with pytest.raises(ConfigError, match="--fixations"):
        VisionLocator(model, fixations=2)
