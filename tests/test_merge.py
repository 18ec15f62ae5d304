"""`retinakit merge`: rows, renumbered episodes, source labels, refusals; evaluation per input."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from retinakit.artifacts import read_info
from retinakit.data.collect import CollectConfig, collect
from retinakit.data.merge import merge
from retinakit.errors import ConfigError
from retinakit.vision import EvaluateVisionConfig, evaluate_vision, train_vision
from retinakit_cli.main import app
from tests.test_vision_train import tiny_config, write_blob_cortical

torch.set_num_threads(1)
runner = CliRunner()
TINY = {"width": 64, "height": 40, "renderer": "tiny", "episode_length": 3}


@pytest.fixture(scope="module")
def two_collects(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("merge_images")
    a = collect(CollectConfig(n=6, seed=3, **TINY), folder / "a.h5", progress=False)
    b = collect(CollectConfig(n=5, seed=4, **TINY), folder / "b.h5", progress=False)
    return a, b


def test_images_are_concatenated_with_distinct_episodes(two_collects, tmp_path) -> None:
    a, b = two_collects
    out = merge([a, b], tmp_path / "ab.h5", progress=False)
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb, h5py.File(out, "r") as fo:
        assert fo["images"].chunks == fa["images"].chunks  # copied chunk by chunk
        np.testing.assert_array_equal(fo["images"][:], np.r_[fa["images"][:], fb["images"][:]])
        for name in ("target_uv", "ee_xy", "object_xyz", "step", "guided"):
            np.testing.assert_array_equal(
                fo[f"labels/{name}"][:], np.r_[fa[f"labels/{name}"][:], fb[f"labels/{name}"][:]]
            )
        np.testing.assert_array_equal(fo["labels/episode"][:], [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3])
        np.testing.assert_array_equal(fo["labels/source"][:], [0] * 6 + [1] * 5)
        np.testing.assert_array_equal(
            fo["camera/view_matrix"][:],
            np.r_[fa["camera/view_matrix"][:], fb["camera/view_matrix"][:]],
        )
        assert (fo.attrs["width"], fo.attrs["height"], fo.attrs["n"]) == (64, 40, 11)
        assert fo.attrs["rows_done"] == 11 and fo.attrs["renderer"] == "tiny"
    info = read_info(out, "images")
    assert info.config == {"inputs": [str(a), str(b)]}
    assert [p["id"] for p in info.parents] == [read_info(a).id, read_info(b).id]


def test_a_label_missing_from_one_input(tmp_path) -> None:
    """Labels not in every input are dropped; a missing `guided` means never guided."""
    a = write_blob_cortical(tmp_path / "a.h5", n=8, size=(16, 24))
    b = write_blob_cortical(tmp_path / "b.h5", n=4, size=(16, 24), seed=1)
    with h5py.File(b, "a") as fh:
        fh["labels"].create_dataset("guided", data=np.ones(4, np.uint8))
        fh["labels"].create_dataset("extra", data=np.zeros(4, np.float32))
    out = merge([a, b], tmp_path / "ab.h5", progress=False)
    with h5py.File(out, "r") as fo:
        assert "extra" not in fo["labels"]
        np.testing.assert_array_equal(fo["labels/guided"][:], [0] * 8 + [1] * 4)
        np.testing.assert_array_equal(fo["labels/episode"][:], np.r_[np.arange(8) // 4,
                                                                     2 + np.arange(4) // 4])
    # A merge of a merge: sources are those of the new inputs.
    again = merge([out, a], tmp_path / "aba.h5", progress=False)
    with h5py.File(again, "r") as fo:
        np.testing.assert_array_equal(fo["labels/source"][:], [0] * 12 + [1] * 8)
        np.testing.assert_array_equal(fo["labels/guided"][:], [0] * 8 + [1] * 4 + [0] * 8)
        np.testing.assert_array_equal(np.unique(fo["labels/episode"][:]), np.arange(5))


def test_datasets_that_do_not_match_are_refused(two_collects, tmp_path) -> None:
    a, _ = two_collects
    small = write_blob_cortical(tmp_path / "small.h5", n=4, size=(16, 24))
    big = write_blob_cortical(tmp_path / "big.h5", n=4, size=(18, 24))
    with pytest.raises(ConfigError, match="cannot be merged with the 'images' artifact"):
        merge([a, small], tmp_path / "x.h5")
    with h5py.File(big, "a") as fh:
        fh.attrs["cortical_height"] = 18
    with h5py.File(small, "a") as fh:
        fh.attrs["cortical_height"] = 16
    with pytest.raises(ConfigError, match="cortical_height is 18, .* has 16"):
        merge([small, big], tmp_path / "x.h5")
    with pytest.raises(ConfigError, match="is one of the inputs"):
        merge([small, small], small)
    result = runner.invoke(app, ["merge", str(a), "--out", str(tmp_path / "x.h5")])
    assert result.exit_code == 1
    assert result.output.strip() == "error: merge: expected 2 to 255 input files, found 1"
    result = runner.invoke(app, ["merge", str(a), str(tmp_path / "missing.h5"), "--out",
                                 str(tmp_path / "x.h5")])
    assert result.exit_code == 1 and "missing.h5" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()


def test_evaluation_of_a_merged_dataset_reports_each_input(tmp_path) -> None:
    a = write_blob_cortical(tmp_path / "a.h5", n=48, size=(16, 24))
    b = write_blob_cortical(tmp_path / "b.h5", n=32, size=(16, 24), seed=1)
    mixed = merge([a, b], tmp_path / "mixed.h5", progress=False)
    model = train_vision(tiny_config(mixed, tmp_path / "vision.h5", epochs=1),
                         show_progress=False).path
    res = evaluate_vision(EvaluateVisionConfig(model=str(model), data=str(mixed), device="cpu"),
                          show_progress=False)
    rows = res.metrics["by_source"]
    assert [r["input"] for r in rows] == [str(a), str(b)]
    assert sum(r["n"] for r in rows) == res.metrics["n"]
    with h5py.File(mixed, "r") as fh:
        source = fh["labels/source"][:][res.index]
    err = np.abs(res.predictions - res.targets).astype(np.float64)
    for row in rows:
        assert row["mae"] == pytest.approx(err[source == row["source"]].mean())
    with pytest.raises(ConfigError, match="part of the model's training data"):
        evaluate_vision(EvaluateVisionConfig(model=str(model), data=str(a)), show_progress=False)
