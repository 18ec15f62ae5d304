"""Tests of agent evaluation (Table V protocol, metrics, video, locators) and `evaluate AGENT`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.agent import (
    EpisodeRecord,
    EvaluateAgentConfig,
    evaluate_agent,
    load,
    train_agent,
    write_agent_evaluation,
)
from retinakit.agent.evaluate import (
    DEFAULT_EVAL_SEED,
    episode_frames,
    summarise,
    two_object_measures,
)
from retinakit.artifacts import open_artifact, read_info
from retinakit.errors import ConfigError
from retinakit.video import mark_camera, read_video
from retinakit_cli.main import app
from tests.test_agent_train import TINY, build_tiny_vision, tiny_config

torch.set_num_threads(1)
runner = CliRunner()


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("agent_eval") / "agent.h5"
    train_agent(tiny_config(steps=300, eval_every=300, eval_episodes=2), out, show_progress=False)
    return out


@pytest.fixture(scope="module")
def tiny_vision(tmp_path_factory) -> Path:
    return build_tiny_vision(tmp_path_factory.mktemp("agent_eval_vision"), n_images=32)


def _record(rewards, uvs, centred) -> EpisodeRecord:
    return EpisodeRecord(
        float(np.sum(rewards)),
        list(rewards),
        [np.array(uv, np.float32) for uv in uvs],
        list(centred),
        [np.zeros(2, np.float32)] * len(rewards),
    )


def test_summarise_is_exact():
    records = [
        _record([-0.5, -0.02, -0.01], [(0.3, 0.2), (0.01, 0.01), (0.0, 0.01)], [False, True, True]),
        _record([-1.0, -0.6, -0.5], [(0.5, 0.5), (0.3, 0.3), (0.25, -0.25)], [False] * 3),
        _record([-0.04, -0.04, -0.04], [(0.02, 0.02)] * 3, [True] * 3),
    ]
    m = summarise(records, image_size=(200, 100))
    rewards = np.array([-0.53, -2.1, -0.12])
    assert m["episodes"] == 3 and m["steps"] == 3
    assert m["mean_reward"] == pytest.approx(rewards.mean())
    assert m["std_reward"] == pytest.approx(rewards.std())
    assert m["success_rate"] == pytest.approx(2 / 3)
    assert m["mean_moves_needed"] == pytest.approx((2 + 1) / 2)  # successful episodes only
    px = [np.hypot(0.0, 0.01 * 50), np.hypot(0.25 * 100, 0.25 * 50), np.hypot(2.0, 1.0)]
    assert m["final_error_px_mean"] == pytest.approx(np.mean(px), rel=1e-5)
    assert m["final_error_px_median"] == pytest.approx(np.median(px), rel=1e-5)
    assert records[1].moves_needed == 0 and not records[1].success
    assert m["mean_reward_by_step"] == pytest.approx([-1.54 / 3, -0.66 / 3, -0.55 / 3])
    assert "locator_error_uv_start" not in m  # no seen (u, v) recorded: not a dynamics state


def test_summarise_measures_the_locator_on_the_states_visited():
    record = _record([-0.5, -0.02], [(0.3, 0.2), (0.01, 0.01)], [False, True])
    record.start_uv = np.array([0.9, -1.4], np.float32)  # the locator sees it clipped to -1
    record.seen_uv = [np.array(uv, np.float32) for uv in [(0.8, -1.0), (0.3, 0.1), (0.0, 0.0)]]
    m = summarise([record], image_size=(200, 100))
    assert m["locator_error_uv_start"] == pytest.approx(0.1)
    assert m["locator_error_uv_after_moves"] == pytest.approx((0.1 + 0.02) / 2)


def test_evaluate_by_the_paper_protocol_and_write_the_artifact(agent, tmp_path):
    cfg = EvaluateAgentConfig(agent=str(agent), episodes=12, steps=5, seed=7)
    result = evaluate_agent(cfg, show_progress=False)
    m = result.metrics
    assert result.episode_rewards.shape == (12,) and m["episodes"] == 12 and m["steps"] == 5
    assert m["mean_reward"] == pytest.approx(
        float(result.episode_rewards.astype(np.float64).mean()), abs=1e-6
    )
    assert all(len(r.rewards) == 5 for r in result.records)
    # success = centred (|u|, |v| < 0.05 by the oracle) after the last step
    np.testing.assert_array_equal(result.success, np.all(np.abs(result.final_uv) < 0.05, axis=1))
    assert set(result.moves_needed.tolist()) <= set(range(6))
    assert np.all(result.moves_needed[result.success] >= 1)
    np.testing.assert_allclose(
        result.final_error_px,
        np.hypot(result.final_uv[:, 0] * 640, result.final_uv[:, 1] * 400),
        rtol=1e-5,
    )
    assert m["locator"] == "oracle" and m["state"] == "dynamics"
    again = evaluate_agent(cfg, show_progress=False)  # same seed, same episodes
    np.testing.assert_array_equal(again.episode_rewards, result.episode_rewards)

    out = write_agent_evaluation(cfg, result, tmp_path / "eval.h5")
    info = read_info(out, "evaluation")
    assert [p["kind"] for p in info.parents] == ["agent"]
    with open_artifact(out, "evaluation") as fh:
        np.testing.assert_array_equal(fh["episode_rewards"][()], result.episode_rewards)
        assert fh["success"].shape == (12,) and fh["final_uv"].shape == (12, 2)
        assert json.loads(fh.attrs["metrics"])["mean_reward"] == pytest.approx(m["mean_reward"])
        assert fh.attrs["subject"] == "agent"
        step_rewards, step_uv, seen = fh["step_rewards"][()], fh["step_uv"][()], fh["seen_uv"][()]
    assert step_rewards.shape == (12, 5) and step_uv.shape == seen.shape == (12, 6, 2)
    # the reward of a step is -(|u| + |v|) of the state it reaches
    np.testing.assert_allclose(step_rewards, -np.abs(step_uv[:, 1:]).sum(axis=2), atol=1e-6)
    np.testing.assert_allclose(step_rewards.sum(axis=1), result.episode_rewards, atol=1e-5)
    np.testing.assert_array_equal(step_uv[:, -1], result.final_uv)
    # the oracle locator is the oracle: the agent saw exactly the (clipped) truth
    np.testing.assert_allclose(seen, np.clip(step_uv, -1, 1), atol=1e-6)
    assert m["locator_error_uv_after_moves"] == pytest.approx(0.0, abs=1e-6)


def test_evaluation_written_as_it_goes_resumes_to_the_same_file(agent, tmp_path, monkeypatch):
    """``evaluate_agent(out=...)`` writes the file ``write_agent_evaluation`` writes; stopped
    after its first range of episodes, ``resume=True`` runs only the rest (and episode 1 again
    for the video) and writes the same file."""
    import retinakit.agent.evaluate as evaluate_module
    from tests.kill_harness import assert_same_artifact

    cfg = EvaluateAgentConfig(agent=str(agent), episodes=8, steps=3, seed=7,
                              object="cube,primitives", video=str(tmp_path / "video.png"))
    whole = evaluate_agent(cfg, show_progress=False)
    written = write_agent_evaluation(cfg, whole, tmp_path / "whole" / "eval.h5")
    original, ran = evaluate_module._eval_task, []

    def stop_after_one_range(state, item):
        if ran:
            raise KeyboardInterrupt
        ran.append(item)
        return original(state, item)

    monkeypatch.setattr(evaluate_module, "_eval_task", stop_after_one_range)
    out = tmp_path / "cut" / "eval.h5"
    with pytest.raises(KeyboardInterrupt):
        evaluate_agent(cfg, show_progress=False, out=out)
    (tmp_path / "video.png").unlink()

    def count(state, item):
        ran.append(item)
        return original(state, item)

    monkeypatch.setattr(evaluate_module, "_eval_task", count)
    resumed = evaluate_agent(cfg, show_progress=False, out=out, resume=True)
    assert ran == [(0, 0, 5), (0, 0, 1), (0, 5, 8), (1, 0, 5), (1, 5, 8)]
    def same(a, b):  # NaN (no successful episode) is NaN
        return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)

    assert same(resumed.metrics, whole.metrics) and (tmp_path / "video.png").exists()
    assert_same_artifact(written, written.parent, out, out.parent)
    # the per-episode rows it kept while running are gone from the file, not left as free space
    assert out.stat().st_size < 2 * written.stat().st_size
    again = evaluate_agent(cfg, show_progress=False, out=out, resume=True)  # finished: read back
    assert same(again.metrics, whole.metrics) and ran[-1] == (1, 5, 8)


def test_episode_frames_mark_the_truth_and_what_the_locator_saw():
    # 2 frames of 120x90 grey: the truth (red dot) from start_uv then uv; the locator's
    # (u, v) (yellow ring, radius 4) from seen_uv, only when asked for.
    grey = np.full((90, 120, 3), 128, np.uint8)
    record = _record([-0.3], [(0.5, -0.5)], [False])
    record.frames = [grey, grey]
    record.start_uv = np.array([-0.5, 0.5], np.float32)
    record.seen_uv = [np.array([0.0, -0.5], np.float32), np.array([-0.5, 0.0], np.float32)]
    frames = episode_frames(record, show_seen=True, index=3)
    assert [(f.episode, f.step, f.steps) for f in frames] == [(3, 0, 1), (3, 1, 1)]
    assert frames[0].reward is None and frames[1].reward == pytest.approx(-0.3)
    first, second = (mark_camera(f.image, f.true_uv, f.seen_uv) for f in frames)

    def red(px) -> bool:
        return px[0] > 180 and px[1] < 90 and px[2] < 90

    def yellow(px) -> bool:  # anti-aliased: near (255, 220, 0)
        return px[0] > 180 and px[1] > 160 and px[2] < 90

    assert red(first[67, 30]) and red(second[22, 90])  # (-0.5, 0.5) -> x 30, y 67 and back
    assert yellow(first[22, 56]) and yellow(first[22, 64])  # ring of (0, -0.5), radius 4
    assert yellow(second[45, 34])  # ring of (-0.5, 0) -> x 30, y 45
    assert (first[22, 60] == 128).all()  # the ring is hollow
    plain = episode_frames(record, show_seen=False)
    assert all(f.seen_uv is None for f in plain)
    marked = mark_camera(plain[0].image, plain[0].true_uv, None)
    assert not any(yellow(px) for px in marked.reshape(-1, 3))
    assert (grey == 128).all()  # the recorded frames are not drawn on


def test_video_and_strip_of_the_first_episodes(agent, tmp_path):
    strip = tmp_path / "episode.png"
    cfg = EvaluateAgentConfig(
        agent=str(agent), episodes=1, steps=3, width=TINY[0], height=TINY[1], video=str(strip)
    )
    result = evaluate_agent(cfg, show_progress=False)
    assert result.video == strip
    image = cv2.imread(str(strip))
    # reset + 3 steps in columns 4 px apart, each the camera above cortical and back-projected
    assert image.shape[1] == 4 * TINY[0] + 3 * 4 and image.shape[0] > 2 * TINY[1]
    movie = tmp_path / "episode.mp4"
    evaluate_agent(
        EvaluateAgentConfig(
            agent=str(agent), episodes=3, steps=3, width=TINY[0], height=TINY[1],
            video=str(movie), video_episodes=2,
        ),
        show_progress=False,
    )
    frames, meta = read_video(movie)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert len(frames) == 2 * 4  # two episodes of a reset and 3 steps
    h, w = frames[0].shape[:2]
    assert h % 2 == 0 and w % 2 == 0 and w > 3 * TINY[0]  # camera, cortical, back-projected
    assert not np.array_equal(frames[0], frames[1])  # the agent moved the camera


def _replay(record, seed: int, locate=None, with_env: bool = False,
            **scene) -> tuple[list, list, dict]:
    """An episode replayed in an oracle environment (same scene, seed and actions): the (u, v)
    ``locate(image)`` (``locate(image, env)`` when ``with_env``) gives on each of its frames
    (what the agent must have been given), the oracle's (u, v) after each step and the last
    step's info."""
    from retinakit.agent.states import env_config
    from retinakit.sim import make_env

    env = make_env(env_config("dynamics", "oracle", width=TINY[0], height=TINY[1],
                              episode_steps=len(record.actions), **scene))
    try:
        _, info = env.reset(seed=seed)

        def look() -> Any:
            image = env.unwrapped.render_camera()
            return locate(image, env.unwrapped) if with_env else locate(image)

        seen = [look()] if locate else []
        oracle = []
        for action in record.actions:
            _, _, _, _, info = env.step(action)
            oracle.append(info["oracle_uv"])
            if locate:
                seen.append(look())
    finally:
        env.close()
    return seen, oracle, info


def _assert_seen(result, locate, with_env: bool = False) -> None:
    """Every episode of an evaluation gave the agent what ``locate`` gives on its replay."""
    for i, record in enumerate(result.records):
        seen, _, _ = _replay(record, DEFAULT_EVAL_SEED + i, locate, with_env=with_env)
        np.testing.assert_allclose(np.array(record.seen_uv), np.array(seen), atol=1e-6)


def test_threshold_and_vision_locators_and_unseen_objects(agent, tiny_vision):
    from retinakit.agent.evaluate import seen_uv, step_uv
    from retinakit.sim.locators import ThresholdLocator
    from retinakit.vision import VisionLocator
    from retinakit.vision import load as load_vision

    small = dict(agent=str(agent), episodes=2, steps=2, width=TINY[0], height=TINY[1])
    threshold = evaluate_agent(
        EvaluateAgentConfig(locator="threshold", **small), show_progress=False
    )
    assert threshold.metrics["locator"] == "threshold"
    # the agent was given the colour threshold's (u, v) of every frame it saw ...
    for i, record in enumerate(threshold.records):
        locator = ThresholdLocator()
        locator.reset()
        seen, oracle, _ = _replay(record, DEFAULT_EVAL_SEED + i,
                                  lambda image, loc=locator: loc.locate(image))
        np.testing.assert_array_equal(np.array(record.seen_uv), np.array(seen))
        np.testing.assert_array_equal(np.array(record.uv), np.array(oracle))
    # ... and its error is measured against the oracle on those frames (L1, start frame)
    error = np.abs(seen_uv(threshold.records) - np.clip(step_uv(threshold.records), -1, 1))
    assert threshold.metrics["locator_error_uv_start"] == pytest.approx(
        float(error.sum(axis=-1)[:, 0].mean()), rel=1e-6)
    assert threshold.metrics["locator_error_uv_start"] > 0  # a threshold is not the oracle

    vision = evaluate_agent(
        EvaluateAgentConfig(locator="vision", vision=str(tiny_vision), **small), show_progress=False
    )
    assert vision.metrics["locator"] == "vision" and vision.episode_rewards.shape == (2,)
    model = load_vision(tiny_vision)
    for i, record in enumerate(vision.records):  # the ResNet's (u, v) of every frame seen
        seen, oracle, _ = _replay(
            record, DEFAULT_EVAL_SEED + i,
            lambda image: np.clip(model.predict_images(image), -1, 1)[0])
        np.testing.assert_array_equal(np.array(record.seen_uv), np.array(seen))
        np.testing.assert_array_equal(np.array(record.uv), np.array(oracle))
        assert record.reward == pytest.approx(-float(np.abs(np.array(oracle)).sum()), rel=1e-6)

    # several fixations: the agent sees the mean of the looks at every frame
    looking = evaluate_agent(
        EvaluateAgentConfig(locator="vision", vision=str(tiny_vision), fixations=9, **small),
        show_progress=False,
    )
    assert looking.metrics["fixations"] == 9 and vision.metrics["fixations"] == 1
    locator = VisionLocator(model, fixations=9)
    _assert_seen(looking, lambda image: np.clip(locator.looks(image).mean(axis=0), -1, 1))
    with pytest.raises(ConfigError, match="--fixations: only used with --locator vision"):
        evaluate_agent(EvaluateAgentConfig(locator="threshold", fixations=9, **small))

    # a stereo view: the network sees each frame with the table flattened around the object
    stereo = evaluate_agent(
        EvaluateAgentConfig(locator="vision", vision=str(tiny_vision), stereo=0.075, **small),
        show_progress=False,
    )
    assert stereo.metrics["stereo"] == 0.075 and vision.metrics["stereo"] == 0.0
    stereo_locator = VisionLocator(model, stereo=0.075)
    _assert_seen(stereo, lambda image, env: np.clip(stereo_locator.locate(image, env), -1, 1),
                 with_env=True)
    assert set(stereo_locator.timings) == {"retina", "network", "stereo"}
    with pytest.raises(ConfigError, match="needs the environment's camera"):
        stereo_locator.locate(np.zeros((TINY[1], TINY[0], 3), np.uint8), None)
    with pytest.raises(ConfigError, match="--stereo: only used with --locator vision"):
        evaluate_agent(EvaluateAgentConfig(locator="oracle", stereo=0.075, **small))

    duck = evaluate_agent(
        EvaluateAgentConfig(object="duck", second_object="cube", **small), show_progress=False
    )
    assert duck.metrics["object"] == "duck" and duck.metrics["second_object"] == "cube"
    apart, to_target = [], []
    for i, record in enumerate(duck.records):  # a duck was the target, a cube beside it
        assert record.final_info["object"] == "duck"
        _, oracle, info = _replay(record, DEFAULT_EVAL_SEED + i, obj="duck", second_object="cube")
        np.testing.assert_array_equal(np.array(record.uv), np.array(oracle))
        np.testing.assert_array_equal(record.final_info["objects_xyz"], info["objects_xyz"])
        assert record.final_info["objects_xyz"].shape == (2, 3)
        # the reward is the duck's: -(|u| + |v|) of the target's oracle (u, v)
        assert record.rewards == pytest.approx([-float(np.abs(uv).sum()) for uv in oracle])
        xy = info["objects_xyz"][:, :2].astype(np.float64)
        apart.append(100 * np.linalg.norm(xy[0] - xy[1]))
        to_target.append(100 * np.linalg.norm(info["ee_xy"] - xy[0]))
    two = duck.metrics["two_objects"]
    assert two["objects_apart_cm_mean"] == pytest.approx(np.mean(apart), rel=1e-5)
    assert two["distance_to_target_cm_mean"] == pytest.approx(np.mean(to_target), rel=1e-5)
    assert "two_objects" not in threshold.metrics  # one object: no such measures


def test_two_object_measures_are_exact():
    def record(ee, target, second):
        r = _record([-0.1], [(0.0, 0.0)], [True])
        r.final_info = {"ee_xy": np.array(ee, np.float32),
                        "objects_xyz": np.array([[*target, 0.6], [*second, 0.6]], np.float32)}
        return r

    # the view ends on the target, then on the midpoint of objects 0.2 m apart
    m = two_object_measures([record((0.4, 0.0), (0.4, 0.0), (0.4, 0.2)),
                             record((0.4, 0.1), (0.4, 0.0), (0.4, 0.2))])
    assert m["objects_apart_cm_mean"] == pytest.approx(20)
    assert m["distance_to_target_cm_mean"] == pytest.approx(5)
    assert m["distance_to_second_cm_mean"] == pytest.approx(15)
    assert m["distance_to_midpoint_cm_mean"] == pytest.approx(5)
    assert (m["nearest_target"], m["nearest_second"], m["nearest_midpoint"]) == (0.5, 0, 0.5)
    assert two_object_measures([_record([-0.1], [(0, 0)], [True])]) == {}


def test_object_groups_are_reported_apart_and_together(agent, tmp_path):
    cfg = EvaluateAgentConfig(agent=str(agent), object="cube,duck,random-test", episodes=3,
                              steps=2, table="0.2,0.6,0.2", second_object="primitives")
    result = evaluate_agent(cfg, show_progress=False)
    m = result.metrics
    assert m["episodes"] == 9 and [g["object"] for g in m["by_group"]] == cfg.groups
    assert [g["episodes"] for g in m["by_group"]] == [3, 3, 3]
    assert m["mean_reward"] == pytest.approx(np.mean([g["mean_reward"] for g in m["by_group"]]))
    assert set(m["two_objects"]) >= {"distance_to_target_cm_mean", "nearest_midpoint"}
    out = write_agent_evaluation(cfg, result, tmp_path / "groups.h5")
    with open_artifact(out, "evaluation") as fh:
        assert list(fh["group"][:]) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
        names = [n.decode() for n in fh["objects"][:]]
        assert names[:6] == ["cube"] * 3 + ["duck"] * 3 and names[6].startswith("random_urdfs/")
        assert int(names[6].split("/")[1]) % 5 == 0  # a test object
        assert fh["objects_xyz"].shape == (9, 2, 3) and fh["final_ee_xy"].shape == (9, 2)
        assert json.loads(fh.attrs["groups"]) == cfg.groups
    # each group runs the episode seeds a lone run of that object would
    duck = evaluate_agent(EvaluateAgentConfig(agent=str(agent), object="duck", episodes=3,
                                              steps=2, table="0.2,0.6,0.2",
                                              second_object="primitives"), show_progress=False)
    np.testing.assert_array_equal(result.episode_rewards[3:6], duck.episode_rewards)


def test_tables_drawn_from_a_set_are_reported_one_by_one(agent, tmp_path):
    cfg = EvaluateAgentConfig(agent=str(agent), object="cube,duck", episodes=6, steps=1,
                              table="test")
    result = evaluate_agent(cfg, show_progress=False)
    out = write_agent_evaluation(cfg, result, tmp_path / "tables.h5")
    with open_artifact(out, "evaluation") as fh:
        labels = [t.decode() for t in fh["tables"][:]]
    assert labels[:6] == labels[6:]  # the same seeds draw the same tables in every group
    rows = result.metrics["by_table"]
    assert [r["table"] for r in rows] == list(dict.fromkeys(labels)) and len(rows) > 1
    assert sum(r["episodes"] for r in rows) == 12
    for row in rows:  # each row is exactly its episodes
        mine = [i for i, t in enumerate(labels) if t == row["table"]]
        assert row["mean_reward"] == pytest.approx(float(result.episode_rewards[mine].mean()))
        assert row["success_rate"] == pytest.approx(float(result.success[mine].mean()))
    assert sum(r["episodes"] for r in result.metrics["by_group"][1]["by_table"]) == 6
    plain = evaluate_agent(EvaluateAgentConfig(agent=str(agent), episodes=2, steps=1),
                           show_progress=False)
    assert "by_table" not in plain.metrics  # one table: nothing to break down


def test_cli_object_benchmark(agent, tmp_path):
    res = runner.invoke(app, ["evaluate", str(agent), "--object", "cube", "--object-set",
                              "mesh-objects", "--episodes", "2", "--steps", "1",
                              "--second-object", "cube"])
    assert res.exit_code == 0, res.output
    assert "by object" in res.output and "mesh-objects" in res.output
    assert "from their midpoint" in res.output
    res = runner.invoke(app, ["evaluate", str(agent), "--object-set", "duck"])
    assert res.exit_code == 1 and "--object-set: expected one of primitives" in res.output
    res = runner.invoke(app, ["evaluate", str(agent), "--object", "soccerball.urdf"])
    assert res.exit_code == 1 and len(res.output.strip().splitlines()) == 1
    assert "too large for the camera's view" in res.output


def test_bad_options_get_one_line_errors(agent, tiny_vision):
    with pytest.raises(ConfigError, match="--locator vision needs a vision model"):
        evaluate_agent(EvaluateAgentConfig(agent=str(agent), locator="vision"))
    with pytest.raises(ConfigError, match="--locator: expected one of oracle, threshold, vision"):
        evaluate_agent(EvaluateAgentConfig(agent=str(agent), locator="sonar"))
    with pytest.raises(ConfigError, match="--video: expected a .mp4 or .png"):
        evaluate_agent(EvaluateAgentConfig(agent=str(agent), video="x.gif"))
    # without --width/--height the camera takes the locator's size; another is refused
    with pytest.raises(ConfigError, match="expects 64x40 camera images .* renders 1280x800"):
        evaluate_agent(EvaluateAgentConfig(agent=str(agent), locator="vision",
                                           vision=str(tiny_vision), width=1280, height=800))


def test_cli_evaluate_agent(agent, tmp_path):
    out = tmp_path / "eval.h5"
    res = runner.invoke(
        app, ["evaluate", str(agent), "--episodes", "3", "--steps", "2", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "episode reward (Table V)" in res.output and "success rate" in res.output
    assert "reward by step" in res.output
    with open_artifact(out, "evaluation") as fh:
        assert fh["episode_rewards"].shape == (3,)
    res = runner.invoke(app, ["evaluate", str(agent), "--episodes", "2", "--steps", "2",
                              "--snapshot", "best"])
    assert res.exit_code == 0, res.output
    best = load(agent, snapshot="best").attrs["seed_step"]
    assert f"seed 0's best snapshot, step {best:,}" in " ".join(res.output.split())
    res = runner.invoke(app, ["evaluate", str(agent), "--snapshot", "middle"])
    assert res.exit_code == 1
    assert res.output.strip().splitlines() == [
        "error: --snapshot: expected one of final, best, found 'middle'"
    ]
    res = runner.invoke(app, ["evaluate", str(agent), "--locator", "vision"])
    assert res.exit_code == 1
    assert res.output.strip().splitlines() == [
        "error: --locator vision needs a vision model: pass --vision vision.h5"
    ]
    res = runner.invoke(app, ["evaluate", str(agent), "--data", str(agent)])
    assert res.exit_code == 1 and "--data: only used for vision models" in res.output
    res = runner.invoke(app, ["evaluate", "--help"])
    assert res.exit_code == 0 and "--locator" in res.output and "Table V" in res.output


def test_the_benchmark_reports_every_shape_family_and_the_worst(agent, tmp_path):
    cfg = EvaluateAgentConfig(agent=str(agent), object="cube,awkward-test", episodes=6, steps=1)
    result = evaluate_agent(cfg, show_progress=False)
    m = result.metrics
    families = [r["family"] for r in m["by_family"]]
    assert families[0] == "cube" and set(families[1:]) <= {"handle", "ushape", "mug"}
    assert len(families) > 2 and sum(r["episodes"] for r in m["by_family"]) == 12
    worst = min(m["by_family"], key=lambda r: (r["success_rate"], r["mean_reward"]))
    assert m["worst_family"] == worst
    assert m["family_mean"]["success_rate"] == pytest.approx(
        np.mean([r["success_rate"] for r in m["by_family"]]))
    # an evaluation resumed from its kept episodes reports the same families
    out = tmp_path / "families.h5"
    evaluate_agent(cfg, show_progress=False, out=out)
    with open_artifact(out, "evaluation") as fh:
        assert json.loads(fh.attrs["metrics"])["by_family"] == m["by_family"]
        assert json.loads(fh.attrs["config"])["label_centre"] == "core"
    res = runner.invoke(app, ["evaluate", str(agent), "--object", "cube,awkward-test",
                              "--episodes", "6", "--steps", "1", "--label-centre", "box"])
    assert res.exit_code == 0, res.output
    assert "by shape family (worst: " in res.output and "mean over families" in res.output
