"""Moving targets (retinakit.sim.motion and the environment's object_motion)."""

from __future__ import annotations

from contextlib import closing

import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim import HandEyeConfig, make_env
from retinakit.sim.motion import MOTIONS, draw_path, fold


def test_fold_reflects_into_the_interval():
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    got = fold(np.array([[0.25, 0.5], [1.25, 1.5], [2.5, -3.5], [-0.25, 5.0]]), lo, hi)
    np.testing.assert_allclose(got, [[0.25, 0.5], [0.75, 0.5], [0.5, 0.5], [0.25, 1.0]])


def test_circle_path_is_a_circle_at_the_speed():
    rng = np.random.default_rng(3)
    path = draw_path("circle", np.array([0.4, 0.0]), 0.05, (0.30, 0.50, -0.20, 0.20), rng,
                     radius=0.05)
    points = np.array([path.advance(0.04) for _ in range(50)])
    np.testing.assert_allclose(np.linalg.norm(points - path.centre, axis=1), 0.05, atol=1e-12)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)  # chords of 0.002 m arcs
    np.testing.assert_allclose(steps, 2 * 0.05 * np.sin(0.002 / 0.05 / 2), rtol=1e-9)


def _run(config: HandEyeConfig, seed: int, steps: int):
    """Zero actions (the end effector stays while the target stays inside the clamp); the
    target's (x, y) and oracle (u, v) after each step, and the path."""
    with closing(make_env(config)) as env:
        _, info = env.reset(seed=seed)
        base = env.unwrapped
        xy, uv, projected = [info["object_xyz"][:2]], [info["oracle_uv"]], []
        for _ in range(steps):
            _, _, _, _, info = env.step(np.zeros(2, np.float32))
            xy.append(info["object_xyz"][:2])
            uv.append(info["oracle_uv"])
            projected.append(base.camera.project(base.scene.target_centre))
        return np.array(xy), np.array(uv), np.array(projected), base.object_path


@pytest.mark.parametrize("kind", ["linear", "circle"])
def test_moving_target_follows_its_analytic_path(kind):
    dt, speed, steps = 0.1, 0.5, 12  # fast enough that the linear path bounces
    cfg = HandEyeConfig(object_motion=kind, object_speed=speed, dt=dt, max_episode_steps=steps)
    xy, uv, projected, path = _run(cfg, seed=5, steps=steps)
    t = np.arange(steps + 1) * dt
    if kind == "linear":
        lo, hi = path.lo, path.hi
        expected = path.start + np.outer(t, path.direction * speed)
        for _ in range(4):  # mirror off the walls by hand
            expected = np.where(expected > hi, 2 * hi - expected, expected)
            expected = np.where(expected < lo, 2 * lo - expected, expected)
        assert np.any(np.outer(t, path.direction * speed) + path.start > hi) or np.any(
            np.outer(t, path.direction * speed) + path.start < lo)  # it did bounce
    else:
        angle = path.phase + path.omega * t
        expected = path.centre + path.radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        assert abs(path.omega) == pytest.approx(speed / path.radius)
    np.testing.assert_allclose(xy, expected, atol=1e-6)
    # the oracle is the projection of where the target is now
    np.testing.assert_allclose(uv[1:], projected, atol=1e-6)
    assert np.all(np.abs(np.diff(uv, axis=0)).sum(axis=1) > 0)  # and (u, v) moves


def test_same_seed_same_trace_and_static_draws_nothing():
    cfg = HandEyeConfig(object_motion="random-walk", object_speed=0.1, max_episode_steps=8)
    a = _run(cfg, seed=11, steps=8)
    b = _run(cfg, seed=11, steps=8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.allclose(a[0][0], a[0][-1])
    # a static target with any speed gives exactly the default environment's episode
    static = _run(HandEyeConfig(max_episode_steps=3), seed=11, steps=3)
    fast_static = _run(HandEyeConfig(object_speed=1.0, dt=0.5, max_episode_steps=3), seed=11,
                       steps=3)
    np.testing.assert_array_equal(static[0], fast_static[0])
    np.testing.assert_array_equal(static[1], fast_static[1])
    assert static[3] is None and np.ptp(static[0], axis=0).max() == 0


def test_clamp_follows_the_moving_target():
    cfg = HandEyeConfig(object_motion="linear", object_speed=2.0, dt=0.1, max_episode_steps=6)
    with closing(make_env(cfg)) as env:
        env.reset(seed=2)
        for _ in range(6):
            _, reward, _, _, info = env.step(np.array([1.0, 1.0], np.float32))
            offset = np.abs(info["target_xy"] - info["object_xyz"][:2])
            assert np.all(offset <= np.asarray(cfg.action_scale) + 1e-6)
            assert reward == pytest.approx(-np.abs(np.clip(info["oracle_uv"], -1, 1)).sum())


@pytest.mark.parametrize("field,value,words", [
    ("object_motion", "zigzag", "object_motion: expected one of " + ", ".join(MOTIONS)),
    ("object_speed", -0.1, "object_speed: expected a speed >= 0 m/s, found -0.1"),
    ("dt", 0.0, "dt: expected a control period > 0 s"),
])
def test_bad_motion_options_are_one_line_errors(field, value, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(")) as err:
        HandEyeConfig(**{field: value})
    assert "\n" not in str(err.value)
