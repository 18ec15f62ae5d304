"""scripts/results_paper_camera.sh: `carry` puts unfinished trainings' partial files into the
carry folder (to be committed, so that a training outlives its machine), takes those of evaluated
networks out of it and refuses a partial file a training is writing; CAMERAS picks the cameras a
run goes through."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "results_paper_camera.sh"


def _script(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    """The script with its folders under tmp_path (and env's variables set)."""
    env = {**os.environ, "R": str(tmp_path / "runs"), "OUT": str(tmp_path / "out"),
           "CARRY": str(tmp_path / "carried"), **env}
    return subprocess.run(["bash", str(SCRIPT), *args], env=env, capture_output=True,
                          text=True, cwd=ROOT, timeout=60)


def _carry(tmp_path: Path) -> subprocess.CompletedProcess:
    return _script(tmp_path, "carry")


def _training_file(path: Path, epochs: int) -> Path:
    """A stand-in for a training's file (the carry copies it whole, whatever it holds)."""
    path.parent.mkdir(parents=True)
    with h5py.File(path, "w") as f:
        f.attrs["epochs_done"] = epochs
    return path


def _evaluate(out: Path, kind: str) -> None:
    """What the script writes once a network is evaluated: its two evaluation files."""
    out.mkdir(parents=True, exist_ok=True)
    for name in (f"vision_{kind}.h5", f"tablev_{kind}.h5"):
        (out / name).touch()


def test_carry_copies_unfinished_trainings_and_drops_evaluated_ones(tmp_path):
    partial = _training_file(tmp_path / "runs" / "1280x800" / "resnet64_downscale.h5.partial", 3)
    carried = tmp_path / "carried" / "1280x800_resnet64_downscale.partial.h5"

    res = _carry(tmp_path)
    assert res.returncode == 0, res.stderr
    assert carried.read_bytes() == partial.read_bytes()

    # a training still writing its partial file: refused, nothing half-copied
    carried.unlink()
    with h5py.File(partial, "a"):
        res = _carry(tmp_path)
    assert res.returncode == 1 and "stop it first" in res.stderr
    assert not carried.exists()

    # once the network is evaluated, its carried file is no longer needed
    res = _carry(tmp_path)
    assert res.returncode == 0 and carried.exists()
    partial.unlink()
    _evaluate(tmp_path / "out" / "1280x800", "downscale")
    res = _carry(tmp_path)
    assert res.returncode == 0, res.stderr
    assert not carried.exists() and "removed" in res.stdout


def test_carry_keeps_a_first_round_network_until_its_round_2_is_evaluated(tmp_path):
    """Round 2 fine-tunes the first round's network (--init-from): on the next machine it
    comes from the carry folder, until round 2's evaluations are written."""
    model = _training_file(tmp_path / "runs" / "320x200" / "resnet64_cortical.h5", 30)
    carried = tmp_path / "carried" / "320x200_resnet64_cortical.h5"

    res = _carry(tmp_path)
    assert res.returncode == 0, res.stderr
    assert carried.read_bytes() == model.read_bytes()
    assert "round 2 starts from it" in res.stdout

    _evaluate(tmp_path / "out" / "320x200", "cortical_more")
    res = _carry(tmp_path)
    assert res.returncode == 0, res.stderr
    assert not carried.exists() and "round 2 evaluated" in res.stdout


def test_cameras_runs_only_the_cameras_it_names(tmp_path):
    """CAMERAS=320x200 goes through that camera alone: with its networks all evaluated the run
    has nothing to do, and it never starts the 1280x800 camera's data (hours of collecting)."""
    for kind in ("cortical", "downscale", "cortical_more", "downscale_more"):
        _evaluate(tmp_path / "out" / "320x200", kind)
    res = _script(tmp_path, CAMERAS="320x200", ZOO="0")
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "runs" / "1280x800").exists()
    assert not (tmp_path / "out" / "1280x800").exists()

    # a camera the script does not have: one line, before anything runs
    res = _script(tmp_path, CAMERAS="320x20")
    assert res.returncode == 2
    assert res.stderr.strip() == "CAMERAS: no camera 320x20 (1280x800, 320x200)"
