"""Closed-loop tracking of a moving object: retinakit.agent.tracking and `retinakit track`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from retinakit.agent.tracking import STAGES, TrackConfig, track, write_tracking
from retinakit.artifacts import open_artifact
from retinakit.video import read_video
from retinakit_cli.main import app

runner = CliRunner()
#: The zoo's dynamics agent (100k steps): a policy that really centres the camera.
ZOO_AGENT = Path(__file__).resolve().parents[1] / "model_cards/ddpg_dynamics/ddpg_dynamics.h5"
SMALL = {"width": 160, "height": 100}


def test_oracle_keeps_a_slow_object_centred_and_the_artifact_has_the_traces(tmp_path):
    cfg = TrackConfig(agent=str(ZOO_AGENT), locator="oracle", motion="circle", speed=0.01,
                      steps=12, acquire_steps=2, **SMALL)
    result = track(cfg, show_progress=False)
    m = result.metrics
    # 0.4 mm of motion per 40 ms step: the view centre stays on the target
    assert m["error_cm_mean"] < 0.5 and m["error_px_p95"] < 3.0
    assert m["in_fovea"] == 1.0
    assert m["step_m"] == pytest.approx(0.0004)
    assert set(m["latency_ms"]) == {*STAGES, "total"}
    assert m["latency_ms"]["render"]["mean"] == 0.0  # the oracle renders nothing
    assert m["loop_rate_hz"] > 0
    # the error traces are the oracle's: |(u, v)| in pixels, view centre to target in metres
    tr = result.traces
    np.testing.assert_allclose(tr["error_px"],
                               np.linalg.norm(tr["object_uv"] * [80, 50], axis=-1), rtol=1e-5)
    np.testing.assert_allclose(
        tr["error_m"], np.linalg.norm(tr["ee_xy"] - tr["object_xyz"][..., :2], axis=-1),
        atol=1e-6)
    out = write_tracking(cfg, result, tmp_path / "track.h5")
    with open_artifact(out, "evaluation") as fh:
        assert fh.attrs["subject"] == "tracking"
        assert json.loads(fh.attrs["stages"]) == list(STAGES)
        assert json.loads(fh.attrs["metrics"])["in_fovea"] == 1.0
        for name, shape in (("time", (1, 12)), ("object_uv", (1, 12, 2)),
                            ("seen_uv", (1, 12, 2)), ("action", (1, 12, 2)),
                            ("error_px", (1, 12)), ("error_m", (1, 12)),
                            ("stage_ms", (1, 12, len(STAGES)))):
            assert fh[name].shape == shape, name
        assert np.all(np.diff(fh["time"][0]) > 0)


def test_same_seed_same_trace():
    cfg = TrackConfig(agent=str(ZOO_AGENT), locator="oracle", motion="random-walk", speed=0.2,
                      steps=8, acquire_steps=0, **SMALL)
    a = track(cfg, show_progress=False).traces
    b = track(cfg, show_progress=False).traces
    for name in ("object_uv", "seen_uv", "action", "object_xyz", "ee_xy", "error_px"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert np.ptp(a["object_xyz"][0, :, :2], axis=0).max() > 0.01  # it moved


def test_faster_object_lags_further():
    """The lag grows with the distance the object covers in one control period."""
    errors = []
    for speed in (0.02, 0.5):
        cfg = TrackConfig(agent=str(ZOO_AGENT), locator="oracle", motion="linear", speed=speed,
                          steps=10, acquire_steps=3, dt=0.1, **SMALL)
        errors.append(track(cfg, show_progress=False).metrics["error_cm_mean"])
    assert errors[0] < errors[1]


def assert_tracks_a_moving_object(out: Path, max_px_p95: float, max_cm: float) -> None:
    """The tracking file of a target that moved (linear, 0.1 m/s) shows it followed: inside
    the fovea after every step past the first centring, within ``max_px_p95`` pixels (p95) and
    ``max_cm`` cm (mean) of the view centre. The bounds are about twice what the zoo's agent
    and locators measured (``threshold`` at 160x100: 0.95 px / 0.6 cm; the cube ResNet, 9
    fixations: 3.6 px / 1.1 cm; the any-object ResNet with a second camera: 2.2 px / 0.6 cm);
    a locator that loses the target is off by tens of centimetres (the cube ResNet with
    ``--stereo``: 124 px, 42 cm)."""
    with open_artifact(out, "evaluation") as fh:
        m = json.loads(fh.attrs["metrics"])
        moved = np.linalg.norm(np.ptp(fh["object_xyz"][0, :, :2], axis=0))
    assert moved > 0.015  # 4 mm a step
    assert m["in_fovea"] == 1.0, m
    assert m["error_px_p95"] < max_px_p95 and m["error_cm_mean"] < max_cm, m


def test_track_cli_with_video(tmp_path):
    video, out = tmp_path / "track.mp4", tmp_path / "track.h5"
    res = runner.invoke(app, ["track", str(ZOO_AGENT), "--locator", "threshold", "--motion",
                              "linear", "--speed", "0.1", "--steps", "6", "--acquire-steps",
                              "1", "--width", "160", "--height", "100", "--video", str(video),
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    for text in ("tracking error, mean / p95 (px)", "inside the fovea", "loop rate",
                 "render", "network", "policy", "ik"):
        assert text in res.output
    frames, meta = read_video(video)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert len(frames) == 7  # the reset and 6 steps
    # the view, cortical and back-projected images, and the error plot, above the caption
    assert frames[0].shape[0] > 100 and frames[0].shape[1] > 3 * 160
    assert not np.array_equal(frames[0], frames[-1])
    with open_artifact(out, "evaluation") as fh:
        assert fh.attrs["locator"] == "threshold" and fh.attrs["motion"] == "linear"
        assert fh["stage_ms"][0, :, 0].min() > 0  # it rendered every step
    assert_tracks_a_moving_object(out, max_px_p95=2.0, max_cm=1.2)


@pytest.mark.parametrize("args,message", [
    (["--motion", "zigzag"],
     "--motion: expected one of static, linear, circle, random-walk, found 'zigzag'"),
    (["--speed", "-0.05"], "--speed: expected a speed >= 0 m/s, found -0.05"),
    (["--locator", "vision"], "--locator vision needs a vision model: pass --vision vision.h5"),
    (["--fixations", "9"], "--fixations: only used with --locator vision"),
    (["--stereo", "0.075"], "--stereo: only used with --locator vision"),
])
def test_bad_options_are_one_line(args, message):
    res = runner.invoke(app, ["track", str(ZOO_AGENT), "--steps", "10", *args])
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.output


def test_bench_loop_command(tmp_path):
    out = tmp_path / "loop.json"
    res = runner.invoke(app, ["bench", "loop", "--steps", "2", "--no-full-size",
                              "--precisions", "bf16", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "320x200, 8k retina, ResNet64 bf16" in res.output and "loop rate (Hz)" in res.output
    record = json.loads(out.read_text())
    assert record["bench"] == "loop" and record["options"]["steps"] == 2
    assert record["machine"]["cpu_count"] >= 1 and len(record["machine"]["load_average"]) == 3
    assert record["machine"]["cpu_bf16_units"] in (True, False)  # what bf16 figures mean
    rows = record["rows"]
    assert [r["name"] for r in rows] == ["320x200 oracle (no render)",
                                         "320x200, 8k retina, ResNet64 bf16",
                                         "320x200, 8k retina, ResNet64 bf16, 2 torch threads"]
    assert set(rows[1]["latency_ms"]) == {*STAGES, "total"}


def test_timed_vision_locator_gives_what_predict_images_gives():
    from retinakit.sim import HandEyeConfig, make_env
    from retinakit.vision import VisionLocator, load

    model = load(Path(__file__).resolve().parents[1]
                 / "model_cards/resnet64_retina/resnet64_retina.h5")
    locator = VisionLocator(model)
    env = make_env(HandEyeConfig(width=320, height=200, observation="image"))
    try:
        obs, _ = env.reset(seed=4)
        image = obs["image"]
    finally:
        env.close()
    np.testing.assert_array_equal(locator.locate(image), model.predict_images(image[None])[0])
    assert set(locator.timings) == {"retina", "network"}


def test_track_with_several_fixations_or_a_second_camera(tmp_path):
    zoo = Path(__file__).resolve().parents[1] / "model_cards"
    model = zoo / "resnet64_retina/resnet64_retina.h5"
    out = tmp_path / "fix.h5"
    moving = ["--steps", "6", "--acquire-steps", "2", "--motion", "linear", "--speed", "0.1"]
    res = runner.invoke(app, ["track", str(ZOO_AGENT), "--locator", "vision", "--vision",
                              str(model), "--fixations", "9", *moving, "--out", str(out)])
    assert res.exit_code == 0, res.output
    with open_artifact(out, "evaluation") as fh:
        config = json.loads(fh.attrs["config"])
        assert config["fixations"] == 9 and config["locator"] == "vision"
        assert fh["stage_ms"][0, :, 1].min() > 0  # the retina ran (on the 9 shifted frames)
    assert_tracks_a_moving_object(out, max_px_p95=8.0, max_cm=2.5)
    # a second camera beside the first, for the locator it was made for (the any-object one;
    # the cube-only ResNet loses the cube on the flattened table)
    anyobject = zoo / "resnet64_retina_anyobject/resnet64_retina_anyobject.h5"
    res = runner.invoke(app, ["track", str(ZOO_AGENT), "--locator", "vision", "--vision",
                              str(anyobject), "--stereo", "0.075", *moving, "--out", str(out),
                              "--force"])  # replacing the first run's file
    assert res.exit_code == 0, res.output
    with open_artifact(out, "evaluation") as fh:
        assert json.loads(fh.attrs["config"])["stereo"] == 0.075
        assert fh["stage_ms"][0, :, 0].min() > 0 and fh["stage_ms"][0, :, 1].min() > 0
    assert_tracks_a_moving_object(out, max_px_p95=5.0, max_cm=1.5)
