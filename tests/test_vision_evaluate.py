"""Tests of retinakit.vision.evaluate, the `evaluate` command, load() and VisionLocator."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.artifacts import open_artifact, read_info
from retinakit.data.merge import merge
from retinakit.errors import ConfigError
from retinakit.sim.locators import Locator
from retinakit.vision import (
    EvaluateVisionConfig,
    VisionLocator,
    evaluate_vision,
    load,
    train_vision,
)
from retinakit.vision.evaluate import uv_metrics
from retinakit_cli.main import app
from tests.test_vision_train import tiny_config, write_blob_cortical

torch.set_num_threads(1)
runner = CliRunner()


def _train(data: Path, out: Path) -> Path:
    return train_vision(tiny_config(data, out), show_progress=False).path


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("vision_eval")
    data = write_blob_cortical(folder / "cortical.h5", n=64, size=(16, 24))
    return data, _train(data, folder / "vision.h5")


def test_uv_metrics_exact():
    pred = np.array([[0.1, 0.0], [0.5, -0.5], [0.0, 0.9]], np.float32)
    target = np.array([[0.0, 0.0], [0.5, -0.3], [0.0, 0.5]], np.float32)
    m, table = uv_metrics(pred, target, (200, 100), edges=(0.0, 0.3, 0.55, 1.5))
    err = (pred - target).astype(np.float64)
    assert m["n"] == 3
    assert m["mse"] == pytest.approx(np.mean(err**2))
    assert m["mae_u"] == pytest.approx(0.1 / 3) and m["mae_v"] == pytest.approx(0.6 / 3)
    assert m["mae"] == pytest.approx(0.7 / 6)
    assert m["mae_px_u"] == pytest.approx(10 / 3) and m["mae_px_v"] == pytest.approx(30 / 3)
    assert m["mean_error_px"] == pytest.approx((10 + 10 + 20) / 3, rel=1e-5)
    assert table["count"] == [1, 1, 1]  # |target| = 0, 0.583, 0.5
    assert table["mean_error_uv"] == pytest.approx([0.1, 0.4, 0.2], rel=1e-5)
    assert table["mean_error_px"] == pytest.approx([10.0, 20.0, 10.0], rel=1e-5)


def test_evaluate_on_the_training_data_uses_the_test_split(trained, tmp_path):
    data, model = trained
    res = evaluate_vision(
        EvaluateVisionConfig(
            model=str(model),
            data=str(data),
            out=str(tmp_path / "e.h5"),
            figures=str(tmp_path / "fig"),
            device="cpu",
            num_threads=1,
        ),
        show_progress=False,
    )
    with open_artifact(model) as f:
        test_index = f["split/test_index"][:]
        best = float(f.attrs["best_val_loss"])
        seconds = float(f["history/seconds"][:].sum())
    assert res.metrics["subset"] == "test split"
    assert res.metrics["training_seconds"] == pytest.approx(seconds) and seconds > 0
    # how the training ended travels with its evaluation (tiny_config: 2 epochs, no min_lr)
    assert (res.metrics["epochs_done"], res.metrics["stop_reason"]) == (2, "epochs")
    assert (res.metrics["cortical_height"], res.metrics["cortical_width"]) == (16, 24)
    assert np.array_equal(res.index, test_index) and res.metrics["n"] == len(test_index)
    assert res.metrics["mse"] == pytest.approx(best, rel=1e-4)  # same images, same weights
    with h5py.File(data) as f:
        assert np.array_equal(res.targets, f["labels/target_uv"][:][test_index])
    assert sorted(p.name for p in res.figures) == [
        "error_scatter.png",
        "error_vs_eccentricity.png",
        "loss_curve.png",
    ]
    assert all(p.stat().st_size > 1000 for p in res.figures)
    info = read_info(tmp_path / "e.h5", "evaluation")
    assert info.attrs["subject"] == "vision_model"
    assert info.attrs["mse"] == pytest.approx(res.metrics["mse"])
    assert [p["kind"] for p in info.parents] == ["vision_model", "cortical"]
    with open_artifact(tmp_path / "e.h5") as f:
        assert np.array_equal(f["predictions"][:], res.predictions)
        assert np.array_equal(f["eccentricity/count"][:], res.eccentricity["count"])
        # the training's learning curve travels with its evaluation
        assert f["history/seconds"][:].sum() == pytest.approx(seconds)
        assert list(f["history/epoch"][:]) == [1.0, 2.0]
    # the model's predictions, through load(), are what was evaluated
    with h5py.File(data) as f:
        cortical = f["cortical"][:][test_index]
    assert np.array_equal(load(model).predict_cortical(cortical, batch_size=128), res.predictions)
    assert np.allclose(
        load(model).predict_cortical(cortical, batch_size=5), res.predictions, atol=1e-5
    )


def test_other_data_is_evaluated_whole(trained, tmp_path):
    _, model = trained
    other = write_blob_cortical(tmp_path / "other.h5", n=20, size=(16, 24), seed=5)
    res = evaluate_vision(
        EvaluateVisionConfig(model=str(model), data=str(other), device="cpu"), show_progress=False
    )
    assert res.metrics["subset"] == "whole file" and res.metrics["n"] == 20
    assert np.array_equal(res.index, np.arange(20))


def test_a_different_cortical_size_is_refused(trained, tmp_path):
    _, model = trained
    other = write_blob_cortical(tmp_path / "big.h5", n=8, size=(18, 24))
    with pytest.raises(
        ConfigError, match=r"cortical images are 18x24 but the model .* was trained on 16x24"
    ):
        evaluate_vision(
            EvaluateVisionConfig(model=str(model), data=str(other)), show_progress=False
        )
    down = write_blob_cortical(tmp_path / "down.h5", n=8, size=(16, 24), transform="downscale")
    with pytest.raises(ConfigError, match="transform is 'downscale' but the model .* 'retina'"):
        evaluate_vision(EvaluateVisionConfig(model=str(model), data=str(down)), show_progress=False)


def test_load_round_trip_predicts_identically(trained):
    data, model = trained
    a, b = load(model), load(model)
    with h5py.File(data) as f:
        cortical = f["cortical"][:10]
    assert np.array_equal(a.predict_cortical(cortical), b.predict_cortical(cortical))
    assert a.predict_cortical(cortical).shape == (10, 2)
    feats = a.features_cortical(cortical, batch_size=3)
    assert feats.shape == (10, 128) and feats.dtype == np.float32
    assert np.array_equal(a.predict_cortical(cortical[0]), a.predict_cortical(cortical[:1]))
    with torch.no_grad():
        direct = a.net(torch.from_numpy(cortical).permute(0, 3, 1, 2)).numpy()
    assert np.array_equal(direct, a.predict_cortical(cortical, batch_size=10))
    assert (a.architecture, a.transform, a.cortical_shape, a.image_size) == (
        "resnet128",
        "retina",
        (16, 24),
        (160, 100),
    )
    with pytest.raises(ConfigError, match="cortical images must be 16x24 .* found 12x24"):
        a.predict_cortical(cortical[:, :12])


def test_downscale_model_predicts_from_camera_images_and_locates(tmp_path):
    data = write_blob_cortical(
        tmp_path / "down.h5", n=48, size=(16, 24), transform="downscale", image_size=(96, 64)
    )
    model = load(_train(data, tmp_path / "down_vision.h5"))
    assert model.transform == "downscale" and model.retina_path is None
    rng = np.random.default_rng(0)
    camera = rng.integers(0, 256, (3, 64, 96, 3), dtype=np.uint8)
    resized = np.stack([cv2.resize(c, (24, 16), interpolation=cv2.INTER_AREA) for c in camera])
    assert np.array_equal(model.to_cortical(camera), resized)
    assert np.array_equal(model.predict_images(camera), model.predict_cortical(resized))
    assert np.allclose(
        model.predict_images(camera, batch_size=2), model.predict_cortical(resized), atol=1e-5
    )
    assert np.array_equal(model.features_images(camera), model.features_cortical(resized))
    with pytest.raises(ConfigError, match="camera images must be 96x64 .* found 48x64"):
        model.predict_images(camera[:, :, :48])

    locator = VisionLocator(model)
    assert isinstance(locator, Locator) and locator.needs_image and locator.name == "vision"
    locator.reset()
    uv = locator.locate(camera[1], None)
    assert uv.shape == (2,) and uv.dtype == np.float32
    assert np.array_equal(uv, model.predict_cortical(resized[1:2])[0])
    with pytest.raises(ConfigError, match="needs the camera image"):
        locator.locate(None, None)


def test_evaluate_command(trained, tmp_path):
    data, model = trained
    result = runner.invoke(
        app,
        [
            "evaluate",
            str(model),
            "--data",
            str(data),
            "--out",
            str(tmp_path / "e.h5"),
            "--figures",
            str(tmp_path / "figs"),
            "--device",
            "cpu",
            "--num-threads",
            "1",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "mean_error_px" in result.output and "test split" in result.output
    assert (tmp_path / "e.h5").exists() and (tmp_path / "figs" / "loss_curve.png").exists()
    assert torch.get_num_threads() == 1  # what --num-threads asked for
    negative = runner.invoke(app, ["evaluate", str(model), "--data", str(data),
                                   "--num-threads", "-1"])
    assert negative.exit_code == 1 and "--num-threads: expected 0" in negative.output
    refused = runner.invoke(app, ["evaluate", str(data)])
    assert refused.exit_code == 1
    assert "cannot evaluate a 'cortical' artifact (expected one of: " in refused.output
    assert "vision_model" in refused.output
    missing = runner.invoke(app, ["evaluate", str(model)])
    assert missing.exit_code == 1 and "--data" in missing.output


def test_paper_camera_tables_and_figure_read_an_evaluation(trained, tmp_path, monkeypatch):
    """The paper-camera block (retinakit.report.paper_camera) fills its row and draws the
    eccentricity and learning curves from a real evaluation file alone."""
    from retinakit.report import paper_camera as tables

    data, model = trained
    (tmp_path / "1280x800").mkdir()
    evaluate_vision(EvaluateVisionConfig(model=str(model), data=str(data), device="cpu",
                                         num_threads=1,
                                         out=str(tmp_path / "1280x800" / "vision_cortical.h5")),
                    show_progress=False)
    monkeypatch.setattr(tables, "RESULTS", tmp_path)
    monkeypatch.setattr(tables, "FIGURE", tmp_path / "figure.png")
    found = [e for *_, e in tables.evaluations() if e is not None]
    assert len(found) == 1 and found[0]["history"]["epoch"] == [1.0, 2.0]
    rows = tables.vision_table()
    assert "| 1280x800, 50k retina | retina (24x16) |" in rows[2] and "2 epochs" in rows[2]
    m = found[0]["metrics"]
    whole = f"| {m['mae']:.4f} | {m['mean_error_px']:.1f} |"
    assert whole in rows[2] and f"| {m['mae']:.4f} / {m['mean_error_px']:.1f} |" in rows[2]
    assert all("(not run)" in row for row in rows[3:])
    # round 2's data merges round 1's with more: its cell of round 1's held-out images is the
    # part of its evaluation from that input, the same images as round 1's evaluation
    other = write_blob_cortical(tmp_path / "more.h5", n=20, size=(16, 24), seed=5)
    more = merge([data, other], tmp_path / "merged.h5", progress=False)
    round2 = tmp_path / "1280x800" / "vision_cortical_more.h5"
    second = evaluate_vision(EvaluateVisionConfig(model=str(model), data=str(more), device="cpu",
                                                  num_threads=1, out=str(round2)),
                             show_progress=False)
    part = second.metrics["by_source"][0]
    assert part["n"] == m["n"] and part["mae"] == pytest.approx(m["mae"])
    assert f"| {part['mae']:.4f} / {part['mean_error_px']:.1f} |" in tables.vision_table()[4]
    round2.unlink()
    drawn = tables.figure()
    assert (tmp_path / "figure.png").stat().st_size > 10_000
    assert drawn == ["1280x800, 50k retina: retina"]


def test_vision_locator_drives_the_environment(tmp_path):
    from retinakit.sim import HandEyeConfig, HandEyeEnv

    data = write_blob_cortical(
        tmp_path / "env_down.h5", n=32, size=(16, 24), transform="downscale", image_size=(96, 64)
    )
    model = load(_train(data, tmp_path / "env_vision.h5"))
    env = HandEyeEnv(HandEyeConfig(width=96, height=64), locator=VisionLocator(model))
    try:
        obs, _ = env.reset(seed=3)
        image = env.render_camera()
        assert image.shape == (64, 96, 3)
        expected = np.clip(model.predict_images(image), -1, 1)[0]
        assert np.array_equal(obs[:2], expected)
        obs, *_ = env.step(np.zeros(2, np.float32))
        assert obs.shape == (4,) and np.all(np.abs(obs[:2]) <= 1)
    finally:
        env.close()


def test_load_can_take_another_retina(tmp_path):
    """A model whose data was converted with retina R1 (recorded among its parents) runs on
    camera images through R1; ``load(..., retina=R2)`` runs it through R2 instead."""
    from retinakit.artifacts import parent_record
    from retinakit.retina import Retina, SSNNConfig, generate_ssnn
    from retinakit.vision.api import model_retina

    points = generate_ssnn(SSNNConfig(nodes=400, iterations=200, seed=3))
    r1 = Retina.build(points, image_size=(160, 100))
    r2 = Retina.build(points, image_size=(160, 100), fixation=(50.0, 40.0))  # same cortex size
    r1_path, r2_path = r1.save(tmp_path / "retina.h5"), r2.save(tmp_path / "rebuilt_retina.h5")
    data = write_blob_cortical(tmp_path / "c.h5", n=48, size=r1.cortical_shape)
    with h5py.File(data, "a") as f:  # the parents convert records
        f.attrs["parents"] = json.dumps([parent_record(r1_path)])
    model_path = _train(data, tmp_path / "v.h5")
    recorded = load(model_path)
    assert recorded.retina_path == str(r1_path.resolve())
    other = load(model_path, retina=r2_path)
    assert other.retina_path == str(r2_path)
    assert model_retina(recorded).fingerprint() == r1.fingerprint()
    assert model_retina(other).fingerprint() == r2.fingerprint() != r1.fingerprint()
    camera = np.random.default_rng(4).integers(0, 256, (2, 100, 160, 3), dtype=np.uint8)
    via_r1, via_r2 = r1.to_cortical(camera, dtype=np.uint8), r2.to_cortical(camera, dtype=np.uint8)
    assert not np.array_equal(via_r1, via_r2)
    np.testing.assert_array_equal(recorded.to_cortical(camera), via_r1)
    np.testing.assert_array_equal(other.to_cortical(camera), via_r2)
    np.testing.assert_array_equal(other.predict_images(camera), other.predict_cortical(via_r2))
