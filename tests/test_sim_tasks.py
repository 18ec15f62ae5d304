"""The task variants (retinakit.sim.tasks): look-alike distractors, small cubes, their presets."""

from __future__ import annotations

from contextlib import closing

import gymnasium as gym
import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.sim import TASK_IDS, TASKS, HandEyeConfig, make_env, task_config
from retinakit.sim.objects import pixels_across

#: The study's camera: the marks and small cubes are sized for it.
CAMERA = {"width": 320, "height": 200, "renderer": "tiny"}


def _pixel(env, xyz) -> tuple[int, int]:
    u, v = env.camera.project(np.asarray(xyz, dtype=np.float64))
    w, h = env.config.width, env.config.height
    return int(round((u + 1) * w / 2 - 0.5)), int(round((v + 1) * h / 2 - 0.5))


def test_lookalike_places_distractors_and_labels_the_marked_target():
    """Three look-alike cubes beside the target, 12 cm or more apart; the label is the
    target's, and only the target shows the checker (light and dark pixels on its top) while
    each distractor's mark is a plain grey of about the same mean."""
    config = task_config(HandEyeConfig(**CAMERA), "lookalike")
    assert config.distractors == 3
    with closing(make_env(config)) as env:
        _, info = env.reset(seed=11)
        xyz = info["objects_xyz"]
        assert xyz.shape == (4, 3)
        apart = [np.linalg.norm(xyz[i, :2] - xyz[j, :2]) for i in range(4) for j in range(i)]
        assert min(apart) >= 0.12 - 1e-6
        np.testing.assert_allclose(info["oracle_uv"], env.camera.project(xyz[0]), atol=1e-5)
        np.testing.assert_allclose(info["object_xyz"], xyz[0])
        image = env.render_camera().astype(np.float64)
        in_view = [i for i in range(4) if np.all(np.abs(env.camera.project(xyz[i])) < 0.9)]
        assert 0 in in_view and len(in_view) >= 2
        top = np.array([0.0, 0.0, 0.025])  # the 5 cm cube's top face, where the marks lie
        spreads, means = [], []
        for i in in_view:
            x, y = _pixel(env, xyz[i] + top)
            patch = image[y - 2:y + 3, x - 2:x + 3].mean(axis=2)
            spreads.append(patch.max() - patch.min())
            means.append(patch.mean())
        assert spreads[0] > 120  # the checker: near-white and near-black cells
        assert max(spreads[1:]) < 60  # plain grey marks
        assert all(abs(m - means[0]) < 60 for m in means[1:])  # alike when blurred


def test_small_task_draws_cubes_a_few_pixels_across():
    """The small task's cube is 1.2-3 cm, a few pixels across at 320x200, named by its side in
    labels/object; its blue blob in the image is about that size."""
    with closing(gym.make(TASK_IDS["small"], **CAMERA)) as env:
        sides = []
        for seed in range(3):
            _, info = env.reset(seed=seed)
            name = info["object"]
            assert name.startswith("cube ")
            side = float(name.split()[1])
            lo, hi = TASKS["small"]["cube_sizes"]
            assert lo <= side <= hi
            px = pixels_across(side, env.unwrapped.config)
            assert 2.5 < px < 10
            image = env.unwrapped.render_camera().astype(int)
            blue = (image[..., 2] > 120) & (image[..., 0] < 60) & (image[..., 1] < 60)
            assert 0.3 * px**2 < blue.sum() < 3 * px**2 + 10
            sides.append(side)
        assert len(set(sides)) == 3  # drawn per episode


def test_task_presets_and_refusals():
    """Every variant is registered with its preset; a task never overrides an option set
    otherwise, and an unknown task or a sized non-cube is one line."""
    assert set(TASK_IDS) == set(TASKS) - {"paper"}
    assert task_config(HandEyeConfig(), "paper") == HandEyeConfig()
    clutter = task_config(HandEyeConfig(), "clutter")
    assert clutter.table == "cluttered" and clutter.randomise == ("light",)
    assert task_config(HandEyeConfig(table="cluttered"), "clutter").table == "cluttered"
    with pytest.raises(ConfigError, match="task 'clutter' sets table"):
        task_config(HandEyeConfig(table="wood-1"), "clutter")
    with pytest.raises(ConfigError, match="task: expected one of paper, small"):
        task_config(HandEyeConfig(), "tiny")
    with pytest.raises(ConfigError, match="cube_sizes: sizes the cube only"):
        HandEyeConfig(object="duck", cube_sizes=(0.01, 0.02))
    with pytest.raises(ConfigError, match="distractors: expected an integer 0-3"):
        HandEyeConfig(distractors=5)


def test_collect_and_evaluate_take_the_task():
    """collect's and evaluate's configs put the task's preset into the scene."""
    from retinakit.agent.evaluate import EvaluateAgentConfig
    from retinakit.data.collect import CollectConfig, sim_config

    assert sim_config(CollectConfig(task="lookalike", width=320, height=200)).distractors == 3
    assert sim_config(CollectConfig(task="small")).cube_sizes == TASKS["small"]["cube_sizes"]
    scene = EvaluateAgentConfig(agent="a.h5", task="clutter").scene_config("cube")
    assert scene.table == "cluttered"
