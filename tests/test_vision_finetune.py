"""A model's held-out rows in files made from its data: `train-vision --init-from` (starting
weights, normalisation, the inherited split, refusals) and `evaluate` on such files."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.artifacts import partial_path_for, read_info
from retinakit.data.merge import merge
from retinakit.errors import ConfigError
from retinakit.vision import EvaluateVisionConfig, evaluate_vision, train_vision
from retinakit.vision.store import read_weights
from retinakit_cli.main import app
from tests.test_vision_train import tiny_config, write_blob_cortical

torch.set_num_threads(1)
runner = CliRunner()
SIZE = (16, 24)


@pytest.fixture(scope="module")
def started(tmp_path_factory) -> dict[str, Path]:
    """Three small cortical files and a model trained on the merge of the first two."""
    folder = tmp_path_factory.mktemp("finetune")
    a = write_blob_cortical(folder / "a.h5", n=48, size=SIZE)
    b = write_blob_cortical(folder / "b.h5", n=32, size=SIZE, seed=1)
    c = write_blob_cortical(folder / "c.h5", n=40, size=SIZE, seed=2)
    ab = merge([a, b], folder / "ab.h5", progress=False)
    model = train_vision(tiny_config(ab, folder / "ab_model.h5", epochs=1),
                         show_progress=False).path
    return {"a": a, "b": b, "c": c, "ab": ab, "model": model, "folder": folder}


def _split(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with h5py.File(path, "r") as fh:
        return fh["split/train_index"][:], fh["split/test_index"][:]


def _rows(path: Path, index: np.ndarray) -> np.ndarray:
    """The cortical images at ``index`` (to compare rows across files)."""
    with h5py.File(path, "r") as fh:
        return fh["cortical"][:][index]


def test_same_data_keeps_split_normalisation_and_starts_from_the_weights(started, tmp_path):
    # lr ~ 0, no momentum or decay: the trained weights come out (batch-norm statistics aside)
    cfg = tiny_config(started["ab"], tmp_path / "ft.h5", epochs=1, lr=1e-12, momentum=0.0,
                      weight_decay=0.0, init_from=str(started["model"]))
    out = train_vision(cfg, show_progress=False).path
    for old, new in zip(_split(started["model"]), _split(out), strict=True):
        np.testing.assert_array_equal(old, new)
    with h5py.File(started["model"], "r") as fa, h5py.File(out, "r") as fb:
        np.testing.assert_array_equal(fa["normalisation/mean"][:], fb["normalisation/mean"][:])
        assert fb["split"].attrs["inherited_from"] == read_info(started["model"]).id
        before, after = read_weights(fa["weights"]), read_weights(fb["weights"])
    convs = [k for k in before if k.endswith("weight") and before[k].ndim == 4]
    assert convs
    for key in convs:
        torch.testing.assert_close(after[key], before[key], atol=1e-6, rtol=0)
    fresh = train_vision(tiny_config(started["ab"], tmp_path / "fresh.h5", epochs=1, lr=1e-12,
                                     momentum=0.0, weight_decay=0.0), show_progress=False).path
    with h5py.File(fresh, "r") as fh:
        assert not torch.allclose(read_weights(fh["weights"])[convs[0]], before[convs[0]])
    parents = [p["id"] for p in read_info(out).parents]
    assert read_info(started["model"]).id in parents


@pytest.mark.parametrize("layout", ["nested", "flat"])
def test_merged_with_new_data_keeps_the_old_held_out_images_out(started, tmp_path, layout):
    # nested: merge(ab, c); flat: merge(a, b, c) (ab's own inputs)
    inputs = [started["ab"], started["c"]] if layout == "nested" else [
        started["a"], started["b"], started["c"]]
    abc = merge(inputs, tmp_path / "abc.h5", progress=False)
    out = train_vision(tiny_config(abc, tmp_path / "ft.h5", epochs=1,
                                   init_from=str(started["model"])), show_progress=False).path
    old_train, old_test = _split(started["model"])
    new_train, new_test = _split(out)
    n_ab = 80  # ab's rows come first in either layout
    np.testing.assert_array_equal(new_test[new_test < n_ab], old_test)
    np.testing.assert_array_equal(new_train[new_train < n_ab], old_train)
    np.testing.assert_array_equal(_rows(abc, old_test), _rows(started["ab"], old_test))
    # c's rows are split by episode, some held out, no episode on both sides
    with h5py.File(abc, "r") as fh:
        episode = fh["labels/episode"][:]
    c_test, c_train = new_test[new_test >= n_ab], new_train[new_train >= n_ab]
    assert len(c_test) > 0 and len(c_train) > 0
    assert not set(episode[c_test]) & set(episode[c_train])
    assert len(new_train) + len(new_test) == 120
    # the starting model tested on the bigger file: its own held-out rows and all of c
    res = evaluate_vision(EvaluateVisionConfig(model=str(started["model"]), data=str(abc)),
                          show_progress=False)
    assert res.metrics["subset"] == "test split + new inputs"
    np.testing.assert_array_equal(res.index, np.concatenate([old_test, np.arange(n_ab, 120)]))
    # the starting model's data (ab) was learnt from: evaluate refuses it as a test set
    with pytest.raises(ConfigError, match="part of the model's training data"):
        evaluate_vision(EvaluateVisionConfig(model=str(out), data=str(started["ab"])),
                        show_progress=False)


def test_a_merge_of_a_merge_keeps_the_old_held_out_images_out(started, tmp_path):
    # merge(merge(ab, c), d): the model's data two merges down (a merge of a merge of it)
    abc = merge([started["ab"], started["c"]], tmp_path / "abc.h5", progress=False)
    d = write_blob_cortical(tmp_path / "d.h5", n=24, size=SIZE, seed=3)
    abcd = merge([abc, d], tmp_path / "abcd.h5", progress=False)
    out = train_vision(tiny_config(abcd, tmp_path / "ft.h5", epochs=1,
                                   init_from=str(started["model"])), show_progress=False).path
    old_train, old_test = _split(started["model"])
    new_train, new_test = _split(out)
    n_ab = 80
    np.testing.assert_array_equal(new_test[new_test < n_ab], old_test)
    np.testing.assert_array_equal(new_train[new_train < n_ab], old_train)
    np.testing.assert_array_equal(_rows(abcd, old_test), _rows(started["ab"], old_test))
    assert len(new_train) + len(new_test) == 144
    assert len(new_test[new_test >= n_ab]) > 0  # c and d: a fresh split of their own
    with h5py.File(out, "r") as fh:
        assert fh["split"].attrs["inherited_from"] == read_info(started["model"]).id


def test_its_data_collected_again_keeps_the_old_held_out_images_out(started, tmp_path):
    # the same seeds on another machine: the same rows under new ids, found by their
    # fingerprints, as the whole file or as one input of a merge with new data
    a2 = write_blob_cortical(tmp_path / "a.h5", n=48, size=SIZE)
    b2 = write_blob_cortical(tmp_path / "b.h5", n=32, size=SIZE, seed=1)
    ab2 = merge([a2, b2], tmp_path / "ab.h5", progress=False)
    assert read_info(ab2).id != read_info(started["ab"]).id
    old_train, old_test = _split(started["model"])
    again = train_vision(tiny_config(ab2, tmp_path / "again.h5", epochs=1,
                                     init_from=str(started["model"])), show_progress=False).path
    for old, new in zip((old_train, old_test), _split(again), strict=True):
        np.testing.assert_array_equal(old, new)
    res = evaluate_vision(EvaluateVisionConfig(model=str(started["model"]), data=str(ab2)),
                          show_progress=False)
    assert res.metrics["subset"] == "test split"
    np.testing.assert_array_equal(res.index, old_test)

    abc2 = merge([ab2, started["c"]], tmp_path / "abc.h5", progress=False)
    out = train_vision(tiny_config(abc2, tmp_path / "ft.h5", epochs=1,
                                   init_from=str(started["model"])), show_progress=False).path
    new_train, new_test = _split(out)
    n_ab = 80
    np.testing.assert_array_equal(new_test[new_test < n_ab], old_test)
    np.testing.assert_array_equal(new_train[new_train < n_ab], old_train)
    assert len(new_test[new_test >= n_ab]) > 0  # c: a fresh split of its own
    # other data of the same size is not taken for it
    other = write_blob_cortical(tmp_path / "other.h5", n=80, size=SIZE, seed=7)
    fresh = train_vision(tiny_config(other, tmp_path / "o.h5", epochs=1,
                                     init_from=str(started["model"])), show_progress=False).path
    unrelated = train_vision(tiny_config(other, tmp_path / "u.h5", epochs=1),
                             show_progress=False).path
    for ours, theirs in zip(_split(fresh), _split(unrelated), strict=True):
        np.testing.assert_array_equal(ours, theirs)


def test_data_sharing_only_some_inputs_is_refused_without_a_partial_file(started, tmp_path):
    ac = merge([started["a"], started["c"]], tmp_path / "ac.h5", progress=False)
    out = tmp_path / "ft.h5"
    with pytest.raises(ConfigError, match="shares some but not all"):
        train_vision(tiny_config(ac, out, init_from=str(started["model"])), show_progress=False)
    assert not out.exists() and not partial_path_for(out).exists()
    with pytest.raises(ConfigError, match="shares some but not all"):
        evaluate_vision(EvaluateVisionConfig(model=str(started["model"]), data=str(ac)),
                        show_progress=False)


def test_unrelated_data_gets_a_fresh_split(started, tmp_path):
    out = train_vision(tiny_config(started["c"], tmp_path / "ft.h5", epochs=1,
                                   init_from=str(started["model"])), show_progress=False).path
    fresh = train_vision(tiny_config(started["c"], tmp_path / "fresh.h5", epochs=1),
                         show_progress=False).path
    for ours, theirs in zip(_split(out), _split(fresh), strict=True):
        np.testing.assert_array_equal(ours, theirs)


def test_another_architecture_or_image_size_is_refused(started, tmp_path):
    with pytest.raises(ConfigError, match="is a resnet128, not a resnet64"):
        train_vision(tiny_config(started["ab"], tmp_path / "x.h5", arch="resnet64",
                                 init_from=str(started["model"])), show_progress=False)
    other = write_blob_cortical(tmp_path / "big.h5", n=24, size=(20, 32))
    with pytest.raises(ConfigError, match="was trained on retina images 16x24"):
        train_vision(tiny_config(other, tmp_path / "y.h5", init_from=str(started["model"])),
                     show_progress=False)


def test_cli_init_from(started, tmp_path):
    out = tmp_path / "ft.h5"
    common = [str(started["ab"]), "--arch", "resnet128", "--epochs", "1", "--batch-size", "16",
              "--num-threads", "1", "--device", "cpu", "--out", str(out)]
    missing = runner.invoke(app, ["train-vision", *common, "--init-from", str(tmp_path / "no.h5")])
    assert missing.exit_code != 0
    assert "no.h5" in missing.output and "Traceback" not in missing.output
    done = runner.invoke(app, ["train-vision", *common, "--init-from", str(started["model"])])
    assert done.exit_code == 0, done.output
    assert "held out by the starting model's split" in " ".join(done.output.split())
    assert read_info(out).config["init_from"] == str(started["model"])
