"""Faults at any moment (#55): every long stage's command, SIGKILLed at points spread over its
run (before its first flush, before its first checkpoint, mid-run, at its last block, during
the final rename, a plain kill half a second in, and a resume killed again), then rerun with
``--resume`` until it finishes, writes what an uninterrupted run writes, byte for byte (ids,
clocks and software versions aside). A kill after the first checkpoint must be resumed, not
started again: the finished file keeps the partial file's id and nothing says "cannot be
resumed". See tests/kill_harness.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from retinakit.artifacts import ArtifactWriter, append_rows, create_rows
from retinakit.retina import Retina, SSNNConfig, generate_ssnn
from tests.kill_harness import (
    agent_weights,
    assert_same_artifact,
    kill_and_resume,
    read_id,
    run_cli,
)

# Dozens of CLI processes killed and resumed: a minute of a core, so it runs beside the other
# end-to-end checks rather than in `make test`.
pytestmark = pytest.mark.integration  # make test-integration (.ci/run's second step)

W, H = 64, 40
#: collect: 24 images in episodes of 4, one block each: checkpoints 1 (the layout) .. 7.
COLLECT = ["collect", "--n", "24", "--seed", "3", "--width", str(W), "--height", str(H),
           "--renderer", "tiny", "--episode-length", "4", "--workers", "1"]
COLLECT_CHECKPOINTS = 7


def _restarted(output: str) -> bool:
    return "cannot be resumed" in output


def check_kills(argv, out, tmp_path: Path, reference: Path, ref_folder: Path,
                points: list[str], resumable_after: int, skip=()) -> None:
    """Kill ``argv`` at ``points``, resume it, compare with ``reference``; when the (last) kill
    came at or after checkpoint ``resumable_after``, the resume must have continued the
    partial file (same id, no restart warning)."""
    folder = tmp_path / "killed"
    killed = kill_and_resume(argv, out, folder, points)
    assert_same_artifact(reference, ref_folder, out(folder), folder, skip)
    last = points[-1]
    event, _, nth = last.partition(":")
    continued = (event == "checkpoint" and int(nth) > resumable_after) or event == "rename"
    if continued and killed.progress[-1]:
        assert not _restarted(killed.output), killed.output
        assert read_id(out(folder)) == killed.progress[-1]["id"]  # the same file, finished
    if event == "partial-created" or (event == "checkpoint" and int(nth) <= resumable_after):
        assert killed.progress[-1].get("checkpoints_done", 0) == 0 or \
            killed.progress[-1].get("unreadable")


# --------------------------------------------------------------------------------------------
# collect
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def collect_reference(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("collect_ref")
    run = run_cli([*COLLECT, "--out", str(folder / "images.h5")], cwd=folder)
    assert run.exitcode == 0, run.output
    return folder / "images.h5", folder


def _collect_argv(folder: Path) -> list[str]:
    return [*COLLECT, "--out", str(folder / "images.h5")]


def _collect_out(folder: Path) -> Path:
    return folder / "images.h5"


KILLS = [
    ["partial-created:1"],
    ["checkpoint:1"],
    ["seconds:0.15"],
    ["checkpoint:3"],
    ["checkpoint:5", "checkpoint:2"],
    [f"checkpoint:{COLLECT_CHECKPOINTS}"],
    ["rename:1"],
]


@pytest.mark.parametrize("points", KILLS, ids=["+".join(p) for p in KILLS])
def test_collect_killed_anywhere_resumes_to_the_uninterrupted_file(collect_reference, tmp_path,
                                                                   points):
    reference, ref_folder = collect_reference
    check_kills(_collect_argv, _collect_out, tmp_path, reference, ref_folder, points,
                resumable_after=1)


def test_collect_kill_mid_run_keeps_the_checkpointed_rows(tmp_path):
    """The partial file of a kill at the 3rd checkpoint holds its first block (4 rows); the
    resume goes on from there."""
    folder = tmp_path / "killed"
    killed = kill_and_resume(_collect_argv, _collect_out, folder, ["checkpoint:3"])
    assert killed.progress[0]["rows_done"] == 4
    assert not _restarted(killed.output)


# --------------------------------------------------------------------------------------------
# convert
# --------------------------------------------------------------------------------------------

#: convert: 24 images in batches of 4: checkpoints 1 (the layout) .. 7.
CONVERT_CHECKPOINTS = 7


@pytest.fixture(scope="module")
def convert_inputs(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("convert_inputs")
    retina = Retina.build(generate_ssnn(SSNNConfig(nodes=300, iterations=200, seed=0)),
                          image_size=(W, H)).save(folder / "retina.h5")
    rng = np.random.default_rng(0)
    images = folder / "images.h5"
    with ArtifactWriter(images, "images", config={"n": 24}, seed=0) as w:
        append_rows(create_rows(w.file, "images", (H, W, 3), "uint8"),
                    rng.integers(0, 256, (24, H, W, 3), dtype=np.uint8))
        labels = w.file.create_group("labels")
        append_rows(create_rows(labels, "target_uv", (2,), "float32"),
                    rng.uniform(-1, 1, (24, 2)).astype(np.float32))
        append_rows(create_rows(labels, "episode", (), "int32"), np.arange(24) // 4)
    return images, retina


def _convert_argv(inputs):
    images, retina = inputs

    def argv(folder: Path) -> list[str]:
        return ["convert", str(images), "--retina", str(retina), "--batch-size", "4",
                "--workers", "1", "--out", str(folder / "cortical.h5")]

    return argv


def _convert_out(folder: Path) -> Path:
    return folder / "cortical.h5"


@pytest.fixture(scope="module")
def convert_reference(convert_inputs, tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("convert_ref")
    run = run_cli(_convert_argv(convert_inputs)(folder), cwd=folder)
    assert run.exitcode == 0, run.output
    return _convert_out(folder), folder


CONVERT_KILLS = [
    ["partial-created:1"],
    ["checkpoint:1"],
    ["checkpoint:3"],
    ["checkpoint:5", "checkpoint:2"],
    [f"checkpoint:{CONVERT_CHECKPOINTS}"],
    ["rename:1"],
]


@pytest.mark.parametrize("points", CONVERT_KILLS, ids=["+".join(p) for p in CONVERT_KILLS])
def test_convert_killed_anywhere_resumes_to_the_uninterrupted_file(convert_inputs,
                                                                   convert_reference, tmp_path,
                                                                   points):
    reference, ref_folder = convert_reference
    check_kills(_convert_argv(convert_inputs), _convert_out, tmp_path, reference, ref_folder,
                points, resumable_after=1)


# --------------------------------------------------------------------------------------------
# train-agent
# --------------------------------------------------------------------------------------------

#: train-agent: 120 steps in segments of 30: checkpoint swaps 1-3 at steps 30, 60, 90 and 4
#: when the seed finishes; then the artifact's rename.
TRAIN_AGENT = ["train-agent", "--steps", "120", "--eval-every", "30", "--eval-episodes", "1",
               "--learning-starts", "30", "--buffer-size", "500", "--batch-size", "16",
               "--threads", "1"]


def _agent_argv(folder: Path) -> list[str]:
    return [*TRAIN_AGENT, "--out", str(folder / "agent.h5")]


def _agent_out(folder: Path) -> Path:
    return folder / "agent.h5"


@pytest.fixture(scope="module")
def agent_reference(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("agent_ref")
    run = run_cli(_agent_argv(folder), cwd=folder)
    assert run.exitcode == 0, run.output
    return _agent_out(folder), folder


#: The seed groups' clocks and the SB3 zips (compared by :func:`agent_weights` instead).
AGENT_SKIP = ("agents/seed_0@wall_s", "agents/seed_0/model", "agents/seed_0/best/model")

AGENT_KILLS = [
    ["train-step:10"],  # in the warm-up, before any checkpoint
    ["agent-checkpoint:1"],  # the first checkpoint not yet in place
    ["train-step:75"],  # mid-segment: the segment is trained again from step 60
    ["agent-checkpoint:3", "train-step:20"],  # the old copy's fallback (60), killed again
    ["agent-checkpoint:4"],  # the finished seed's result not yet in place
    ["rename:1"],  # the artifact written, not yet renamed
]


@pytest.mark.parametrize("points", AGENT_KILLS, ids=["+".join(p) for p in AGENT_KILLS])
def test_train_agent_killed_anywhere_trains_the_same_agent(agent_reference, tmp_path, points):
    from retinakit.agent.train import _find_checkpoint, checkpoint_dir

    reference, ref_folder = agent_reference
    folder = tmp_path / "killed"
    seen = []

    def out(f: Path) -> Path:
        found = _find_checkpoint(checkpoint_dir(_agent_out(f)) / "seed_0")
        seen.append(None if found is None else json.loads((found / "state.json").read_text()))
        return _agent_out(f)

    kill_and_resume(_agent_argv, out, folder, points)
    assert_same_artifact(reference, ref_folder, _agent_out(folder), folder, AGENT_SKIP)
    assert agent_weights(reference) == agent_weights(_agent_out(folder))
    after_kill = seen[len(points) - 1]  # the checkpoint the last kill left
    expected = {"train-step:10": None, "agent-checkpoint:1": None, "train-step:75": 60,
                "train-step:20": 60, "agent-checkpoint:4": 90, "rename:1": 120}[points[-1]]
    assert (after_kill and after_kill["steps_done"]) == expected


# --------------------------------------------------------------------------------------------
# train-vision
# --------------------------------------------------------------------------------------------

#: train-vision: 3 epochs of a ResNet on 40 blob images: checkpoints 1 (the layout) and 2-4
#: (each epoch's end).
TRAIN_VISION = ["--arch", "resnet64", "--epochs", "3", "--batch-size", "8", "--num-threads",
                "1", "--device", "cpu", "--checkpoint-minutes", "0"]


@pytest.fixture(scope="module")
def vision_data(tmp_path_factory) -> Path:
    from tests.test_vision_train import write_blob_cortical

    return write_blob_cortical(tmp_path_factory.mktemp("vision_data") / "cortical.h5", n=40,
                               size=(16, 24))


def _vision_argv(data: Path):
    def argv(folder: Path) -> list[str]:
        return ["train-vision", str(data), *TRAIN_VISION, "--out", str(folder / "vision.h5")]

    return argv


def _vision_out(folder: Path) -> Path:
    return folder / "vision.h5"


@pytest.fixture(scope="module")
def vision_reference(vision_data, tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("vision_ref")
    run = run_cli(_vision_argv(vision_data)(folder), cwd=folder)
    assert run.exitcode == 0, run.output
    return _vision_out(folder), folder


#: Clocks: the seconds of each epoch, and where and how the run ran.
VISION_SKIP = ("history/seconds",)

VISION_KILLS = [
    ["partial-created:1"],
    ["checkpoint:1"],
    ["seconds:0.3"],
    ["checkpoint:3"],  # epoch 2 trained, its checkpoint not flushed: resumes after epoch 1
    ["checkpoint:4", "checkpoint:2"],  # then the resume killed at its epoch 3's
    ["checkpoint:4"],
    ["rename:1"],
]


@pytest.mark.parametrize("points", VISION_KILLS, ids=["+".join(p) for p in VISION_KILLS])
def test_train_vision_killed_anywhere_trains_the_same_network(vision_data, vision_reference,
                                                              tmp_path, points):
    reference, ref_folder = vision_reference
    check_kills(_vision_argv(vision_data), _vision_out, tmp_path, reference, ref_folder, points,
                resumable_after=1, skip=VISION_SKIP)


# --------------------------------------------------------------------------------------------
# evaluate (an agent)
# --------------------------------------------------------------------------------------------

#: The zoo's dynamics agent.
ZOO_AGENT = Path(__file__).resolve().parents[1] / "model_cards/ddpg_dynamics/ddpg_dynamics.h5"
#: evaluate: two groups of 10 episodes, in ranges of 5: checkpoints 1 (the layout) and 2-5
#: (each range's).
EVALUATE = ["evaluate", str(ZOO_AGENT), "--episodes", "10", "--steps", "3", "--object",
            "cube,primitives", "--num-threads", "1"]


def _evaluate_argv(folder: Path) -> list[str]:
    return [*EVALUATE, "--out", str(folder / "eval.h5")]


def _evaluate_out(folder: Path) -> Path:
    return folder / "eval.h5"


@pytest.fixture(scope="module")
def evaluate_reference(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("evaluate_ref")
    run = run_cli(_evaluate_argv(folder), cwd=folder)
    assert run.exitcode == 0, run.output
    return _evaluate_out(folder), folder


EVALUATE_KILLS = [
    ["partial-created:1"],
    ["checkpoint:1"],
    ["checkpoint:3"],  # the second range run, not yet checkpointed
    ["checkpoint:4", "checkpoint:2"],  # into the second group, then its resume killed again
    ["checkpoint:5"],
    ["rename:1"],
]


@pytest.mark.parametrize("points", EVALUATE_KILLS, ids=["+".join(p) for p in EVALUATE_KILLS])
def test_evaluate_killed_anywhere_resumes_to_the_uninterrupted_file(evaluate_reference,
                                                                    tmp_path, points):
    reference, ref_folder = evaluate_reference
    check_kills(_evaluate_argv, _evaluate_out, tmp_path, reference, ref_folder, points,
                resumable_after=1)


def test_evaluate_kill_keeps_the_finished_ranges(tmp_path):
    folder = tmp_path / "killed"
    killed = kill_and_resume(_evaluate_argv, _evaluate_out, folder, ["checkpoint:4"])
    assert killed.progress[0]["rows_done"] == 10  # the first group's two ranges
    assert not _restarted(killed.output)
