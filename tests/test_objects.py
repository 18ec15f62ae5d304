"""Objects as data: every source loads, sets split cleanly, labels are the object's centre."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from retinakit.errors import ConfigError
from retinakit.sim import HandEyeConfig, ThresholdLocator, make_env
from retinakit.sim.objects import (
    MAX_EXTENT,
    SET_EXTENT,
    SETS,
    check_objects,
    draw_primitive,
    parse_objects,
    random_urdf_split,
)
from retinakit_cli.main import app
from tests.conftest_sim import SMALL, centring_action, closing

runner = CliRunner()
GREEN = (0.0, 1.0, 0.0)
#: OpenCV HSV range of the pure green above.
GREEN_HSV = ((50, 150, 50), (70, 255, 255))


def write_box_obj(path: Path, size=(0.06, 0.04, 0.01)) -> Path:
    """A closed box mesh (OBJ) centred on the origin."""
    hx, hy, hz = (s / 2 for s in size)
    corners = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners]
    lines += [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_urdf(path: Path, mesh: Path) -> Path:
    path.write_text(f"""<robot name="box"><link name="base">
  <visual><geometry><mesh filename="{mesh.name}"/></geometry></visual>
  <collision><geometry><mesh filename="{mesh.name}"/></geometry></collision>
</link></robot>
""")
    return path


def test_random_urdf_split_is_80_20_and_never_overlaps() -> None:
    train, test = set(random_urdf_split("train")), set(random_urdf_split("test"))
    assert len(train) == 800 and len(test) == 200 and not train & test
    assert train | test == set(random_urdf_split("all")) == set(range(1000))
    rng = np.random.default_rng(0)
    for name, allowed in (("random-train", train), ("random-test", test)):
        source = parse_objects(name)
        drawn = {int(source.draw(rng).name.split("/")[1]) for _ in range(200)}
        assert drawn <= allowed and len(drawn) > 100


def test_primitives_are_2_to_12_cm_of_every_shape() -> None:
    rng = np.random.default_rng(1)
    draws = [draw_primitive(rng) for _ in range(400)]
    assert {d.shape for d in draws} == {"box", "cylinder", "sphere", "capsule"}
    for d in draws:
        assert all(0.02 <= x <= 0.12 for x in d.dims), d
    assert len({d.dims for d in draws}) == 400  # random proportions


@pytest.mark.parametrize("spec", [*SETS, "cube,duck", "sphere_small.urdf",
                                  "random_urdfs/017/017.urdf"])
def test_every_set_and_pybullet_data_path_spawns_in_view(spec: str) -> None:
    with closing(make_env(HandEyeConfig(object=spec))) as env:
        for seed in range(3):
            _, info = env.reset(seed=seed)
            assert info["in_view"] and info["object"]
            assert info["object_xyz"][2] > 0.625  # on the table top
            _, _, _, _, info = env.step(centring_action(info))
            assert info["centred"], (spec, info["object"])


def unrotated_size(env) -> np.ndarray:
    """The target's AABB size as loaded (yaw at spawn widens the world AABB)."""
    from retinakit.sim._bullet import p
    from retinakit.sim.objects import body_aabb

    body = env.scene.objects[0]
    p.resetBasePositionAndOrientation(body, [0, 0, 2], [0, 0, 0, 1], physicsClientId=env.client)
    lo, hi = body_aabb(body, env.client)
    return hi - lo


def test_set_members_are_scaled_into_range() -> None:
    with closing(make_env(HandEyeConfig(object="random"))) as env:
        for seed in range(12):
            env.reset(seed=seed)
            extent = float(np.max(unrotated_size(env)))
            assert SET_EXTENT[0] - 1e-3 <= extent <= SET_EXTENT[1] + 1e-3


@pytest.mark.parametrize("kind", ["obj", "urdf"])
def test_files_load_and_the_oracle_is_the_objects_centre(kind: str, tmp_path: Path) -> None:
    """A flat green box from a mesh file (OBJ, or a URDF path naming it): after a centring
    move its colour centroid is the image centre, where the oracle says it is."""
    mesh = write_box_obj(tmp_path / "box.obj")
    spec = str(mesh if kind == "obj" else write_urdf(tmp_path / "box.urdf", mesh))
    cfg = HandEyeConfig(object=spec, colour=GREEN, renderer="tiny", **SMALL)
    locator = ThresholdLocator(*GREEN_HSV)
    with closing(make_env(cfg)) as env:
        for seed in range(3):
            _, info = env.reset(seed=seed)
            for _ in range(2):  # the reset's view, then the centred one
                seen = locator.locate(env.render_camera())
                assert locator.found
                error_px = np.abs(seen - info["oracle_uv"]) * np.array([80, 50])
                assert np.all(error_px < 1.5), (seen, info["oracle_uv"])
                _, _, _, _, info = env.step(centring_action(info))
            assert np.all(np.abs(info["oracle_uv"]) < 0.02)


def test_object_scale_applies_to_files(tmp_path: Path) -> None:
    mesh = write_box_obj(tmp_path / "box.obj", size=(0.1, 0.1, 0.1))
    for scale in (1.0, 0.5):
        with closing(make_env(HandEyeConfig(object=str(mesh), object_scale=scale))) as env:
            env.reset(seed=0)
            # PyBullet pads mesh collision AABBs by a 2 mm margin on each side
            np.testing.assert_allclose(unrotated_size(env), 0.1 * scale + 0.004, atol=1e-3)


def test_refused_objects_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"soccerball.urdf is 1.00 x 1.00 x 1.00 m, too large "
                                          rf"for the camera's view \(at most {MAX_EXTENT:.2f} m"):
        check_objects("soccerball.urdf")
    check_objects("soccerball.urdf", scale=0.1)  # scaled down, it fits
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link>")
    with pytest.raises(ConfigError, match="broken.urdf does not load in PyBullet"):
        check_objects(str(broken))
    with pytest.raises(ConfigError, match="expected a .urdf, .obj or .stl file"):
        parse_objects(str(write_box_obj(tmp_path / "box.txt")))
    with pytest.raises(ConfigError, match="object 'kettle': no such file"):
        HandEyeConfig(object="kettle")
    with pytest.raises(ConfigError, match="randomise objects draws the target from a set"):
        _ = HandEyeConfig(object="duck", randomise=("objects",)).object_spec


@pytest.mark.parametrize("args, text", [
    (["--object", "soccerball.urdf"], "too large for the camera's view"),
    (["--object", "kettle"], "object 'kettle': no such file"),
    (["--randomise", "fog"], "randomise: expected factors among objects, colours, table, light"),
    (["--table", "lino"],
     "table: expected default, train, test, procedural, textured, cluttered, a texture name"),
    (["--colour", "1,2"], "colour: expected R,G,B"),
])
def test_collect_refuses_bad_scenes_in_one_line(args: list[str], text: str, tmp_path: Path):
    out = tmp_path / "x.h5"
    result = runner.invoke(app, ["collect", "--n", "2", "--width", "32", "--height", "20",
                                 "--out", str(out), *args])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], result.output
    assert not out.exists() and not Path(f"{out}.partial").exists()
