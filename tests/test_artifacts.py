"""The artifact layer: round trips, validation errors, atomic and resumable writes, streaming."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pytest

from retinakit.artifacts import (
    CHECKPOINTS_ATTR,
    FORMAT,
    SCHEMA_VERSIONS,
    ArtifactWriter,
    append_compressed_rows,
    append_rows,
    checkpoint,
    compress_row,
    create_images,
    create_rows,
    file_sha256,
    iter_rows,
    locate_parent,
    open_artifact,
    parent_record,
    partial_path_for,
    read_info,
    read_json,
    rows_intact,
    software_versions,
    truncate_rows,
    write_json,
)
from retinakit.config import config_from_dict, config_to_dict
from retinakit.errors import ArtifactError, ConfigError


@dataclass
class ToyConfig:
    n: int = 3
    size: tuple[int, int] = (4, 5)
    name: str = "toy"
    path: Path = Path("x.h5")
    extra: dict = field(default_factory=dict)


def write_toy(path: Path, *, seed: int = 7, parents=(), rows: int = 5) -> np.ndarray:
    data = np.arange(rows * 4 * 5 * 3, dtype=np.uint8).reshape(rows, 4, 5, 3)
    with ArtifactWriter(path, "images", config=ToyConfig(), seed=seed, parents=parents) as w:
        dset = create_images(w.file, "images", 4, 5)
        append_rows(dset, data[:2])
        append_rows(dset, data[2:])
        w.file.create_dataset("labels/target_uv", data=np.ones((rows, 2), np.float32))
    return data


def test_round_trip_arrays_and_attributes(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    data = write_toy(path)
    info = read_info(path, "images")
    assert info.kind == "images"
    assert info.schema_version == SCHEMA_VERSIONS["images"]
    assert info.seed == 7
    assert len(info.id) == 16 and int(info.id, 16) >= 0
    assert info.created_utc.endswith("+00:00")
    assert info.config == {"n": 3, "size": [4, 5], "name": "toy", "path": "x.h5", "extra": {}}
    assert info.parents == []
    assert info.software["numpy"] == np.__version__
    assert info.software["h5py"] == h5py.__version__
    assert info.complete is True
    with open_artifact(path, "images") as fh:
        assert fh.attrs["format"] == FORMAT
        np.testing.assert_array_equal(fh["images"][:], data)
        assert fh["images"].chunks == (1, 4, 5, 3)
        assert fh["images"].compression == "gzip"
        np.testing.assert_array_equal(fh["labels/target_uv"][:], np.ones((5, 2), np.float32))


def test_config_round_trip_restores_tuples() -> None:
    cfg = ToyConfig(n=9, size=(1, 2))
    back = config_from_dict(ToyConfig, json.loads(json.dumps(config_to_dict(cfg))))
    assert back == ToyConfig(n=9, size=(1, 2), path="x.h5")


def test_parents_record_kind_id_path_and_sha(tmp_path: Path) -> None:
    first = tmp_path / "first.h5"
    write_toy(first)
    record = parent_record(first)
    second = tmp_path / "second.h5"
    write_toy(second, parents=[record])
    parents = read_info(second).parents
    assert parents == [
        {
            "kind": "images",
            "id": read_info(first).id,
            "path": str(first.resolve()),
            "sha256": file_sha256(first),
        }
    ]


def test_parents_are_found_in_a_moved_run_folder(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    write_toy(run / "first.h5")
    record = parent_record(run / "first.h5")
    assert locate_parent(record, run) == Path(record["path"])
    moved = tmp_path / "moved"
    run.rename(moved)
    assert locate_parent(record, moved) == moved / "first.h5"
    assert locate_parent(record, tmp_path) is None
    write_toy(tmp_path / "first.h5")  # same name, another artifact: not the parent
    assert locate_parent(record, tmp_path) is None


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match=r"no such file \(expected a retinakit 'images'"):
        read_info(tmp_path / "missing.h5", "images")


def test_not_hdf5(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(ArtifactError, match="not an HDF5 file"):
        read_info(path)


def test_plain_hdf5_is_not_an_artifact(tmp_path: Path) -> None:
    path = tmp_path / "plain.h5"
    with h5py.File(path, "w") as fh:
        fh["x"] = np.zeros(3)
    with pytest.raises(ArtifactError, match="not a retinakit artifact.*no 'format' attribute"):
        read_info(path)


def test_wrong_kind(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path)
    with pytest.raises(
        ArtifactError, match=r"expected a retinakit 'cortical' artifact, found 'images'"
    ):
        read_info(path, "cortical")
    with pytest.raises(ArtifactError, match=r"'retina' or 'cortical'"):
        read_info(path, ("retina", "cortical"))


def test_newer_schema(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path)
    with h5py.File(path, "a") as fh:
        fh.attrs["schema_version"] = SCHEMA_VERSIONS["images"] + 1
    with pytest.raises(ArtifactError, match="newer than this retinakit supports"):
        read_info(path, "images")


def test_truncated_file(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path, rows=50)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ArtifactError, match="truncated or corrupt"):
        read_info(path, "images")


def test_write_that_raises_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    with pytest.raises(RuntimeError, match="boom"):
        with ArtifactWriter(path, "images", config={}, seed=0) as w:
            append_rows(create_rows(w.file, "images", (2, 2, 3), np.uint8), np.zeros((1, 2, 2, 3)))
            raise RuntimeError("boom")
    assert not path.exists()
    assert not partial_path_for(path).exists()


def test_failed_write_keeps_an_existing_artifact(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path, seed=1)
    with pytest.raises(RuntimeError):
        with ArtifactWriter(path, "images", config={}, seed=2, on_existing="force"):
            raise RuntimeError("midway")
    assert read_info(path).seed == 1


def test_resumable_write_keeps_partial_and_resumes(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    config = {"n": 4}
    with pytest.raises(KeyboardInterrupt):
        with ArtifactWriter(path, "images", config=config, seed=0, resumable=True) as w:
            dset = create_rows(w.file, "rows", (3,), np.int64)
            append_rows(dset, np.arange(6).reshape(2, 3))
            checkpoint(w.file, rows_done=2)
            append_rows(dset, np.full((1, 3), -1))  # written after the last checkpoint
            raise KeyboardInterrupt
    assert not path.exists()
    assert partial_path_for(path).exists()
    with ArtifactWriter(path, "images", config=config, seed=0, resumable=True, resume=True) as w:
        assert w.resumed
        dset = w.file["rows"]
        truncate_rows(dset, int(w.file.attrs["rows_done"]))
        append_rows(dset, np.arange(6, 12).reshape(2, 3))
    with open_artifact(path, "images") as fh:
        np.testing.assert_array_equal(fh["rows"][:], np.arange(12).reshape(4, 3))
        assert CHECKPOINTS_ATTR not in fh.attrs  # bookkeeping of the partial file only
    assert not partial_path_for(path).exists()


def _resume_rows(path: Path, config: dict) -> ArtifactWriter:
    """Resume a partial file of "rows" checked by rows_intact, finishing it with 4 rows."""
    writer = ArtifactWriter(path, "images", config=config, resumable=True, resume=True,
                            check=lambda f: rows_intact(f, ["rows"], int(f.attrs["rows_done"])))
    with writer as w:
        if w.resumed:
            dset = w.file["rows"]
            truncate_rows(dset, int(w.file.attrs["rows_done"]))
        else:
            dset = create_rows(w.file, "rows", (3,), np.int64, rows_per_chunk=1)
        append_rows(dset, np.arange(3 * dset.shape[0], 12).reshape(-1, 3))
    with open_artifact(path, "images") as fh:
        np.testing.assert_array_equal(fh["rows"][:], np.arange(12).reshape(4, 3))
    return writer


@pytest.mark.parametrize("damage", ["garbage", "empty", "truncated", "no_checkpoint",
                                    "rows_missing", "chunks_missing"])
def test_damaged_partial_is_started_again_with_a_warning(tmp_path, damage, capsys):
    path = tmp_path / "a.h5"
    partial = partial_path_for(path)
    config = {"n": 4}
    with pytest.raises(KeyboardInterrupt):
        with ArtifactWriter(path, "images", config=config, resumable=True) as w:
            dset = create_rows(w.file, "rows", (3,), np.int64, rows_per_chunk=1)
            if damage != "no_checkpoint":
                append_rows(dset, np.arange(6).reshape(2, 3))
                checkpoint(w.file, rows_done=2 if damage != "rows_missing" else 3)
            raise KeyboardInterrupt
    if damage == "garbage":
        partial.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 8)
    elif damage == "empty":
        partial.write_bytes(b"")
    elif damage == "truncated":
        partial.write_bytes(partial.read_bytes()[:1000])
    elif damage == "chunks_missing":  # the index lost the entry of row 0 (a torn B-tree)
        with h5py.File(partial, "a") as fh:
            data = fh["rows"][:]
            del fh["rows"]
            rows = create_rows(fh, "rows", (3,), np.int64, rows_per_chunk=1)
            rows.resize(2, axis=0)
            rows[1] = data[1]
    capsys.readouterr()
    writer = _resume_rows(path, config)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {partial}: cannot be resumed (")
    assert err[0].endswith("); starting again")
    assert not writer.resumed and writer.restarted
    expected = {"no_checkpoint": "it was stopped before its first checkpoint",
                "rows_missing": "'rows' has 2 rows, 3 were checkpointed",
                "chunks_missing": "'rows' indexes 1 of the 2 chunks of its first 2 rows"}
    if damage in expected:
        assert writer.restarted == expected[damage]
    else:  # an empty file opens as a new, empty HDF5 file
        assert writer.restarted.startswith(("it does not open as HDF5",
                                            "its root attributes are missing"))


def test_intact_partial_resumes_without_warning(tmp_path, capsys):
    path = tmp_path / "a.h5"
    with pytest.raises(KeyboardInterrupt):
        with ArtifactWriter(path, "images", config={"n": 4}, resumable=True) as w:
            dset = create_rows(w.file, "rows", (3,), np.int64, rows_per_chunk=1)
            append_rows(dset, np.arange(6).reshape(2, 3))
            checkpoint(w.file, rows_done=2)
            raise KeyboardInterrupt
    writer = _resume_rows(path, {"n": 4})
    assert writer.resumed and writer.restarted is None
    # no warning: only where it goes on from
    assert capsys.readouterr().err == f"resuming {partial_path_for(path)}: 2 of 4 images done\n"


def test_resume_with_other_config_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    with pytest.raises(KeyboardInterrupt):
        with ArtifactWriter(path, "images", config={"n": 1}, resumable=True):
            raise KeyboardInterrupt
    with pytest.raises(ConfigError, match=r"started with other options \(n: 1 -> 2\)"):
        with ArtifactWriter(path, "images", config={"n": 2}, resumable=True, resume=True):
            pass


def test_unwritable_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ArtifactError, match="cannot create folder"):
        with ArtifactWriter(blocker / "sub" / "a.h5", "images", config={}):
            pass


def test_iter_rows_blocks(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    data = write_toy(path, rows=7)
    with open_artifact(path, "images") as fh:
        blocks = list(iter_rows(fh["images"], 3))
        assert [start for start, _ in blocks] == [0, 3, 6]
        np.testing.assert_array_equal(np.concatenate([b for _, b in blocks]), data)
        assert [s for s, _ in iter_rows(fh["images"], 2, start=1, stop=5)] == [1, 3]


def test_append_rows_checks_shape(tmp_path: Path) -> None:
    with h5py.File(tmp_path / "x.h5", "w") as fh:
        dset = create_rows(fh, "r", (2,), np.float32)
        with pytest.raises(ValueError, match=r"rows of shape \(2,\) expected, got \(3,\)"):
            append_rows(dset, np.zeros((1, 3)))


def test_rows_compressed_elsewhere_read_back_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (3, 20, 30, 3), dtype=np.uint8)
    images[1] = 7  # compressible
    with h5py.File(tmp_path / "x.h5", "w") as fh:
        dset = create_images(fh, "img", 20, 30)
        append_rows(dset, images[:1])
        assert append_compressed_rows(dset, [compress_row(im) for im in images[1:]]) == 3
        np.testing.assert_array_equal(dset[:], images)
        labels = create_rows(fh, "labels", (2,), np.float32)
        with pytest.raises(ValueError, match="one row per chunk"):
            append_compressed_rows(labels, [compress_row(np.zeros(2, np.float32))])
    with h5py.File(tmp_path / "x.h5", "r") as fh:  # a fresh reader decodes them as gzip chunks
        np.testing.assert_array_equal(fh["img"][1:], images[1:])


def test_small_rows_get_larger_chunks(tmp_path: Path) -> None:
    with h5py.File(tmp_path / "x.h5", "w") as fh:
        assert create_rows(fh, "labels", (2,), np.float32).chunks == (4096, 2)
        assert create_rows(fh, "img", (100, 200, 3), np.uint8).chunks == (1, 100, 200, 3)


def test_json_attributes(tmp_path: Path) -> None:
    with h5py.File(tmp_path / "x.h5", "w") as fh:
        write_json(fh, "history", {"loss": [1.0, 0.5]})
        assert read_json(fh, "history") == {"loss": [1.0, 0.5]}
        assert read_json(fh, "absent", default=3) == 3


def test_software_versions_names_the_stack() -> None:
    versions = software_versions()
    for key in ("python", "retinakit", "torch", "pybullet", "numpy", "h5py", "git_commit"):
        assert key in versions


def test_array_attributes_are_decoded(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path)
    with h5py.File(path, "a") as fh:
        fh.attrs["lens_box"] = np.array([1, 2, 3, 4])
        fh.attrs["scale"] = np.float32(0.5)
    info = read_info(path)
    assert info.attrs["lens_box"] == [1, 2, 3, 4]
    assert info.attrs["scale"] == 0.5


def test_a_resume_under_other_software_is_recorded(tmp_path: Path, monkeypatch) -> None:
    import retinakit.artifacts as artifacts

    path = tmp_path / "a.h5"
    for _ in range(2):  # the same software twice: nothing to record
        with pytest.raises(KeyboardInterrupt):
            with ArtifactWriter(path, "images", config={"n": 1}, resumable=True,
                                resume=True) as w:
                checkpoint(w.file)
                raise KeyboardInterrupt
    with h5py.File(partial_path_for(path)) as f:
        assert artifacts.RESUMED_SOFTWARE_ATTR not in f.attrs
        started = json.loads(f.attrs["software"])
    newer = {**started, "git_commit": "f" * 40}
    monkeypatch.setattr(artifacts, "software_versions", lambda: newer)
    with ArtifactWriter(path, "images", config={"n": 1}, resumable=True, resume=True) as w:
        assert w.resumed
    info = read_info(path)
    assert info.software == started  # the start's, as before
    (resumed,) = json.loads(info.attrs[artifacts.RESUMED_SOFTWARE_ATTR])
    assert resumed["git_commit"] == "f" * 40 and "utc" in resumed
