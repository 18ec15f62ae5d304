"""`retinakit collect`: the images artifact, its labels, workers, resume and bad options."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from retinakit.artifacts import content_digest, open_artifact, partial_path_for, read_info
from retinakit.data.collect import (
    BLOCK_SAMPLES,
    CollectConfig,
    collect,
    episode_seeds,
    guided_episode,
)
from retinakit.errors import ConfigError
from retinakit_cli.main import app
from tests.killing import assert_one_warning_at_most, run_and_kill

runner = CliRunner()

#: Tiny images; n = 7 with episodes of 3 ends in a partial episode.
SMALL = {"n": 7, "seed": 3, "width": 64, "height": 40, "renderer": "tiny", "episode_length": 3}
ROWS = ("images", "labels/target_uv", "labels/ee_xy", "labels/object_xyz", "labels/episode",
        "labels/step", "labels/guided", "camera/view_matrix", "camera/projection_matrix")
#: The zoo's dynamics agent (100k steps): a policy that really centres the camera.
ZOO_AGENT = Path(__file__).resolve().parents[1] / "model_cards/ddpg_dynamics/ddpg_dynamics.h5"


def _contents(path: Path) -> dict:
    """Every dataset and the attributes that must match (ids and timestamps aside)."""
    with h5py.File(path, "r") as fh:
        data = {name: fh[name][()] for name in ROWS}
        attrs = {k: fh.attrs[k] for k in ("config", "seed", "renderer", "width", "height",
                                          "rows_done", "kind", "complete")}
        attrs.update({f"camera.{k}": v for k, v in fh["camera"].attrs.items()})
    return {"data": data, "attrs": attrs}


def _assert_same(a: dict, b: dict) -> None:
    assert a["attrs"] == b["attrs"]
    for name in ROWS:
        np.testing.assert_array_equal(a["data"][name], b["data"][name], err_msg=name)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run with one worker."""
    out = tmp_path_factory.mktemp("ref") / "images.h5"
    return collect(CollectConfig(**SMALL), out, progress=False)


def test_layout_and_labels(reference: Path) -> None:
    info = read_info(reference, "images")
    assert info.seed == 3 and info.config["n"] == 7 and "workers" not in info.config
    with open_artifact(reference, "images") as fh:
        assert fh["images"].shape == (7, 40, 64, 3) and fh["images"].dtype == np.uint8
        assert fh["images"].chunks == (1, 40, 64, 3) and fh["images"].compression == "gzip"
        assert fh["labels/target_uv"].dtype == np.float32
        assert fh["labels/object_xyz"].shape == (7, 3)
        np.testing.assert_array_equal(fh["labels/episode"][:], [0, 0, 0, 1, 1, 1, 2])
        np.testing.assert_array_equal(fh["labels/step"][:], [0, 1, 2, 0, 1, 2, 0])
        assert (fh.attrs["renderer"], fh.attrs["width"], fh.attrs["height"]) == ("tiny", 64, 40)
        assert fh.attrs["rows_done"] == 7
        # The camera matrices reproduce the (u, v) labels from the object positions.
        proj = fh["camera/projection_matrix"][:]
        views = fh["camera/view_matrix"][:].astype(np.float64)
        xyz1 = np.c_[fh["labels/object_xyz"][:], np.ones(7)]
        clip = np.einsum("ij,njk,nk->ni", proj, views, xyz1)
        uv = np.c_[clip[:, 0] / clip[:, 3], -clip[:, 1] / clip[:, 3]]
        np.testing.assert_allclose(uv, fh["labels/target_uv"][:], atol=1e-4)
        assert np.all(np.abs(fh["labels/target_uv"][:]) < 1)
        # An episode's object stays put; the next one moves it.
        xyz = fh["labels/object_xyz"][:]
        np.testing.assert_array_equal(xyz[0], xyz[2])
        assert not np.array_equal(xyz[2], xyz[3])


def test_episode_seeds_depend_on_seed_and_episode_only() -> None:
    a, ra = episode_seeds(3, 5)
    b, rb = episode_seeds(3, 5)
    assert a == b and ra.normal() == rb.normal()
    assert episode_seeds(3, 6)[0] != a and episode_seeds(4, 5)[0] != a


def test_two_workers_give_identical_file(reference: Path, tmp_path: Path) -> None:
    out = collect(CollectConfig(**SMALL, workers=2), tmp_path / "w2.h5", progress=False)
    _assert_same(_contents(reference), _contents(out))
    # what lets a training resume on a dataset collected again (train-vision --resume)
    assert read_info(out).id != read_info(reference).id
    assert content_digest(out) == content_digest(reference)


class _Stop(KeyboardInterrupt):
    pass


def test_resume_after_interrupt_gives_same_contents(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "images.h5"

    def stop_after_first_block(rows_done: int) -> None:
        if rows_done >= 3:
            raise _Stop()

    with pytest.raises(_Stop):
        collect(CollectConfig(**SMALL), out, on_block=stop_after_first_block, progress=False)
    partial = partial_path_for(out)
    assert partial.exists() and not out.exists()
    with h5py.File(partial, "r") as fh:
        assert fh.attrs["rows_done"] == 3 and fh["images"].shape[0] == 3
    # Simulate rows written after the last flush (killed mid-block): resume cuts them off.
    with h5py.File(partial, "a") as fh:
        fh["images"].resize(5, axis=0)
    collect(CollectConfig(**SMALL), out, resume=True, progress=False)
    assert not partial.exists()
    _assert_same(_contents(reference), _contents(out))


#: A randomised collect: objects, colours, table tops, light and camera height per episode.
RANDOMISED = {**SMALL, "n": 12, "randomise": ("objects", "colours", "table", "light", "camera")}
ROWS_RANDOMISED = (*ROWS, "labels/object")


def test_randomised_collect_is_the_same_for_workers_and_resume(tmp_path: Path) -> None:
    def contents(path: Path) -> dict:
        with h5py.File(path, "r") as fh:
            return {name: fh[name][()] for name in ROWS_RANDOMISED}

    one = collect(CollectConfig(**RANDOMISED), tmp_path / "one.h5", progress=False)
    two = collect(CollectConfig(**RANDOMISED, workers=2), tmp_path / "two.h5", progress=False)

    def stop(rows_done: int) -> None:
        if rows_done >= 6:
            raise _Stop()

    resumed = tmp_path / "resumed.h5"
    with pytest.raises(_Stop):
        collect(CollectConfig(**RANDOMISED), resumed, on_block=stop, progress=False)
    collect(CollectConfig(**RANDOMISED, workers=2), resumed, resume=True, progress=False)
    reference = contents(one)
    for other in (two, resumed):
        for name, value in contents(other).items():
            np.testing.assert_array_equal(value, reference[name], err_msg=f"{other.name} {name}")
    names = set(reference["labels/object"])
    assert len(names) == 4  # one object per episode of 3
    info = read_info(one)
    assert info.config["randomise"] == list(RANDOMISED["randomise"])
    assert "index % 5 != 0" in info.config["scene"]["object_sets"]["random-train"]
    assert "wood-1" in info.config["scene"]["table_set"]["textures"]


def test_resume_with_other_options_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "images.h5"

    def stop(rows_done: int) -> None:
        raise _Stop()

    with pytest.raises(_Stop):
        collect(CollectConfig(**SMALL), out, on_block=stop, progress=False)
    with pytest.raises(ConfigError, match="started with other options"):
        collect(CollectConfig(**{**SMALL, "seed": 4}), out, resume=True, progress=False)


def test_collect_inspect_round_trip(tmp_path: Path) -> None:
    out = tmp_path / "cli.h5"
    args = ["collect", "--n", "4", "--seed", "1", "--width", "48", "--height", "32",
            "--renderer", "tiny", "--episode-length", "2", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert out.exists()
    result = runner.invoke(app, ["inspect", "--json", str(out)])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert info["kind"] == "images" and info["seed"] == 1
    assert info["config"]["width"] == 48 and info["config"]["renderer"] == "tiny"
    shapes = {d["name"]: d["shape"] for d in info["datasets"]}
    assert shapes["/images"] == [4, 32, 48, 3]
    assert shapes["/labels/target_uv"] == [4, 2]
    assert shapes["/camera/view_matrix"] == [4, 4, 4]
    assert info["attributes"]["renderer"] == "tiny"


@pytest.mark.parametrize("args, message", [
    (["--n", "0"], "error: --n: expected an integer > 0, found 0"),
    (["--n", "-5"], "error: --n: expected an integer > 0, found -5"),
    (["--renderer", "opengl"],
     "error: --renderer: expected one of auto, egl, tiny, found 'opengl'"),
    (["--object", "ball"], "error: object 'ball': no such file (as a path or in pybullet_data)"),
    (["--workers", "0"], "error: --workers: expected an integer >= 1, found 0"),
])
def test_bad_options_get_one_line_error(args: list[str], message: str, tmp_path: Path) -> None:
    result = runner.invoke(app, ["collect", "--out", str(tmp_path / "x.h5"), *args])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), result.output
    assert not (tmp_path / "x.h5").exists()


def test_unwritable_output_path(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = runner.invoke(app, ["collect", "--n", "1", "--out", str(blocker / "x.h5")])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        f"error: {blocker / 'x.h5'}: cannot create folder {blocker} (File exists)"
    ]
    result = runner.invoke(app, ["collect", "--n", "1", "--out", str(tmp_path)])
    assert result.exit_code == 1
    assert "is a folder (expected a file path" in result.output


def test_long_episode_blocks_and_resume_mid_episode(tmp_path: Path) -> None:
    """An episode longer than BLOCK_SAMPLES is written in blocks; resuming after the first
    block replays the episode's first moves and continues to the same contents."""
    cfg = {**SMALL, "n": BLOCK_SAMPLES + 3, "episode_length": BLOCK_SAMPLES + 3}
    whole = collect(CollectConfig(**cfg), tmp_path / "whole.h5", progress=False)
    blocks: list[int] = []

    def stop_after_first_block(rows_done: int) -> None:
        blocks.append(rows_done)
        raise _Stop()

    out = tmp_path / "resumed.h5"
    with pytest.raises(_Stop):
        collect(CollectConfig(**cfg), out, on_block=stop_after_first_block, progress=False)
    assert blocks == [BLOCK_SAMPLES]
    collect(CollectConfig(**cfg), out, resume=True, on_block=blocks.append, progress=False)
    assert blocks == [BLOCK_SAMPLES, BLOCK_SAMPLES + 3]
    _assert_same(_contents(whole), _contents(out))
    with h5py.File(out, "r") as fh:
        np.testing.assert_array_equal(fh["labels/step"][:], np.arange(BLOCK_SAMPLES + 3))


def test_resume_of_a_finished_file_does_nothing(reference: Path) -> None:
    before = read_info(reference).id
    assert collect(CollectConfig(**SMALL), reference, resume=True, progress=False) == reference
    assert read_info(reference).id == before


def test_guided_episodes_follow_the_policy_and_leave_random_ones_unchanged(
    tmp_path: Path,
) -> None:
    """--policy: the drawn fraction of episodes follows the zoo agent to the image centre; the
    other episodes are exactly those of a collect without a policy; two workers, same file."""
    cfg = {**SMALL, "n": 24, "episode_length": 4}
    plain = collect(CollectConfig(**cfg), tmp_path / "plain.h5", progress=False)
    guided_cfg = CollectConfig(**cfg, policy=str(ZOO_AGENT), policy_fraction=0.5)
    guided = collect(guided_cfg, tmp_path / "guided.h5", progress=False)
    with h5py.File(plain, "r") as a, h5py.File(guided, "r") as b:
        episode = b["labels/episode"][:]
        flags = b["labels/guided"][:].astype(bool)
        expected = np.array([guided_episode(guided_cfg, int(e)) for e in episode])
        np.testing.assert_array_equal(flags, expected)
        assert flags.any() and not flags.all()
        assert not a["labels/guided"][:].any()
        for name in ("images", "labels/target_uv", "labels/ee_xy", "labels/object_xyz"):
            np.testing.assert_array_equal(a[name][:][~flags], b[name][:][~flags], err_msg=name)
        # After the agent's first move the object is near the centre: random moves are not.
        uv = b["labels/target_uv"][:]
        moved = b["labels/step"][:] > 0
        guided_error = np.abs(uv[moved & flags]).sum(axis=1).mean()
        random_error = np.abs(uv[moved & ~flags]).sum(axis=1).mean()
        assert guided_error < 0.15 < random_error
    info = read_info(guided)
    assert info.config["policy"] == str(ZOO_AGENT)
    assert [p["kind"] for p in info.parents] == ["agent"]
    two = collect(CollectConfig(**cfg, policy=str(ZOO_AGENT), workers=2), tmp_path / "two.h5",
                  progress=False)
    _assert_same(_contents(guided), _contents(two))


def test_policy_must_be_a_dynamics_agent(reference: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["collect", "--n", "2", "--width", "64", "--height", "40",
                                 "--renderer", "tiny", "--policy", str(reference),
                                 "--out", str(tmp_path / "x.h5")])
    assert result.exit_code == 1
    assert "expected a retinakit 'agent' artifact, found 'images'" in result.output
    assert "Traceback" not in result.output
    with pytest.raises(ConfigError, match="--policy-fraction"):
        CollectConfig(policy=str(ZOO_AGENT), policy_fraction=1.5).validate()


# --------------------------------------------------------------------------------------------
# SIGKILL at any moment, then --resume: the same file as an uninterrupted run
# --------------------------------------------------------------------------------------------

_CHILD = """
import json, sys, time
from pathlib import Path
from retinakit.data.collect import CollectConfig, collect
config = CollectConfig(**json.loads(sys.argv[1]))
collect(config, Path(sys.argv[2]), resume=True, progress=False,
        on_block=lambda done: (print("rows_done", done, flush=True), time.sleep(60)))
"""


@pytest.mark.parametrize("moment", ["early", "late"])
def test_sigkill_then_resume_gives_the_uninterrupted_file(reference, tmp_path, moment, capsys):
    out = tmp_path / "killed.h5"
    run_and_kill(_CHILD, [json.dumps(SMALL), str(out)], out, moment)
    if moment == "late":
        with h5py.File(partial_path_for(out), "r") as fh:  # the kill left a block on disk
            assert fh.attrs["rows_done"] == 3
            partial_id = fh.attrs["id"]
    capsys.readouterr()
    collect(CollectConfig(**SMALL), out, resume=True, progress=False)
    err = capsys.readouterr().err
    if moment == "late":  # resumed, not started again: the rows kept, the same file finished
        assert "cannot be resumed" not in err, err
        assert read_info(out).id == partial_id
    else:  # killed while the layout was made: it may have to start again (one warning)
        assert_one_warning_at_most(err)
    assert not partial_path_for(out).exists()
    _assert_same(_contents(out), _contents(reference))


def test_generated_table_sets_record_their_families() -> None:
    from retinakit.data.collect import scene_record
    from retinakit.sim import HandEyeConfig
    from retinakit.sim.textures import (
        CLUTTERED_FAMILIES,
        PROCEDURAL_FAMILIES,
        TEXTURED_FAMILIES,
    )

    for table, families in (("procedural", PROCEDURAL_FAMILIES), ("textured", TEXTURED_FAMILIES),
                            ("cluttered", CLUTTERED_FAMILIES)):
        record = scene_record(HandEyeConfig(table=table, randomise=("table",)))["table_set"]
        assert record["name"] == table and record["families"] == list(families)
        assert record["first_seed"] >= 1000 and "terrazzo" not in record["families"]
