"""Locators: the threshold locator's arithmetic, and oracle vs threshold on rendered images."""

from __future__ import annotations

import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim import (
    HandEyeConfig,
    Locator,
    OracleLocator,
    ThresholdLocator,
    make_env,
    make_locator,
)
from tests.conftest_sim import closing, run_with_renderer


def _blank(height: int = 100, width: int = 160) -> np.ndarray:
    image = np.empty((height, width, 3), np.uint8)
    image[:] = (200, 170, 130)  # wood-like: not blue
    return image


def test_threshold_centroid_of_a_blue_rectangle() -> None:
    image = _blank()
    image[20:30, 40:60] = (10, 20, 220)  # rows 20-29, cols 40-59
    locator = ThresholdLocator()
    uv = locator.locate(image)
    # Centroid of pixel centres: col 49.5 + 0.5 = 50 -> u = 50 / 80 - 1; row 25 -> v = 25 / 50 - 1.
    np.testing.assert_allclose(uv, [50 / 80 - 1, 25 / 50 - 1], atol=1e-6)
    assert uv.dtype == np.float32 and locator.found
    assert int(locator.mask(image).sum() // 255) == 200


def test_threshold_ignores_unsaturated_and_non_blue() -> None:
    image = _blank()
    image[0:10, 0:10] = (178, 178, 204)  # the renderer's background: blue hue, low saturation
    image[50:60, 50:60] = (220, 20, 20)  # red
    image[70:80, 100:110] = (0, 0, 90)   # dark blue: V is not limited, still found
    uv = ThresholdLocator().locate(image)
    np.testing.assert_allclose(uv, [105 / 80 - 1, 75 / 50 - 1], atol=1e-6)


def test_threshold_without_target_keeps_last_position() -> None:
    locator = ThresholdLocator()
    np.testing.assert_array_equal(locator.locate(_blank()), [0, 0])
    assert not locator.found
    image = _blank()
    image[0:2, 0:2] = (0, 0, 255)
    seen = locator.locate(image)
    np.testing.assert_array_equal(locator.locate(_blank()), seen)
    locator.reset()
    np.testing.assert_array_equal(locator.locate(_blank()), [0, 0])


def test_threshold_rejects_non_rgb() -> None:
    with pytest.raises(ConfigError, match=r"expected an RGB image \(H, W, 3\), found \(4, 4\)"):
        ThresholdLocator().locate(np.zeros((4, 4), np.uint8))


def test_make_locator_and_interface() -> None:
    assert isinstance(make_locator("oracle"), OracleLocator)
    assert isinstance(make_locator("threshold"), ThresholdLocator)
    for locator in (OracleLocator(), ThresholdLocator()):
        assert isinstance(locator, Locator)
    assert not OracleLocator.needs_image and ThresholdLocator.needs_image
    with pytest.raises(ConfigError, match="locator: expected one of oracle, threshold, found 'x'"):
        make_locator("x")


def _oracle_and_threshold_case(renderer: str) -> bool:
    cfg = HandEyeConfig(renderer=renderer, locator="threshold", width=320, height=200)
    rng = np.random.default_rng(5)
    checked = 0
    with closing(make_env(cfg)) as env:
        env.reset(seed=0)
        if env.renderer != renderer:
            return False
        for seed in range(10):
            _, info = env.reset(seed=seed)
            # Towards the object, stopping short at a random offset.
            offset = np.asarray(info["object_xyz"][:2]) - info["ee_xy"]
            target = offset + rng.uniform(-0.1, 0.1, 2)
            action = np.clip(target / np.array(cfg.action_scale), -1, 1).astype(np.float32)
            obs, _, _, _, info = env.step(action)
            if np.max(np.abs(info["oracle_uv"])) > 0.4:
                continue
            assert env.locator.found
            np.testing.assert_allclose(obs[:2], info["oracle_uv"], atol=0.01)
            checked += 1
        assert env.renderer == renderer
    assert checked >= 8
    return True


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_oracle_and_threshold_agree_on_rendered_cube(renderer: str) -> None:
    """On rendered images of the blue cube the two locators agree within 0.01 (320 x 200;
    positions within |u|, |v| <= 0.4, where perspective shifts the silhouette least)."""
    run_with_renderer(_oracle_and_threshold_case, renderer)
