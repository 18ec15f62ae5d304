"""The hand-eye environment: Gymnasium/SB3 contracts, determinism, the clamp, moves, options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from retinakit.errors import ConfigError
from retinakit.sim import ENV_ID, HandEyeConfig, HandEyeEnv, make_env
from tests.conftest_sim import SMALL, centring_action, closing, run_with_renderer


def test_gymnasium_check_env_dynamics() -> None:
    with closing(gym.make(ENV_ID)) as env:
        check_env(env.unwrapped)


def test_gymnasium_check_env_image() -> None:
    with closing(gym.make(ENV_ID, observation="image", renderer="tiny", **SMALL)) as env:
        check_env(env.unwrapped)


def test_sb3_check_env_both_observations() -> None:
    with closing(make_env(HandEyeConfig())) as env:
        sb3_check_env(env, warn=True)
    with closing(make_env(HandEyeConfig(observation="image", renderer="tiny", **SMALL))) as env:
        sb3_check_env(env, warn=True)


def test_spaces_and_info() -> None:
    with closing(gym.make(ENV_ID, max_episode_steps=3)) as env:
        assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
        obs, info = env.reset(seed=0)
        assert obs.shape == (4,) and obs.dtype == np.float32
        assert set(info) >= {"oracle_uv", "object_xyz", "ee_xy", "centred", "in_view",
                             "renderer", "ik_error"}
        assert info["renderer"] == "none"  # dynamics + oracle never renders
        np.testing.assert_array_equal(obs[:2], info["oracle_uv"])
        np.testing.assert_array_equal(obs[2:], info["ee_xy"])
        truncated = [env.step(np.zeros(2, np.float32))[3] for _ in range(3)]
        assert truncated == [False, False, True]
    with closing(make_env(HandEyeConfig(observation="image", renderer="tiny", **SMALL))) as env:
        obs, info = env.reset(seed=0)
        assert obs["image"].shape == (100, 160, 3) and obs["image"].dtype == np.uint8
        assert obs["ee_xy"].shape == (2,) and obs["ee_xy"].dtype == np.float32
        assert info["renderer"] == "tiny"


def test_reward_is_minus_abs_oracle_after_move() -> None:
    with closing(make_env()) as env:
        env.reset(seed=4)
        for action in ([0.3, -0.2], [-1.0, 1.0], [0.0, 0.0]):
            _, reward, terminated, _, info = env.step(np.array(action, np.float32))
            assert reward == pytest.approx(-np.abs(info["oracle_uv"]).sum(), abs=1e-6)
            assert not terminated
            np.testing.assert_allclose(info["oracle_uv"], env.oracle_uv())


def test_same_seed_same_observations_and_images() -> None:
    cfg = HandEyeConfig(observation="image", renderer="tiny", width=80, height=50)
    with closing(make_env(cfg)) as a, closing(make_env(cfg)) as b:
        oa, ia = a.reset(seed=123)
        ob, ib = b.reset(seed=123)
        actions = np.random.default_rng(0).uniform(-1, 1, (4, 2)).astype(np.float32)
        for action in actions:
            np.testing.assert_array_equal(oa["image"], ob["image"])
            np.testing.assert_array_equal(oa["ee_xy"], ob["ee_xy"])
            np.testing.assert_array_equal(ia["object_xyz"], ib["object_xyz"])
            oa, _, _, _, ia = a.step(action)
            ob, _, _, _, ib = b.step(action)
        oc, ic = b.reset(seed=124)
        assert not np.array_equal(ic["object_xyz"], ia["object_xyz"])


def test_dynamics_determinism_and_history_independence() -> None:
    """Teleport IK depends on the target only: a reset gives the same start whatever came
    before."""
    with closing(make_env()) as a, closing(make_env()) as b:
        first, _ = a.reset(seed=9)
        for _ in range(7):
            b.reset()
            b.step(b.action_space.sample())
        again, _ = b.reset(seed=9)
        np.testing.assert_array_equal(first, again)


def test_clamp_keeps_object_in_view() -> None:
    rng = np.random.default_rng(1)
    scale = np.array(HandEyeConfig().action_scale)
    with closing(make_env(HandEyeConfig(max_episode_steps=20))) as env:
        _, info = env.reset(seed=1)
        for i in range(400):
            # Many extreme actions: the corners of the action box push hardest.
            action = rng.choice([-1.0, 1.0], 2) if i % 2 else rng.uniform(-1, 1, 2)
            _, _, _, truncated, info = env.step(action.astype(np.float32))
            assert info["in_view"], (i, info)
            assert np.all(np.abs(info["oracle_uv"]) < 0.97)
            offset = np.abs(info["ee_xy"] - info["object_xyz"][:2])
            assert np.all(offset <= scale + 2e-3)
            assert info["ik_error"] < 2e-3
            if truncated:
                _, info = env.reset()


def test_one_move_centres_any_visible_object() -> None:
    with closing(make_env()) as env:
        for seed in range(12):
            _, info = env.reset(seed=seed)
            _, reward, _, _, info = env.step(centring_action(info))
            assert info["centred"], (seed, info["oracle_uv"])
            assert reward > -0.01


def test_unreachable_target_is_clamped_not_an_error() -> None:
    with closing(make_env()) as env:
        env.reset(seed=0)
        scene = env.scene
        lo, hi = env.config.reach
        for far in ([5.0, 0.0], [0.0, -5.0], [-3.0, 2.0], [0.0, 0.0]):
            xy = scene.clamp_target(np.array(far))
            centre = scene.target_centre[:2]
            assert np.all(np.abs(xy - centre) <= np.array(env.config.action_scale) + 1e-9)
            assert lo - 0.02 <= np.hypot(*xy) <= hi + 0.02


def test_simulate_motion_settles_near_target() -> None:
    with closing(make_env(HandEyeConfig(motion="simulate"))) as env:
        _, info = env.reset(seed=2)
        for action in ([0.5, 0.5], [-0.5, 0.2]):
            _, _, _, _, info = env.step(np.array(action, np.float32))
            assert info["ik_error"] < 0.01
            assert info["in_view"]
            np.testing.assert_allclose(info["ee_xy"], info["target_xy"], atol=0.01)


class CountingLocator:
    """A real locator object (the oracle plus a call counter), as a ResNet would plug in."""

    name = "counting"
    needs_image = True

    def __init__(self) -> None:
        self.calls = 0
        self.resets = 0
        self.shapes: list[tuple[int, ...]] = []

    def reset(self) -> None:
        self.resets += 1

    def locate(self, image: np.ndarray | None, env: HandEyeEnv) -> np.ndarray:
        self.calls += 1
        assert image is not None
        self.shapes.append(image.shape)
        return np.clip(env.oracle_uv(), -1, 1).astype(np.float32)


def test_locator_object_replaces_the_named_one() -> None:
    locator = CountingLocator()
    with closing(make_env(HandEyeConfig(renderer="tiny", **SMALL), locator=locator)) as env:
        obs, _ = env.reset(seed=0)
        env.step(np.zeros(2, np.float32))
        assert env.locator is locator
        assert (locator.calls, locator.resets) == (2, 1)
        assert locator.shapes == [(100, 160, 3)] * 2
        assert env.renderer == "tiny"


def test_render_camera_in_dynamics_mode() -> None:
    with closing(make_env(HandEyeConfig(renderer="tiny", **SMALL))) as env:
        env.reset(seed=0)
        image = env.render_camera()
        assert image.shape == (100, 160, 3) and image.dtype == np.uint8
        assert env.renderer == "tiny"


@pytest.mark.parametrize("kwargs", [
    {"object": "duck"}, {"object": "teddy"}, {"object": "random"},
    {"second_object": "cube", "colour": (0.0, 1.0, 0.0)},
])
def test_other_objects_spawn_in_view(kwargs: dict) -> None:
    with closing(make_env(HandEyeConfig(**kwargs))) as env:
        _, info = env.reset(seed=3)
        assert info["in_view"]
        assert info["object_xyz"][2] > 0.625  # on the table top
        _, _, _, _, info = env.step(centring_action(info))
        assert info["centred"]


@pytest.mark.parametrize("kwargs, text", [
    ({"observation": "pixels"}, "observation: expected one of dynamics, image, found 'pixels'"),
    ({"renderer": "opengl"}, "renderer: expected one of auto, egl, tiny"),
    ({"motion": "fly"}, "motion: expected one of teleport, simulate"),
    ({"object": "sphere"}, "object 'sphere': no such file (as a path or in pybullet_data)"),
    ({"width": 0}, "width: expected an integer >= 8, found 0"),
    ({"max_episode_steps": 0}, "max_episode_steps: expected an integer >= 1"),
    ({"arm_mesh": "cad"}, "arm_mesh: expected one of collision, visual, found 'cad'"),
])
def test_bad_config_is_a_one_line_error(kwargs: dict, text: str) -> None:
    with pytest.raises(ConfigError) as err:
        HandEyeConfig(**kwargs)
    assert text in str(err.value) and "\n" not in str(err.value)


def test_unknown_locator_name() -> None:
    with pytest.raises(ConfigError, match="locator: expected one of oracle, threshold"):
        make_env(HandEyeConfig(locator="resnet"))


def _state_only_case(renderer: str) -> bool:
    first = {}
    for observation in ("image", "dynamics"):
        cfg = HandEyeConfig(observation=observation, renderer=renderer, width=96, height=60)
        with closing(make_env(cfg)) as env:
            env.reset(seed=5)
            image = env.render_camera()
            if env.renderer != renderer:
                return False
            for _ in range(3):
                env.step(env.action_space.sample())
            env.reset(seed=5)
            np.testing.assert_array_equal(env.render_camera(), image)
            first[observation] = image
    np.testing.assert_array_equal(first["image"], first["dynamics"])
    return True


def test_egl_images_depend_on_state_only() -> None:
    """EGL's first frames lack shadows; the camera warms up so that the same state gives the
    same image first or later, in image mode (plugin before the scene) and in dynamics mode
    (plugin loaded on the first render_camera(), scene reloaded)."""
    run_with_renderer(_state_only_case, "egl")


def test_low_poly_arm_draws_nearly_the_same_images() -> None:
    """The camera sees the arm by its shadow: the low-poly arm changes only a shadow's edge."""
    from retinakit.sim.scene import arm_urdf

    text = open(arm_urdf("collision")).read()
    assert "meshes/visual/" not in text and "meshes/collision/link6.obj" in text
    images = {}
    for arm_mesh in ("collision", "visual"):
        cfg = HandEyeConfig(renderer="tiny", arm_mesh=arm_mesh, **SMALL)
        with closing(make_env(cfg)) as env:
            env.reset(seed=1)
            images[arm_mesh] = env.render_camera().astype(int)
    changed = np.abs(images["collision"] - images["visual"]).sum(-1) > 0
    assert 0 < changed.mean() < 0.05
