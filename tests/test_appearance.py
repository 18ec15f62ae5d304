"""Domain randomisation: looks drawn by seed, table tops, light, exposure, camera height."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim import HandEyeConfig, make_env
from retinakit.sim.appearance import (
    CAMERA_JITTER,
    EXPOSURE,
    FACTORS,
    TableLook,
    draw_look,
    draw_table,
    parse_colour,
    parse_table,
)
from retinakit.sim.scene import TABLE_TOP
from retinakit.sim.textures import (
    CLUTTERED_FAMILIES,
    PROCEDURAL_FAMILIES,
    PROCEDURAL_SEED0,
    TEXTURE_DIR,
    TEXTURED_FAMILIES,
    make_texture,
    texture_names,
)
from tests.conftest_sim import SMALL, closing, in_fresh_process, run_with_renderer

ALL = tuple(FACTORS)


def test_looks_depend_on_the_seed_only_and_factors_do_not_interact() -> None:
    def look(factors, seed):
        return draw_look(factors, "default", 2, np.random.default_rng(seed))

    assert look(ALL, 3) == look(ALL, 3)
    assert look(ALL, 3) != look(ALL, 4)
    full, only_light = look(ALL, 5), look(("light",), 5)
    assert only_light.light_direction == full.light_direction
    assert only_light.exposure == full.exposure
    assert only_light.table == TableLook() and only_light.colours == (None, None)
    assert look((), 5) == look((), 6)  # nothing drawn


def test_factor_ranges() -> None:
    rng = np.random.default_rng(0)
    looks = [draw_look(ALL, "default", 1, rng) for _ in range(400)]
    kinds = [lk.table.kind for lk in looks]
    assert set(kinds) == {"default", "texture", "colour"}
    for kind in set(kinds):  # a third each
        assert abs(kinds.count(kind) / len(kinds) - 1 / 3) < 0.07
    train = {f"{TEXTURE_DIR / n}.png" for n in texture_names("train")}
    assert {lk.table.texture for lk in looks if lk.table.kind == "texture"} <= train
    own = np.mean([lk.colours[0] is None for lk in looks])
    assert 0.15 < own < 0.35
    lit = [lk for lk in looks if lk.light_direction is not None]
    assert 0.65 < len(lit) / len(looks) < 0.85
    for lk in lit:
        assert np.isclose(np.linalg.norm(lk.light_direction), 1) and lk.light_direction[2] > 0.3
        assert EXPOSURE[0] <= lk.exposure <= EXPOSURE[1]
    assert max(abs(lk.camera_offset) for lk in looks) <= CAMERA_JITTER


def test_test_tables_are_never_training_tables() -> None:
    test, train = set(texture_names("test")), set(texture_names("train"))
    assert len(test) == 8 and len(train) == 16 and not test & train
    card = json.loads((TEXTURE_DIR / "textures.json").read_text())
    families = {e["family"] for e in card["textures"] if e["split"] == "train"}
    assert "terrazzo" not in families  # a whole family is seen only at test time
    rng = np.random.default_rng(0)
    drawn = {draw_table("test", rng).texture.rsplit("/", 1)[-1][:-4] for _ in range(200)}
    assert drawn == test


def test_procedural_tables_are_generated_per_episode_from_training_families_only() -> None:
    import cv2

    rng = np.random.default_rng(0)
    tables = [draw_table("procedural", rng) for _ in range(400)]
    kinds = [t.kind for t in tables]
    assert abs(kinds.count("default") / 400 - 0.25) < 0.07
    assert abs(kinds.count("colour") / 400 - 0.25) < 0.07
    generated = [t.texture for t in tables if t.kind == "texture"]
    assert len(set(generated)) == len(generated)  # a fresh texture every time
    names = [g.rsplit("/", 1)[-1][:-4].rsplit("-", 1) for g in generated]
    assert {family for family, _ in names} == set(PROCEDURAL_FAMILIES)  # never terrazzo
    assert min(int(seed) for _, seed in names) >= PROCEDURAL_SEED0  # never a shipped texture
    family, seed = names[0]
    image = cv2.cvtColor(cv2.imread(generated[0]), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(image, make_texture(family, int(seed)))
    again = draw_table("procedural", np.random.default_rng(0))
    assert again == tables[0]  # the same seed, the same table


def test_textured_tables_are_always_generated_never_from_the_test_family() -> None:
    rng = np.random.default_rng(1)
    tables = [draw_table("textured", rng) for _ in range(300)]
    assert {t.kind for t in tables} == {"texture"}  # no wood, no flat colour: always busy
    names = [t.texture.rsplit("/", 1)[-1][:-4].rsplit("-", 1) for t in tables]
    families = {family for family, _ in names}
    assert families == set(TEXTURED_FAMILIES) and "terrazzo" not in families
    assert {"cells", "lines"} <= families and set(PROCEDURAL_FAMILIES) < families
    assert min(int(seed) for _, seed in names) >= PROCEDURAL_SEED0
    assert draw_table("textured", np.random.default_rng(1)) == tables[0]
    for family in ("cells", "lines"):  # the new families: same seed, same pixels; busy
        image = make_texture(family, 1234)
        np.testing.assert_array_equal(image, make_texture(family, 1234))
        assert image.shape == (256, 256, 3) and image.std() > 10


def test_cluttered_tables_strew_object_sized_shapes_on_half_of_them() -> None:
    rng = np.random.default_rng(2)
    tables = [draw_table("cluttered", rng) for _ in range(400)]
    names = [t.texture.rsplit("/", 1)[-1][:-4].rsplit("-", 1) for t in tables]
    families = [family for family, _ in names]
    assert set(families) == set(CLUTTERED_FAMILIES) and "terrazzo" not in families
    assert 0.4 < families.count("scatter") / len(families) < 0.6
    assert min(int(seed) for _, seed in names) >= PROCEDURAL_SEED0
    assert draw_table("cluttered", np.random.default_rng(2)) == tables[0]
    image = make_texture("scatter", 77)
    np.testing.assert_array_equal(image, make_texture("scatter", 77))
    # The shapes are separate blobs, most of them no larger than an object (radius <= 14 px,
    # area <= pi * 14^2): count the connected regions that differ from the commonest colour.
    flat = next(s for s in range(100, 400) if _flat_ground(make_texture("scatter", s)))
    image = make_texture("scatter", flat).astype(int)
    ground = np.median(image.reshape(-1, 3), axis=0)
    mask = (np.abs(image - ground).max(axis=2) > 30).astype(np.uint8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask)
    areas = stats[1:, cv2.CC_STAT_AREA]
    assert count > 10 and np.median(areas) <= np.pi * 14**2


def _flat_ground(image: np.ndarray) -> bool:
    """Whether most of a scatter texture is one colour (its ground is flat, not a texture)."""
    ground = np.median(image.reshape(-1, 3), axis=0)
    return float((np.abs(image.astype(int) - ground).max(axis=2) < 15).mean()) > 0.5


def test_procedural_tables_show_and_repeat_by_seed_without_piling_up_bodies() -> None:
    import pybullet as p

    cfg = HandEyeConfig(observation="image", renderer="tiny", table="procedural", **SMALL)
    with closing(make_env(cfg)) as env:
        first = env.reset(seed=0)[0]["image"]
        client = env.scene.client
        bodies = []
        for seed in range(1, 9):
            env.reset(seed=seed)
            bodies.append(p.getNumBodies(physicsClientId=client))
        np.testing.assert_array_equal(env.reset(seed=0)[0]["image"], first)
        assert max(bodies) - min(bodies) <= 1  # generated cloths are removed, not hidden


def test_shipped_textures_are_what_their_recipe_makes() -> None:
    import cv2

    for name in ("wood-1", "terrazzo-2"):
        family, seed = name.split("-")
        image = cv2.cvtColor(cv2.imread(str(TEXTURE_DIR / f"{name}.png")), cv2.COLOR_BGR2RGB)
        np.testing.assert_array_equal(image, make_texture(family, int(seed)))


def test_parse_table_and_colour() -> None:
    assert parse_table("default") == TableLook() and parse_table("test") == "test"
    assert parse_table("procedural") == "procedural"
    assert parse_table("0.5,0.5,1") == TableLook("colour", colour=(0.5, 0.5, 1.0))
    assert parse_table("wood-2").texture.endswith("wood-2.png")
    assert parse_colour("255,0,128") == (1.0, 0.0, 128 / 255)
    for bad in ("lino", "1,2"):
        with pytest.raises(ConfigError):
            parse_table(bad)
    with pytest.raises(ConfigError, match="colour: expected R,G,B"):
        parse_colour("300,0,0")


def _table_pixels(image: np.ndarray) -> np.ndarray:
    """The top-left corner of the view: table top (never the object, which is far from it)."""
    return image[:8, :8].reshape(-1, 3).astype(float)


def _table_tops_case(renderer: str) -> bool:
    images = {}
    for table in ("default", "0,0,1", "checker-1"):
        cfg = HandEyeConfig(observation="image", renderer=renderer, table=table,
                            spawn_region=(0.45, 0.45, 0.0, 0.0), **SMALL)
        with closing(make_env(cfg)) as env:
            first = env.reset(seed=2)[0]["image"]
            if env.renderer != renderer:
                return False
            env.reset(seed=7)
            np.testing.assert_array_equal(env.reset(seed=2)[0]["image"], first)
            images[table] = first
    blue = _table_pixels(images["0,0,1"]).mean(0)
    assert blue[2] > 2 * max(blue[0], blue[1])  # the flat blue table top is there
    default, checker = (_table_pixels(images[t]) for t in ("default", "checker-1"))
    assert np.abs(checker.mean(0) - default.mean(0)).max() > 20  # so is the texture
    return True


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_table_tops_show_and_the_same_seed_gives_the_same_image(renderer: str) -> None:
    run_with_renderer(_table_tops_case, renderer)


def test_randomised_env_draws_per_episode_and_repeats_by_seed() -> None:
    cfg = HandEyeConfig(observation="image", renderer="tiny", randomise=ALL, **SMALL)
    with closing(make_env(cfg)) as env:
        seen = []
        for seed in (0, 1, 2, 3, 0):
            obs, info = env.reset(seed=seed)
            height = env.scene.ee_height - TABLE_TOP
            seen.append((obs["image"], info["object"], info["table"], height))
        assert len({s[1] for s in seen}) >= 3 and len({s[2] for s in seen}) >= 2
        np.testing.assert_array_equal(seen[0][0], seen[4][0])
        assert seen[0][1:] == seen[4][1:]
        heights = [s[3] for s in seen]
        assert all(abs(h - cfg.camera_height) <= CAMERA_JITTER for h in heights)
        assert len(set(heights)) >= 3


def test_exposure_scales_the_image() -> None:
    cfg = HandEyeConfig(observation="image", renderer="tiny", **SMALL)
    with closing(make_env(cfg)) as env:
        base = env.reset(seed=0)[0]["image"].astype(float)
        env.camera.exposure = 0.5
        dark = env.render_camera().astype(float)
    np.testing.assert_allclose(dark, np.round(base * 0.5), atol=1)


def test_unrandomised_scene_is_unchanged_by_the_table_option() -> None:
    """No factors and the default table: the paper's scene, nothing drawn from the seed."""
    base = HandEyeConfig(renderer="tiny", observation="image", **SMALL)
    assert not base.randomises_look and base.object_spec == "cube"
    with closing(make_env(base)) as env:
        _, info = env.reset(seed=4)
        assert info["table"] == "default" and info["object"] == "cube"
        assert env.camera.light_direction is None and env.camera.exposure == 1.0


def _default_light_case(renderer: str) -> bool:
    cfg = HandEyeConfig(observation="image", renderer=renderer, **SMALL)
    with closing(make_env(cfg)) as env:
        fresh = env.reset(seed=1)[0]["image"]
        if env.renderer != renderer:
            return False
        env.camera.light_direction = (0.0, 0.6, 0.8)
        lit = env.render_camera()
        env.camera.light_direction = None
        np.testing.assert_array_equal(env.render_camera(), fresh)
    assert np.abs(lit.astype(int) - fresh).max() > 10  # the drawn light did change it
    return True


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_the_default_light_comes_back_after_a_drawn_one(renderer: str) -> None:
    """PyBullet keeps the last light it was given: a default-light frame after a lit one must
    still be the default light's (else images depend on the episodes before)."""
    run_with_renderer(_default_light_case, renderer)


def _own_colour_pixels() -> list[tuple[str, np.ndarray]] | None:
    """(object, centre pixel) of three random-test objects in their own colours on a flat
    cloth table, through EGL (None when EGL is not available)."""
    cfg = HandEyeConfig(observation="image", renderer="egl", object="random-test",
                        table="0.9,0.9,0.9", **SMALL)
    drawn = []
    with closing(make_env(cfg)) as env:
        for seed in range(2000001, 2000004):
            image = env.reset(seed=seed)[0]["image"]
            if env.renderer != "egl":
                return None
            u, v = env.oracle_uv()
            x, y = int(round((u + 1) * 80)), int(round((v + 1) * 50))
            drawn.append((env.scene.target_name, image[y, x, :3].astype(int)))
    return drawn


def test_urdf_objects_keep_their_own_colours_on_a_cloth_table() -> None:
    """With the EGL renderer and a cloth on the table, PyBullet gave each random_urdf loaded
    after the first that first one's material colour: own colours come from a client of their
    own (objects.own_colours), so each object is drawn in its URDF's colour on any table."""
    import os

    import pybullet as p
    import pybullet_data

    drawn = in_fresh_process(_own_colour_pixels)  # a process of its own: one EGL context each
    if drawn is None:
        pytest.skip("EGL is not available here")
    names = {name for name, _ in drawn}
    assert len(names) == 3  # three different objects
    client = p.connect(p.DIRECT)
    try:
        for name, pixel in drawn:
            body = p.loadURDF(os.path.join(pybullet_data.getDataPath(), name),
                              physicsClientId=client)
            rgba = p.getVisualShapeData(body, physicsClientId=client)[0][7]
            own = np.array(rgba[:3]) * 255
            # the object's centre pixel is its URDF colour, shaded (lit from above)
            assert np.abs(pixel / max(pixel.max(), 1) - own / own.max()).max() < 0.15, name
    finally:
        p.disconnect(client)
