"""Tests of retinakit.vision.train (train-vision) and retinakit.vision.data."""

from __future__ import annotations

import json
import os
import signal
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from retinakit.artifacts import (
    ArtifactWriter,
    append_rows,
    content_digest,
    create_rows,
    open_artifact,
    parent_record,
    partial_path_for,
    read_info,
)
from retinakit.errors import ArtifactError, ConfigError
from retinakit.progress import Interrupted
from retinakit.vision import CorticalData, TrainVisionConfig, load, split_indices, train_vision
from retinakit.vision.models import build_model, to_input
from retinakit.vision.precision import autocast
from retinakit.vision.store import read_checkpoint, read_weights
from retinakit.vision.train import reestimate_batch_norm
from tests.killing import own_sigint_handler, sigint_handled

torch.set_num_threads(1)

#: Camera size of the tiny real pipeline (the env renders it; a 400-node retina samples it).
TINY_CAMERA = (96, 64)


def write_blob_cortical(
    path: Path,
    n: int = 96,
    size: tuple[int, int] = (24, 40),
    seed: int = 0,
    transform: str = "retina",
    image_size: tuple[int, int] = (160, 100),
    episode_len: int = 4,
) -> Path:
    """A cortical artifact of blue blobs at known (u, v), in the layout of CONTRIBUTING.md."""
    rng = np.random.default_rng(seed)
    h, w = size
    uv = rng.uniform(-0.8, 0.8, size=(n, 2)).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    images = np.empty((n, h, w, 3), np.uint8)
    for i, (u, v) in enumerate(uv):
        cx, cy = (u + 1) * w / 2, (v + 1) * h / 2
        blob = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * (0.12 * w) ** 2))
        img = np.full((h, w, 3), 180.0) + rng.normal(0, 5, (h, w, 3))
        img[..., 0] -= 150 * blob
        img[..., 1] -= 120 * blob
        img[..., 2] += 60 * blob
        images[i] = np.clip(img, 0, 255).astype(np.uint8)
    with ArtifactWriter(
        path, "cortical", config={"synthetic": True, "seed": seed}, seed=seed
    ) as wr:
        f = wr.file
        append_rows(create_rows(f, "cortical", (h, w, 3), "uint8"), images)
        labels = f.create_group("labels")
        append_rows(create_rows(labels, "target_uv", (2,), "float32"), uv)
        append_rows(create_rows(labels, "episode", (), "int32"), np.arange(n) // episode_len)
        append_rows(create_rows(labels, "step", (), "int32"), np.arange(n) % episode_len)
        f.attrs.update(
            transform=transform, rows_done=n, image_width=image_size[0], image_height=image_size[1]
        )
    return path


def collect_and_convert(folder: Path, n: int = 240, seed: int = 0) -> Path:
    """The real tiny pipeline: `collect` (PyBullet renders, random-noise exploration, episodes of
    5), a 400-node retina, and `convert`. Returns the cortical artifact."""
    from retinakit.data.collect import CollectConfig, collect
    from retinakit.data.convert import ConvertConfig, convert
    from retinakit.retina import Retina, SSNNConfig, generate_ssnn

    width, height = TINY_CAMERA
    cfg = CollectConfig(n=n, seed=seed, width=width, height=height, episode_length=5)
    collect(cfg, folder / "images.h5", progress=False)
    points = generate_ssnn(SSNNConfig(nodes=400, iterations=300, seed=0))
    Retina.build(points, image_size=TINY_CAMERA, seed=0).save(folder / "retina.h5")
    convert_cfg = ConvertConfig(
        images=str(folder / "images.h5"), out=str(folder / "cortical.h5"),
        retina=str(folder / "retina.h5"), scale=0.7, batch_size=16,
    )
    return convert(convert_cfg, show_progress=False)


@pytest.fixture(scope="module")
def real_cortical(tmp_path_factory) -> Path:
    return collect_and_convert(tmp_path_factory.mktemp("vision_real"))


def tiny_config(data: Path, out: Path, **kw) -> TrainVisionConfig:
    base = dict(
        data=str(data),
        out=str(out),
        arch="resnet128",
        epochs=2,
        batch_size=16,
        num_threads=1,
        device="cpu",
    )
    base.update(kw)
    return TrainVisionConfig(**base)


def assert_same_training(a_path: Path, b_path: Path) -> None:
    """Two vision_model artifacts hold the same best weights and the same epoch history."""
    with open_artifact(a_path) as a, open_artifact(b_path) as b:
        wa, wb = read_weights(a["weights"]), read_weights(b["weights"])
        assert list(wa) == list(wb)
        for key in wa:
            assert torch.equal(wa[key], wb[key]), key
        for name in ("train_loss", "val_loss", "lr", "epoch"):
            assert np.array_equal(a["history"][name][:], b["history"][name][:]), name
        assert b.attrs["best_epoch"] == a.attrs["best_epoch"]
        assert b.attrs["batches_done"] == 0  # no mid-epoch state left named


@pytest.fixture(scope="module")
def blobs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("vision_train")
    with ArtifactWriter(folder / "retina.h5", "retina", config={"nodes": 10}, seed=0) as w:
        w.file.create_dataset("nodes", data=np.zeros((10, 2)))
    with ArtifactWriter(folder / "images.h5", "images", config={"n": 80}, seed=0) as w:
        w.file.attrs["rows_done"] = 0
    path = write_blob_cortical(folder / "cortical.h5", n=80, size=(16, 24))
    # give it the parents convert writes: the images artifact and the retina
    with h5py.File(path, "a") as f:
        f.attrs["parents"] = json.dumps(
            [parent_record(folder / "images.h5"), parent_record(folder / "retina.h5")]
        )
    return path


def test_split_is_seeded_by_episode_and_disjoint():
    episodes = np.arange(100) // 5
    train, test = split_indices(100, 0.2, 3, episodes)
    assert len(test) == 20 and len(train) == 80
    assert not set(episodes[train]) & set(episodes[test])
    assert np.array_equal(np.sort(np.concatenate([train, test])), np.arange(100))
    again = split_indices(100, 0.2, 3, episodes)
    assert np.array_equal(again[1], test)
    assert not np.array_equal(split_indices(100, 0.2, 4, episodes)[1], test)
    rows_train, rows_test = split_indices(10, 0.2, 0)
    assert len(rows_test) == 2 and len(rows_train) == 8
    with pytest.raises(ConfigError, match=r"val_fraction must be in \(0, 1\), found 1.5"):
        split_indices(10, 1.5, 0)


@pytest.mark.parametrize("cache_mb", [0, 64])
def test_batches_visit_each_row_once_shuffled_by_rows_when_cached(blobs, cache_mb):
    idx = np.arange(3, 77, 2)
    with CorticalData(blobs, cache_max_mb=cache_mb, block_rows=8, blocks_per_buffer=2) as data:
        assert data.cached == (cache_mb > 0)
        assert data.shuffle_mode == ("rows" if cache_mb else "blocks")
        got = list(data.batches(idx, 5, np.random.default_rng(1)))
        again = list(data.batches(idx, 5, np.random.default_rng(1)))
        plain = list(data.batches(idx, 5))
        with h5py.File(blobs) as f:
            targets = f["labels/target_uv"][:]
    seen = np.concatenate([t for _, t in got])
    assert len(seen) == len(idx)
    assert all(len(t) == 5 for _, t in got[:-1])
    # every row exactly once: compare targets (unique per row)
    assert np.array_equal(np.sort(seen[:, 0]), np.sort(targets[idx, 0]))
    assert np.array_equal(np.concatenate([t for _, t in plain]), targets[idx])  # file order
    assert not np.array_equal(seen, targets[idx])  # shuffled
    for (ia, ta), (ib, tb) in zip(got, again, strict=True):  # the same rng, the same batches
        assert np.array_equal(ia, ib) and np.array_equal(ta, tb)
    # which 8-row file block each of the first 10 rows served came from
    blocks = [int(np.argmin(np.abs(targets[:, 0] - t))) // 8 for t in seen[:10, 0]]
    if cache_mb:
        assert len(set(blocks)) > 4  # drawn from the whole split
    else:
        assert len(set(blocks[:5])) <= 2  # the first batch comes from one pool of 2 blocks


def test_training_writes_a_complete_vision_model_artifact(blobs, tmp_path):
    out = tmp_path / "vision.h5"
    result = train_vision(tiny_config(blobs, out), show_progress=False)
    assert result.epochs_done == 2 and out.exists() and not partial_path_for(out).exists()
    info = read_info(out, "vision_model")
    kinds = [p["kind"] for p in info.parents]
    assert kinds == ["cortical", "images", "retina"]
    assert info.parents[0]["id"] == read_info(blobs).id
    assert info.seed == 0 and info.config["arch"] == "resnet128" and "device" not in info.config
    with open_artifact(out, "vision_model") as f:
        assert f.attrs["architecture"] == "resnet128" and f.attrs["transform"] == "retina"
        assert (f.attrs["cortical_height"], f.attrs["cortical_width"]) == (16, 24)
        assert (f.attrs["image_width"], f.attrs["image_height"]) == (160, 100)
        assert f.attrs["feature_dim"] == 128 and f.attrs["n_parameters"] == 177_948
        train, test = f["split/train_index"][:], f["split/test_index"][:]
        assert len(train) + len(test) == 80 and len(test) == 16  # 4 of 20 episodes
        assert f.attrs["n_train"] == 64 and f.attrs["n_test"] == 16
        assert list(f["history/epoch"][:]) == [1, 2]
        assert np.all(f["history/lr"][:] == 0.01)
        val = f["history/val_loss"][:]
        assert f.attrs["best_val_loss"] == val.min() and f.attrs["best_epoch"] == val.argmin() + 1
        with h5py.File(blobs) as c:
            pix = c["cortical"][:][train].reshape(-1, 3).astype(np.float64)
        assert np.allclose(f["normalisation/mean"][:], pix.mean(0), atol=1e-3)
        assert np.allclose(f["normalisation/std"][:], pix.std(0), atol=1e-3)
        state = read_weights(f["weights"])
        assert np.allclose(state["mean"].numpy(), pix.mean(0), atol=1e-3)


def interrupt_after(epochs_done: int, cfg: TrainVisionConfig) -> None:
    """Run ``cfg`` and stop it as a Ctrl-C would once ``epochs_done`` epochs are checkpointed."""
    def stop(epoch, row):
        if epoch == epochs_done:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_vision(cfg, show_progress=False, epoch_callback=stop)


def test_resume_gives_the_same_weights_as_an_uninterrupted_run(blobs, tmp_path):
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    interrupt_after(1, tiny_config(blobs, cut, epochs=3))
    partial = partial_path_for(cut)
    assert partial.exists() and not cut.exists()
    with h5py.File(partial) as f:
        assert f.attrs["epochs_done"] == 1 and not f.attrs["complete"]
    with pytest.raises(ConfigError, match=r"started with other options \(lr: 0.01 -> 0.02\)"):
        train_vision(tiny_config(blobs, cut, epochs=3, lr=0.02), resume=True, show_progress=False)
    result = train_vision(tiny_config(blobs, cut, epochs=3), resume=True, show_progress=False)
    assert result.epochs_done == 3 and cut.exists()
    assert_same_training(full, cut)
    with open_artifact(full) as a, open_artifact(cut) as b:
        assert np.array_equal(a["split/test_index"][:], b["split/test_index"][:])
    # resuming a finished run returns it unchanged
    again = train_vision(tiny_config(blobs, cut, epochs=3), resume=True, show_progress=False)
    assert again.best_val_loss == result.best_val_loss


def test_a_run_resumes_on_its_dataset_collected_again_and_refuses_other_data(tmp_path, capsys):
    # a dataset written again from the same seed (as on a new machine: new id, same contents)
    data = write_blob_cortical(tmp_path / "cortical.h5", n=80, size=(16, 24))
    full = tmp_path / "full.h5"
    train_vision(tiny_config(data, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    interrupt_after(1, tiny_config(data, cut, epochs=3))
    first_id = read_info(data).id
    digest = content_digest(data)
    data.unlink()
    write_blob_cortical(data, n=80, size=(16, 24))
    assert read_info(data).id != first_id and content_digest(data) == digest
    capsys.readouterr()
    train_vision(tiny_config(data, cut, epochs=3), resume=True, show_progress=False)
    assert "same contents" in capsys.readouterr().err
    assert_same_training(full, cut)
    with open_artifact(cut) as f:  # it now names the dataset it finished on
        assert f["split"].attrs["data_id"] == read_info(data).id
        assert json.loads(f["split"].attrs["rebuilt_from"]) == [{"id": first_id}]
        assert json.loads(f.attrs["parents"])[0]["id"] == read_info(data).id

    def collect_again(seed: int = 0, rounding: bool = False) -> None:
        data.unlink()
        write_blob_cortical(data, n=80, size=(16, 24), seed=seed)
        if rounding:  # another CPU's rounding: a few pixels of some images one level off
            with h5py.File(data, "a") as f:
                rows = f["cortical"][:10]
                rows[:, :2, :3] = np.where(rows[:, :2, :3] < 255, rows[:, :2, :3] + 1, 254)
                f["cortical"][:10] = rows

    # the same episodes and targets, images off by rounding: goes on, and says by how much
    other_cpu = tmp_path / "other_cpu.h5"
    interrupt_after(1, tiny_config(data, other_cpu, epochs=3))
    collect_again(rounding=True)
    assert content_digest(data) != digest
    capsys.readouterr()
    train_vision(tiny_config(data, other_cpu, epochs=3), resume=True, show_progress=False)
    assert "the same episodes and targets" in capsys.readouterr().err
    with open_artifact(other_cpu) as f:
        (record,) = json.loads(f["split"].attrs["rebuilt_from"])
        assert 0 < record["max_mean_pixel"] < 0.1 and record["max_target"] == 0
    # other contents under the same name: refused in one line
    other = tmp_path / "other.h5"
    interrupt_after(1, tiny_config(data, other, epochs=3))
    collect_again(seed=1)
    with pytest.raises(ConfigError, match="another dataset"):
        train_vision(tiny_config(data, other, epochs=3), resume=True, show_progress=False)


def test_a_run_started_before_row_fingerprints_gets_them_on_resume(blobs, tmp_path):
    cut = tmp_path / "cut.h5"
    interrupt_after(1, tiny_config(blobs, cut, epochs=2))
    with h5py.File(partial_path_for(cut), "a") as f:
        del f["split/row_fingerprint"]
        del f["split"].attrs["data_digest"]
    train_vision(tiny_config(blobs, cut, epochs=2), resume=True, show_progress=False)
    with open_artifact(cut) as f, CorticalData(blobs) as data:
        assert f["split"].attrs["data_digest"] == content_digest(blobs)
        assert np.array_equal(f["split/row_fingerprint"][()], data.row_fingerprint())


_CHILD = """
import json, sys, time
from retinakit.vision import TrainVisionConfig, train_vision
train_vision(TrainVisionConfig(**json.loads(sys.argv[1])), resume=True, show_progress=False,
             epoch_callback=lambda epoch, row: (print("epoch", epoch, flush=True),
                                                time.sleep(60)))
"""


@pytest.mark.integration  # killed and resumed in a subprocess: make test-integration
@pytest.mark.parametrize("moment", ["early", "late"])
def test_sigkill_then_resume_gives_the_same_weights(blobs, tmp_path, moment, capsys):
    from dataclasses import asdict

    from tests.killing import assert_one_warning_at_most, run_and_kill

    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    cfg = tiny_config(blobs, cut, epochs=3)
    run_and_kill(_CHILD, [json.dumps(asdict(cfg))], cut, moment)
    capsys.readouterr()
    result = train_vision(cfg, resume=True, show_progress=False)
    err = " ".join(capsys.readouterr().err.split())  # unwrapped
    resumed = f"resuming {partial_path_for(cut)} after epoch 1 (of 3)"
    if moment == "late":  # killed in epoch 2: the checkpoint of epoch 1 is used
        assert resumed in err
    assert_one_warning_at_most(err.replace(resumed, ""))
    assert result.epochs_done == 3
    assert_same_training(full, cut)


@pytest.mark.integration  # a network trained until it learns: make test-integration
def test_tiny_real_training_lowers_the_validation_loss(real_cortical, tmp_path):
    with open_artifact(real_cortical, "cortical") as f:
        assert f.attrs["transform"] == "retina" and f["cortical"].shape[1:] == (28, 49, 3)
        targets = f["labels/target_uv"][:]
        cortical = f["cortical"][:8]
    cfg = tiny_config(real_cortical, tmp_path / "real.h5", epochs=10)
    result = train_vision(cfg, show_progress=False)
    val = result.history["val_loss"]
    # batch-norm statistics of so few steps make single epochs noisy; the best one must be clear
    assert min(val) < 0.75 * val[0]
    with open_artifact(result.path) as f:
        test_index = f["split/test_index"][:]
        assert f.attrs["cortical_scale"] == pytest.approx(0.7)
    baseline = np.mean((targets[test_index] - targets.mean(0)) ** 2)  # always answer the mean
    assert result.best_val_loss < 0.75 * baseline
    assert [p["kind"] for p in read_info(result.path).parents] == ["cortical", "images", "retina"]

    # camera images through the recorded retina give the cortical images convert wrote
    from retinakit.vision import VisionLocator

    model = load(result.path)
    assert model.retina_path == str((real_cortical.parent / "retina.h5").resolve())
    with open_artifact(real_cortical.parent / "images.h5", "images") as f:
        camera = f["images"][:8]
    through = model.to_cortical(camera)
    # the retina's float sums may round one level apart for another batch size than convert's
    assert np.abs(through.astype(int) - cortical).max() <= 1
    assert np.array_equal(model.predict_images(camera), model.predict_cortical(through))
    assert model.features_images(camera).shape == (8, 128)
    uv = VisionLocator(result.path).locate(camera[0], None)
    assert np.array_equal(uv, model.predict_cortical(model.to_cortical(camera[:1]))[0])


def test_bf16_mixed_precision_trains_and_is_recorded(blobs, tmp_path):
    out = tmp_path / "bf16.h5"
    result = train_vision(tiny_config(blobs, out, precision="bf16"), show_progress=False)
    assert read_info(out).config["precision"] == "bf16"
    assert np.isfinite(result.history["train_loss"]).all()
    fp32 = train_vision(tiny_config(blobs, tmp_path / "fp32.h5"), show_progress=False)
    # same seed, same data: the runs differ only by rounding, so the losses stay close
    assert result.history["train_loss"][0] == pytest.approx(fp32.history["train_loss"][0], rel=0.1)
    with open_artifact(out) as f:  # master weights stay fp32
        assert all(t.dtype == torch.float32 for t in read_weights(f["weights"]).values()
                   if t.is_floating_point())
        images = f["split/test_index"][:8]
    with h5py.File(blobs, "r") as fh:
        images = fh["cortical"][np.sort(images)]
    # inference runs in the numerics the model was trained (and validated) in
    model = load(out)
    assert model.precision == "bf16" and load(fp32.path).precision == "fp32"
    with torch.no_grad(), autocast(torch.device("cpu"), "bf16", inference=True):
        expected = model.net.eval()(to_input(images)).float().numpy()
    np.testing.assert_array_equal(model.predict_cortical(images), expected)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):  # bf16 units or not
        np.testing.assert_allclose(expected, model.net(to_input(images)).float().numpy(),
                                   atol=1e-4)
    as_fp32 = load(out, precision="fp32")
    with torch.no_grad():
        np.testing.assert_array_equal(as_fp32.predict_cortical(images),
                                      as_fp32.net.eval()(to_input(images)).numpy())
    assert not np.array_equal(as_fp32.predict_cortical(images), expected)
    with pytest.raises(ConfigError, match="precision must be one of fp32, bf16"):
        load(out, precision="fp16")


def test_bad_options_are_refused(blobs, tmp_path):
    with pytest.raises(ConfigError, match="arch must be one of"):
        train_vision(tiny_config(blobs, tmp_path / "x.h5", arch="vgg"), show_progress=False)
    with pytest.raises(ConfigError, match="batch_size must be >= 2"):
        train_vision(tiny_config(blobs, tmp_path / "x.h5", batch_size=1), show_progress=False)
    with pytest.raises(ConfigError, match="precision must be one of fp32, bf16, found 'fp8'"):
        train_vision(tiny_config(blobs, tmp_path / "x.h5", precision="fp8"), show_progress=False)
    with pytest.raises(ConfigError, match="precise_bn must be >= 0 "):
        train_vision(tiny_config(blobs, tmp_path / "x.h5", precise_bn=-1), show_progress=False)
    with pytest.raises(ArtifactError, match="expected a retinakit 'cortical' artifact"):
        train_vision(tiny_config(tmp_path / "missing.h5", tmp_path / "x.h5"), show_progress=False)


def test_train_vision_and_bench_commands(blobs, tmp_path):
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    runner = CliRunner()
    out = tmp_path / "cli.h5"
    args = [
        "train-vision",
        str(blobs),
        "--arch",
        "resnet128",
        "--out",
        str(out),
        "--epochs",
        "1",
        "--batch-size",
        "16",
        "--device",
        "cpu",
        "--num-threads",
        "1",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"wrote {out}: 1 epochs" in result.output
    assert read_info(out, "vision_model").config["epochs"] == 1
    assert read_info(out, "vision_model").config["lr_patience"] == 10
    shown = runner.invoke(app, ["inspect", str(out)], terminal_width=200)
    assert shown.exit_code == 0 and "history" in shown.output and "val_loss" in shown.output
    history = json.loads(runner.invoke(app, ["inspect", str(out), "--json"]).output)["history"]
    with open_artifact(out) as f:
        assert history["val_loss"] == f["history/val_loss"][:].tolist() and history["epoch"] == [1]
    bad = runner.invoke(app, [*args[:3], "vgg", *args[4:]])
    assert bad.exit_code == 1
    assert "arch must be one of ['resnet128', 'resnet128_coord'," in bad.output
    bad = runner.invoke(app, [*args, "--min-lr", "0.01"])
    assert bad.exit_code == 1
    assert bad.output.strip() == "error: min_lr must be >= 0 and below lr (0.01), found 0.01"
    bad = runner.invoke(app, [*args, "--precise-bn", "-3"])
    assert bad.exit_code == 1
    assert bad.output.strip() == "error: precise_bn must be >= 0 (0: off), found -3"
    precise = runner.invoke(app, [*args[:5], str(tmp_path / "p.h5"), *args[6:],
                                  "--precise-bn", "2"])
    assert precise.exit_code == 0, precise.output
    assert read_info(tmp_path / "p.h5", "vision_model").config["precise_bn"] == 2
    bench = runner.invoke(
        app,
        [
            "bench",
            "vision",
            "--height",
            "16",
            "--width",
            "24",
            "--batch-size",
            "4",
            "--steps",
            "1",
            "--warmup",
            "0",
            "--device",
            "cpu",
            "--num-threads",
            "1",
            "--json",
            "-",
        ],
    )
    assert bench.exit_code == 0, bench.output
    record = json.loads(bench.stdout)  # '-': the JSON alone on stdout
    assert record["bench"] == "vision" and record["options"]["batch_size"] == 4
    rows = {(r["architecture"], r["precision"]): r for r in record["rows"]}
    assert set(rows) == {(a, p) for a in ("resnet64", "resnet128") for p in ("fp32", "bf16")}
    assert rows[("resnet64", "fp32")]["n_parameters"] == 154_178
    assert all(r["train_images_per_s"] > 0 and r["infer_images_per_s"] > 0 for r in rows.values())


def test_min_lr_ends_the_run_at_the_plateau_that_would_go_below_it(blobs, tmp_path):
    # patience 0: every epoch that is not a new best divides the learning rate by 10 (a rate
    # this high gives such epochs soon)
    options = dict(epochs=8, lr=0.3, lr_patience=0)
    free = train_vision(tiny_config(blobs, tmp_path / "free.h5", **options), show_progress=False)
    lrs = free.history["lr"]
    assert not free.converged and lrs[-1] < 1e-3  # it went below 1e-3 within its 8 epochs
    stop = train_vision(tiny_config(blobs, tmp_path / "stop.h5", min_lr=1e-3, **options),
                        show_progress=False)
    # the same epochs until the one after which the rate fell below 1e-3, then no more
    expected = next(i for i, lr in enumerate(lrs) if lr < 1e-3 * 0.999)
    assert stop.converged and 0 < stop.epochs_done == expected < 8
    for name in ("lr", "train_loss", "val_loss"):
        assert stop.history[name] == free.history[name][:expected], name
    # a converged run is finished for any larger --epochs
    again = train_vision(tiny_config(blobs, tmp_path / "stop.h5", min_lr=1e-3,
                                     **{**options, "epochs": 20}), resume=True, show_progress=False)
    assert again.epochs_done == expected and again.history == stop.history
    with open_artifact(tmp_path / "stop.h5") as f:
        assert f.attrs["stop_reason"] == "converged"
        assert json.loads(f.attrs["config"])["min_lr"] == 1e-3
    with open_artifact(tmp_path / "free.h5") as f:
        assert f.attrs["stop_reason"] == "epochs"


def test_a_resumed_run_may_change_where_it_ends_and_nothing_else(blobs, tmp_path):
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    interrupt_after(2, tiny_config(blobs, cut, epochs=2))  # a 2-epoch run, killed at its end
    with pytest.raises(ConfigError, match="has 2 epochs done; --epochs must be at least that"):
        train_vision(tiny_config(blobs, cut, epochs=1), resume=True, show_progress=False)
    with pytest.raises(ConfigError, match="started with other options"):
        train_vision(tiny_config(blobs, cut, epochs=3, batch_size=8), resume=True,
                     show_progress=False)
    result = train_vision(tiny_config(blobs, cut, epochs=3, min_lr=1e-9), resume=True,
                          show_progress=False)
    assert result.epochs_done == 3 and not result.converged
    with open_artifact(full) as a, open_artifact(cut) as b:
        wa, wb = read_weights(a["weights"]), read_weights(b["weights"])
        for key in wa:
            assert torch.equal(wa[key], wb[key]), key
        config = json.loads(b.attrs["config"])
        assert (config["epochs"], config["min_lr"]) == (3, 1e-9)  # what the run came to


def _stop_at(epoch: int, batch: int, action):
    """A batch_callback that runs ``action`` after that batch of that epoch."""
    def callback(e: int, b: int) -> None:
        if (e, b) == (epoch, batch):
            action()
    return callback


def _raise_interrupt() -> None:
    raise KeyboardInterrupt


def _full_and_stopped_at_2_2(blobs, tmp_path, epochs: int):
    """An uninterrupted run, and the same run (checkpointed after every batch) stopped after
    batch 2 of epoch 2: (full path, stopped path, the stopped run's config)."""
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=epochs), show_progress=False)
    cut = tmp_path / "cut.h5"
    cfg = tiny_config(blobs, cut, epochs=epochs, checkpoint_minutes=1e-9)
    with pytest.raises(KeyboardInterrupt):
        train_vision(cfg, show_progress=False, batch_callback=_stop_at(2, 2, _raise_interrupt))
    return full, cut, cfg


def test_a_run_stopped_mid_epoch_resumes_from_that_batch(blobs, tmp_path, capsys):
    # 64 training rows in batches of 16: 4 batches an epoch
    full, cut, cfg = _full_and_stopped_at_2_2(blobs, tmp_path, epochs=3)
    with h5py.File(partial_path_for(cut)) as f:
        assert (f.attrs["epochs_done"], f.attrs["batches_done"]) == (1, 2)
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    shown = CliRunner().invoke(app, ["inspect", str(partial_path_for(cut))], terminal_width=400)
    assert "epoch 2 under way: its first 2 batches of 16 are saved" in shown.output
    capsys.readouterr()
    # checkpoint_minutes only says how to run: resuming with another value is the same run
    train_vision(replace(cfg, checkpoint_minutes=0), resume=True, show_progress=False)
    err = " ".join(capsys.readouterr().err.split())
    assert f"resuming {partial_path_for(cut)} in epoch 2, after 32 of its images" in err
    assert_same_training(full, cut)


def test_ctrl_c_mid_epoch_saves_at_the_next_batch_then_stops(blobs, tmp_path):
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    cfg = tiny_config(blobs, cut, epochs=3, checkpoint_minutes=0)  # no timed checkpoints
    ctrl_c = _stop_at(2, 1, lambda: os.kill(os.getpid(), signal.SIGINT))
    # with a handler of the test's own, however the suite was launched (SIGINT may start
    # ignored, which training leaves ignored: test_progress.py)
    with sigint_handled(own_sigint_handler):
        with pytest.raises(Interrupted):
            train_vision(cfg, show_progress=False, batch_callback=ctrl_c)
        assert signal.getsignal(signal.SIGINT) is own_sigint_handler  # the one before, put back
    with h5py.File(partial_path_for(cut)) as f:  # the batch after the signal was saved
        assert (f.attrs["epochs_done"], f.attrs["batches_done"]) == (1, 2)
    train_vision(cfg, resume=True, show_progress=False)
    assert_same_training(full, cut)


_CHILD_MID_EPOCH = """
import json, sys, time
from retinakit.vision import TrainVisionConfig, train_vision
def wait_after(epoch, batch):
    if (epoch, batch) == (2, 3):
        print("checkpointed", flush=True)
        time.sleep(60)
train_vision(TrainVisionConfig(**json.loads(sys.argv[1])), show_progress=False,
             batch_callback=wait_after)
"""


@pytest.mark.integration  # killed and resumed in a subprocess: make test-integration
def test_sigkill_mid_epoch_then_resume_gives_the_same_weights(blobs, tmp_path):
    from dataclasses import asdict

    from tests.killing import run_and_kill

    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    cfg = tiny_config(blobs, cut, epochs=3, checkpoint_minutes=1e-9)
    run_and_kill(_CHILD_MID_EPOCH, [json.dumps(asdict(cfg))], cut, "late")
    with h5py.File(partial_path_for(cut)) as f:
        assert (f.attrs["epochs_done"], f.attrs["batches_done"]) == (1, 3)
    train_vision(cfg, resume=True, show_progress=False)
    assert_same_training(full, cut)


def test_an_unreadable_mid_epoch_checkpoint_restarts_that_epoch(blobs, tmp_path, capsys):
    from retinakit.vision.store import checkpoint_slot

    full, cut, cfg = _full_and_stopped_at_2_2(blobs, tmp_path, epochs=2)
    with h5py.File(partial_path_for(cut), "a") as f:
        blob = f["checkpoint"][checkpoint_slot(2)]
        blob[: len(blob) // 2] = 0  # torn
    capsys.readouterr()
    train_vision(cfg, resume=True, show_progress=False)
    err = " ".join(capsys.readouterr().err.split())
    assert "the mid-epoch checkpoint of epoch 2 is unreadable: that epoch starts again" in err
    assert_same_training(full, cut)


def test_resume_with_more_epochs_trains_a_finished_run_on(blobs, tmp_path, capsys):
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3), show_progress=False)
    cut = tmp_path / "cut.h5"
    train_vision(tiny_config(blobs, cut, epochs=2), show_progress=False)  # finished at 2
    first_id = read_info(cut).id
    with pytest.raises(ConfigError, match="is finished after 2 epochs; --epochs above that"):
        train_vision(tiny_config(blobs, cut, epochs=2, min_lr=1e-9), resume=True,
                     show_progress=False)
    with pytest.raises(ConfigError, match="made with other options"):
        train_vision(tiny_config(blobs, cut, epochs=3, lr=0.02), resume=True,
                     show_progress=False)
    capsys.readouterr()
    result = train_vision(tiny_config(blobs, cut, epochs=3), resume=True, show_progress=False)
    assert "training " + str(cut) + " on from epoch 2" in " ".join(capsys.readouterr().err.split())
    assert result.epochs_done == 3 and not partial_path_for(cut).exists()
    assert_same_training(full, cut)
    info = read_info(cut)
    assert info.id != first_id and info.attrs["extended_from"] == first_id
    assert info.config["epochs"] == 3
    # finished at its --epochs again: the same options return it as it is
    again = train_vision(tiny_config(blobs, cut, epochs=3), resume=True, show_progress=False)
    assert again.epochs_done == 3 and read_info(cut).id == info.id


def test_reestimated_batch_norm_holds_the_statistics_of_the_batches_seen(blobs):
    """One batch of every training image: bn1's running mean and (unbiased) variance become
    exactly those of its input over that batch; the layers' momentum is restored."""
    model = build_model("resnet64")
    with CorticalData(blobs) as data:
        images, _ = data.read(0, 64)
    x = to_input(images)
    with torch.no_grad():
        seen = model.conv1(model._normalise(x))
    used = reestimate_batch_norm(model, iter([(images, None), (images[:2], None)]), 1,
                                 torch.device("cpu"))
    assert used == 1  # only the first batch was asked for
    assert torch.allclose(model.bn1.running_mean, seen.mean(dim=(0, 2, 3)), atol=1e-6)
    assert torch.allclose(model.bn1.running_var, seen.var(dim=(0, 2, 3), unbiased=True),
                          rtol=1e-5)
    assert model.bn1.momentum == 0.1 and model.bn1.num_batches_tracked == 0


def test_precise_bn_changes_the_validation_not_the_training(blobs, tmp_path):
    plain, precise = tmp_path / "plain.h5", tmp_path / "precise.h5"
    train_vision(tiny_config(blobs, plain, epochs=2), show_progress=False)
    train_vision(tiny_config(blobs, precise, epochs=2, precise_bn=2), show_progress=False)
    with open_artifact(plain) as a, open_artifact(precise) as b:
        # the training normalises by each batch's own statistics: the same losses and weights
        assert np.array_equal(a["history/train_loss"][:], b["history/train_loss"][:])
        assert not np.array_equal(a["history/val_loss"][:], b["history/val_loss"][:])
        wa, wb = read_checkpoint(a, 2)["model"], read_checkpoint(b, 2)["model"]
        for key in wa:
            same = torch.equal(wa[key], wb[key])
            assert same != key.endswith(("running_mean", "running_var")), key
        assert "precise_bn" not in json.loads(a.attrs["config"])  # off: as runs before it
        assert json.loads(b.attrs["config"])["precise_bn"] == 2
    # the validation loss is the one the saved weights give
    model = load(precise)
    with CorticalData(blobs) as data, open_artifact(precise) as f:
        test = f["split/test_index"][:]
        best = float(f.attrs["best_val_loss"])
        images, targets = data.read(0, data.n_rows)
    mse = float(((model.predict_cortical(images[test]) - targets[test]) ** 2).mean())
    assert mse == pytest.approx(best, rel=1e-5)


@pytest.mark.parametrize("batch", [2, 4])  # mid-pass; after the last batch, before validation
def test_a_precise_bn_run_stopped_and_resumed_equals_an_uninterrupted_one(blobs, tmp_path,
                                                                          batch):
    full = tmp_path / "full.h5"
    train_vision(tiny_config(blobs, full, epochs=3, precise_bn=2), show_progress=False)
    cut = tmp_path / "cut.h5"
    cfg = tiny_config(blobs, cut, epochs=3, precise_bn=2, checkpoint_minutes=1e-9)
    with pytest.raises(KeyboardInterrupt):
        train_vision(cfg, show_progress=False, batch_callback=_stop_at(2, batch, _raise_interrupt))
    with pytest.raises(ConfigError, match="started with other options"):
        train_vision(replace(cfg, precise_bn=0), resume=True, show_progress=False)
    train_vision(cfg, resume=True, show_progress=False)
    assert_same_training(full, cut)
