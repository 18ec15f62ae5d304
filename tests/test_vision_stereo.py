"""Tests of retinakit.vision.stereo: a second view finds what stands up from the table."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim import HandEyeConfig, make_env
from retinakit.sim.scene import TABLE_TOP
from retinakit.vision.fixations import check_locator_fixations, locator_options
from retinakit.vision.stereo import (
    DEFAULT_STEREO,
    check_stereo,
    disparity_pixels,
    flatten_table,
    second_view,
    standing_mask,
    stereo_baseline,
    stereo_frame,
)
from tests.conftest_sim import closing, run_with_renderer

#: The zoo locators' camera (the disparity and the thresholds are chosen for it).
SIZE = {"width": 320, "height": 200}


def _stereo_scene_case(renderer: str) -> bool:
    """A cube on terrazzo (flecks the size of an object: a one-image locator's hardest table):
    the table cancels between the views, the cube does not."""
    cfg = HandEyeConfig(observation="image", renderer=renderer, table="terrazzo-1", **SIZE)
    with closing(make_env(cfg)) as env:
        obs, info = env.reset(seed=3)
        if env.renderer != renderer:
            return False
        image, camera = obs["image"], env.camera
        d = disparity_pixels(DEFAULT_STEREO, SIZE["width"])
        assert d == 24
        offset = stereo_baseline(camera, d, TABLE_TOP)
        assert abs(offset[2]) < 1e-9  # beside the camera, not above it
        # every table point moves exactly d px to the left; the cube's top more
        for xy in ([0.0, 0.0], [0.1, -0.05], [-0.08, 0.12]):
            point = np.array([camera.eye[0] + xy[0], camera.eye[1] + xy[1], TABLE_TOP])
            shift = (camera.project_from(camera.eye + offset, point) - camera.project(point))
            np.testing.assert_allclose(shift * [SIZE["width"] / 2, SIZE["height"] / 2],
                                       [-d, 0.0], atol=1e-6)
        top = env.object_xyz + np.array([0.0, 0.0, 0.025])
        shift_top = (camera.project_from(camera.eye + offset, top) - camera.project(top))
        assert shift_top[0] * SIZE["width"] / 2 < -d - 0.2
        np.testing.assert_array_equal(camera.render_from(camera.eye), image)  # pose unchanged
        second = camera.render_from(camera.eye + offset)
        np.testing.assert_array_equal(env.render_camera(), image)

        found = standing_mask(image, second, d)
        assert found.found
        u, v = info["oracle_uv"]
        col, row = (u + 1) * SIZE["width"] / 2, (v + 1) * SIZE["height"] / 2
        rows, cols = np.nonzero(found.objects)
        near = (np.abs(cols - col) < 24) & (np.abs(rows - row) < 24)
        assert near.sum() > 20
        # (a few stray pixels where a renderer samples the texture another way)
        assert (~near).sum() < 0.01 * image.shape[0] * image.shape[1], \
            "terrazzo's flecks did not cancel"
        # the cube's centre is on what stands up (within 6 px), and far from it nothing does
        r, c = int(row), int(col)
        assert found.objects[max(0, r - 6):r + 7, max(0, c - 6):c + 7].any()
        assert not found.objects[max(0, r - 12):r + 13, c + 80:c + 105].any()
        # aligned by the wrong shift, the flecks are everywhere in the residual
        wrong = standing_mask(image, second, 1)
        assert (wrong.residual[:int(SIZE["height"] * 0.6)] > 25).mean() > 0.1

        again = second_view(image, env, DEFAULT_STEREO)
        np.testing.assert_array_equal(again.objects, found.objects)
        frame = stereo_frame(image, again)
        far = np.ones(image.shape[:2], bool)
        far[max(0, int(row) - 30):int(row) + 30, max(0, int(col) - 30):int(col) + 30] = False
        far[int(SIZE["height"] * 0.6):] = False

        def detail(img: np.ndarray) -> float:  # fine detail: the mean |Laplacian|
            grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
            return float(np.abs(cv2.Laplacian(grey, cv2.CV_32F))[far].mean())

        # the flecks are gone far from the cube, the cube itself is untouched
        assert detail(frame) < 0.3 * detail(image)
        np.testing.assert_array_equal(frame[found.mask], image[found.mask])
    return True


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_the_second_view_cancels_the_table_and_keeps_the_object(renderer: str) -> None:
    run_with_renderer(_stereo_scene_case, renderer)


def test_nothing_standing_leaves_the_frame_alone() -> None:
    rng = np.random.default_rng(0)
    table = rng.integers(0, 256, (40, 80, 3), dtype=np.uint8)
    second = np.roll(table, -6, axis=1)  # the same flat table, seen 6 px to the right
    found = standing_mask(table, second, 6)
    assert not found.found and not found.mask[:, 6:-6].any()
    # an object (a block that moves 9 px) stands out; the gripper's corner alone does not count
    first, later = table.copy(), second.copy()
    first[10:18, 30:40] = (250, 20, 20)
    later[10:18, 21:31] = (250, 20, 20)
    found = standing_mask(first, later, 6)
    assert found.found and found.objects[10:18, 30:40].all() and not found.mask[25:, :].any()
    grip_first, grip_later = table.copy(), second.copy()
    grip_first[34:, 60:70] = 255
    grip_later[34:, 50:60] = 255
    gripper = standing_mask(grip_first, grip_later, 6)
    assert gripper.gripper[34:, 60:70].all() and not gripper.found
    # a stray pixel is noise, not an object
    stray_first, stray_later = table.copy(), second.copy()
    stray_first[5, 40] = 255 - stray_first[5, 40]
    assert not standing_mask(stray_first, stray_later, 6).found


def test_flattening_keeps_what_stands_and_smooths_the_table() -> None:
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (50, 60, 3), dtype=np.uint8)
    keep = np.zeros((50, 60), bool)
    keep[15:30, 20:35] = True
    flat = flatten_table(image, keep)
    np.testing.assert_array_equal(flat[keep], image[keep])
    assert len(np.unique(flat[~keep], axis=0)) == 1  # one colour: the median
    np.testing.assert_array_equal(flat[0, 0], np.median(image[~keep], axis=0).astype(np.uint8))
    smooth = flatten_table(image, keep, blur_px=4.0)
    np.testing.assert_array_equal(smooth[keep], image[keep])
    assert smooth[~keep].std(axis=0).max() < 0.3 * image[~keep].std(axis=0).max()
    np.testing.assert_array_equal(flatten_table(image, np.ones((50, 60), bool)), image)
    # an outline (what a flat-coloured object leaves) is filled by its hull
    first = image.copy()
    second = np.roll(image, -5, axis=1)
    first[15:30, 20:35] = (0, 200, 0)
    second[15:30, 13:28] = (0, 200, 0)  # the object moves 7 px, the table 5
    found = standing_mask(first, second, 5)
    assert found.objects[17:28, 22:33].all()


def test_stereo_options_are_checked_in_one_line() -> None:
    check_stereo(0.0)
    check_stereo(0.075)
    with pytest.raises(ConfigError, match="--stereo: expected"):
        check_stereo(0.5)
    with pytest.raises(ConfigError, match="--stereo: only used with --locator vision"):
        check_locator_fixations("oracle", 1, 0.05, 0.075)
    assert locator_options("vision", 9, 0.05, 0.075) == {
        "fixations": 9, "saccade": 0.05, "stereo": 0.075}
    assert disparity_pixels(0.0, 320) == 0 and disparity_pixels(0.075, 320) == 24
    with pytest.raises(ConfigError, match="stereo: two images of one shape"):
        standing_mask(np.zeros((4, 6, 3), np.uint8), np.zeros((4, 7, 3), np.uint8), 2)
