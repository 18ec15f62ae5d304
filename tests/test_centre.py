"""Tests of the object-centre label conventions (retinakit.sim.centre, issue #58)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim.centre import (
    DEFAULT_LABEL_CENTRE,
    LABEL_CENTRES,
    centre_offset,
    centre_offsets,
    label_centre_of,
    mask_centres,
    silhouette_of,
)
from retinakit.sim.objects import (
    AWKWARD_TEST,
    AWKWARD_TEST_FILES,
    AWKWARD_TRAIN,
    draw_compound,
    draw_from_set,
    parse_objects,
)


def _tee_mask() -> np.ndarray:
    """A T of pixels: a bar 10 rows x 40 cols, a stem 30 rows x 8 cols below its middle."""
    mask = np.zeros((60, 60), bool)
    mask[5:15, 10:50] = True
    mask[15:45, 26:34] = True
    return mask


def test_mask_centres_of_a_tee_are_exact():
    c = mask_centres(_tee_mask())
    # centroid: bar (400 px at row 10) and stem (240 px at row 30), both at col 30
    assert c["silhouette"] == pytest.approx([(400 * 10 + 240 * 30) / 640, 30])
    box = np.array([(5 + 45) / 2, 30])  # the bounding box's centre lies on the stem
    assert abs(c["silhouette"][0] - box[0]) == pytest.approx(7.5)
    # the hull (a trapezoid over bar and stem tip): centroid between the two
    assert box[0] > c["hull"][0] > c["silhouette"][0]
    # the widest place: the bar (10 rows thick) rather than the stem (8)
    assert c["inscribed"] == pytest.approx([10, 30], abs=1)
    r, col = np.floor(c["core"]).astype(int)
    assert _tee_mask()[r, col]  # always over the object


def test_mask_centres_of_an_ell_stay_on_it_and_refuse_an_empty_mask():
    mask = np.zeros((50, 50), bool)
    mask[5:45, 5:11] = True  # a thin L: its centroid lies off it
    mask[39:45, 5:45] = True
    c = mask_centres(mask)
    r, col = np.floor(c["silhouette"]).astype(int)
    assert not mask[r, col]
    for name in ("inscribed", "core"):
        r, col = np.floor(c[name]).astype(int)
        assert mask[r, col], name
    with pytest.raises(ValueError, match="empty"):
        mask_centres(np.zeros((4, 4), bool))


def _exact_offset(draw) -> np.ndarray:
    """Area centroid minus box centre, in the body frame, of a compound of disjoint boxes."""
    areas, centres, lo, hi = [], [], np.full(2, np.inf), np.full(2, -np.inf)
    for _, dims, at in draw.parts:
        areas.append(dims[0] * dims[1])
        centres.append(at[:2])
        lo = np.minimum(lo, np.subtract(at[:2], np.divide(dims[:2], 2)))
        hi = np.maximum(hi, np.add(at[:2], np.divide(dims[:2], 2)))
    areas = np.asarray(areas)
    return (areas[:, None] * np.asarray(centres)).sum(0) / areas.sum() - (lo + hi) / 2


@pytest.mark.parametrize("family", ["ell", "tee", "ushape"])
def test_rendered_silhouette_centroid_is_the_exact_one(family):
    from retinakit.sim._bullet import p

    draw = draw_compound(family, np.random.default_rng(3))
    exact = _exact_offset(draw)
    assert np.linalg.norm(exact) > 0.005  # the box centre is not the centroid
    silhouette, _ = silhouette_of(draw, [0, 0, 0, 1])
    pixel = silhouette.pixel
    offsets = centre_offsets(draw, [0, 0, 0, 1])
    np.testing.assert_allclose(offsets["silhouette"], exact, atol=pixel)
    # turned a quarter about z: the offset turns with it (world x <- -body y, y <- body x)
    turned = centre_offsets(draw, p.getQuaternionFromEuler([0, 0, np.pi / 2]))
    np.testing.assert_allclose(turned["silhouette"], [-exact[1], exact[0]], atol=pixel)
    assert set(offsets) == set(LABEL_CENTRES) and not offsets["box"].any()
    for name in ("inscribed", "core"):  # on the silhouette, whatever the shape
        assert silhouette.contains(offsets[name] + silhouette.origin)


def test_symmetric_objects_have_one_centre():
    rng = np.random.default_rng(0)
    for spec in ("cube", "primitives"):
        draw = parse_objects(spec).draw(rng)
        for name in LABEL_CENTRES:
            assert not centre_offset(draw, [0, 0, 0, 1], name).any()


def test_the_mug_s_core_is_its_body():
    draw = parse_objects(AWKWARD_TEST_FILES[0]).draw(np.random.default_rng(0))
    offsets = centre_offsets(draw, [0, 0, 0, 1])
    # the box reaches over the handle: the core lies ~2 cm beyond it, away from the handle;
    # the silhouette centroid is pulled part of the way back by the handle
    assert np.linalg.norm(offsets["core"]) > 0.015
    assert 0 < np.linalg.norm(offsets["silhouette"]) < np.linalg.norm(offsets["core"])


def test_awkward_sets_hold_their_families_apart():
    rng = np.random.default_rng(0)
    train = {draw_from_set("awkward-train", rng).family_name for _ in range(60)}
    test = {draw_from_set("awkward-test", rng).family_name for _ in range(60)}
    assert train == set(AWKWARD_TRAIN)
    assert test == {*AWKWARD_TEST, "mug"} and not train & test
    assert draw_from_set("random-test", rng).family_name == "random-test"
    assert parse_objects("duck").draw(rng).family_name == "duck"


def test_the_label_follows_the_option_and_is_checked():
    from retinakit.sim import HandEyeConfig, make_env

    assert HandEyeConfig().label_centre == DEFAULT_LABEL_CENTRE
    with pytest.raises(ConfigError, match="label_centre: expected one of box"):
        HandEyeConfig(label_centre="middle")
    xyz = {}
    for name in ("box", "core"):
        env = make_env(HandEyeConfig(object="tee", width=32, height=20, label_centre=name))
        try:
            _, info = env.reset(seed=5)
            xyz[name] = info["object_xyz"]
            assert info["family"] == "tee"
            scene = env.unwrapped.scene
            orn = __import__("pybullet").getBasePositionAndOrientation(
                scene.objects[0], physicsClientId=scene.client)[1]
            draw = scene.draws[0]
        finally:
            env.close()
    np.testing.assert_allclose(xyz["core"][:2] - xyz["box"][:2],
                               centre_offset(draw, orn, "core"), atol=1e-5)
    assert np.linalg.norm(xyz["core"][:2] - xyz["box"][:2]) > 0.005


def test_collect_records_the_label_and_old_artifacts_mean_box(tmp_path):
    from retinakit.artifacts import open_artifact
    from retinakit.data.collect import CollectConfig, collect

    out = collect(CollectConfig(n=2, width=32, height=20, object="ell", episode_length=2,
                                label_centre="silhouette"), tmp_path / "ell.h5",
                  progress=False)
    with open_artifact(out, "images") as fh:
        config = json.loads(fh.attrs["config"])
    assert label_centre_of(config) == "silhouette"
    del config["label_centre"]  # as written before the option existed
    assert label_centre_of(config) == "box"


def test_an_object_drawn_as_nothing_keeps_its_box_centre():
    # pybullet_data's random_urdfs/168 (a training member) has NaN vertices: nothing renders
    draw = parse_objects("random_urdfs/168/168.urdf").draw(np.random.default_rng(0))
    assert all(not v.any() for v in centre_offsets(draw, [0, 0, 0, 1]).values())
