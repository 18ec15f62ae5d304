"""Overwrite safety (#55): a stage whose output or partial file exists refuses to run unless
told --resume, --restart or --force, in one line that says what is there; a resume with other
options names each that differs; every resume says where it goes on from. Also the input
ranges that make sense (an object too small for the camera is refused)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    config_differences,
    guard_output,
    on_existing_of,
    partial_path_for,
    read_info,
)
from retinakit.data.collect import CollectConfig, collect
from retinakit.errors import ArtifactError, ConfigError
from retinakit.sim import HandEyeConfig
from retinakit.sim.objects import MIN_PIXELS, check_objects, pixels_across
from tests.cli_entry import COMMAND

#: A tiny collect run: 9 images of 64x40, three episodes.
TINY = {"n": 9, "seed": 0, "width": 64, "height": 40, "renderer": "tiny", "episode_length": 3}
TINY_ARGS = ["--n", "9", "--width", "64", "--height", "40", "--renderer", "tiny",
             "--episode-length", "3"]


class _Stop(Exception):
    pass


def _partial_of_3(out: Path) -> Path:
    """An interrupted collect: its partial file holds 3 of 9 images."""

    def stop(done: int) -> None:
        if done >= 3:
            raise _Stop()

    with pytest.raises(_Stop):
        collect(CollectConfig(**TINY), out, on_block=stop, progress=False)
    partial = partial_path_for(out)
    assert partial.exists() and not out.exists()
    return partial


def _collect_cli(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*COMMAND, "collect", *TINY_ARGS, "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=300)


def _error_line(proc: subprocess.CompletedProcess) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr  # one line, no traceback
    return lines[0]


def test_rerun_over_a_partial_is_refused_and_restart_discards_it(tmp_path: Path) -> None:
    out = tmp_path / "images.h5"
    partial = _partial_of_3(out)
    before = partial.read_bytes()
    proc = _collect_cli(out)
    assert proc.returncode == 1
    assert _error_line(proc) == (f"error: {partial} holds 3 of 9 images: --resume finishes it, "
                                 "--restart discards it")
    assert partial.read_bytes() == before and not out.exists()  # untouched

    proc = _collect_cli(out, "--restart")
    assert proc.returncode == 0, proc.stderr
    assert f"discarding {partial} (it holds 3 of 9 images): --restart" in proc.stderr
    assert not partial.exists() and read_info(out, "images").complete


def test_rerun_over_a_finished_output_is_refused_and_force_replaces_it(tmp_path: Path) -> None:
    out = tmp_path / "images.h5"
    collect(CollectConfig(**TINY), out, progress=False)
    before = out.read_bytes()
    first = read_info(out).id
    proc = _collect_cli(out)
    assert proc.returncode == 1
    assert _error_line(proc) == (f"error: {out} exists (images, 9 of 9 images, id {first}): "
                                 "--force replaces it")
    assert out.read_bytes() == before
    # --restart is for partial files: a finished output still needs --force
    proc = _collect_cli(out, "--restart")
    assert proc.returncode == 1 and "--force replaces it" in _error_line(proc)
    assert out.read_bytes() == before

    proc = _collect_cli(out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert read_info(out).id != first and not partial_path_for(out).exists()


def test_resume_names_the_options_that_differ_and_says_where(tmp_path: Path) -> None:
    out = tmp_path / "images.h5"
    partial = _partial_of_3(out)
    before = partial.read_bytes()
    proc = _collect_cli(out, "--resume", "--seed", "2", "--noise-sigma", "0.3")
    assert proc.returncode == 1
    assert _error_line(proc) == (f"error: {partial}: was started with other options "
                                 "(noise_sigma: 0.2 -> 0.3; seed: 0 -> 2): rerun with those, "
                                 "or --restart to discard it")
    assert partial.read_bytes() == before

    proc = _collect_cli(out, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert f"resuming {partial}: 3 of 9 images done" in proc.stderr
    assert read_info(out, "images").complete

    # a finished output: --resume keeps it when the options are the same, names them if not
    proc = _collect_cli(out, "--resume")
    assert proc.returncode == 0 and "finished already" in proc.stderr
    proc = _collect_cli(out, "--resume", "--seed", "5")
    assert proc.returncode == 1
    assert "is finished and was made with other options (seed: 0 -> 5)" in _error_line(proc)


def test_flags_are_exclusive(tmp_path: Path) -> None:
    proc = _collect_cli(tmp_path / "x.h5", "--resume", "--force")
    assert proc.returncode == 1
    assert "--resume and --force: give one of them" in _error_line(proc)
    assert not (tmp_path / "x.h5").exists()


def test_non_resumable_stages_refuse_an_existing_output(tmp_path: Path) -> None:
    """merge has only --force: a rerun over its output is refused before any work."""
    a, b, merged = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "merged.h5"
    collect(CollectConfig(**TINY), a, progress=False)
    collect(CollectConfig(**{**TINY, "seed": 1}), b, progress=False)
    run = [*COMMAND, "merge", str(a), str(b), "--out", str(merged)]
    assert subprocess.run(run, capture_output=True, text=True).returncode == 0
    before = merged.read_bytes()
    proc = subprocess.run(run, capture_output=True, text=True)
    assert proc.returncode == 1
    assert _error_line(proc) == (f"error: {merged} exists (images, 18 images, id "
                                 f"{read_info(merged).id}): --force replaces it")
    assert merged.read_bytes() == before
    proc = subprocess.run([*run, "--force"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_the_writer_refuses_by_default(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    with ArtifactWriter(path, "retina", config={"a": 1}):
        pass
    with pytest.raises(ArtifactError, match=r"r.h5 exists \(retina, id [0-9a-f]+\): --force"):
        with ArtifactWriter(path, "retina", config={"a": 1}):
            pass
    with ArtifactWriter(path, "retina", config={"a": 2}, on_existing="force"):
        pass
    assert read_info(path).config == {"a": 2}
    # a non-resumable stage's partial file is debris of a killed run: it goes
    stale = partial_path_for(tmp_path / "s.h5")
    stale.write_bytes(b"junk")
    guard_output(tmp_path / "s.h5", OnExisting.REFUSE)
    assert not stale.exists()


def test_policy_of_the_flags_and_config_differences() -> None:
    assert on_existing_of() is OnExisting.REFUSE
    assert on_existing_of(resume=True) is OnExisting.RESUME
    assert on_existing_of("force") is OnExisting.FORCE
    with pytest.raises(ConfigError, match="--restart and --force"):
        on_existing_of(restart=True, force=True)
    old = {"n": 1, "scene": {"table": "default", "sets": {"a": 1}}, "backend": "local"}
    new = {"n": 1, "scene": {"table": "train", "sets": {"a": 1, "b": 2}}, "backend": "ray"}
    assert config_differences(old, new, skip=("backend",)) == [
        'scene.sets.b: (absent) -> 2', 'scene.table: "default" -> "train"']


def test_an_object_too_small_for_the_camera_is_refused() -> None:
    view = HandEyeConfig(width=1280, height=800)
    with pytest.raises(ConfigError, match=r"object 'duck': at --object-scale 0.01 it is .* px "
                                          r"in the 1280x800 image from the camera's 0.45 m "
                                          r"\(at least 3 px: --object-scale 0.030 or more\)"):
        check_objects("duck", 0.01, view=view)
    check_objects("duck", 0.03, view=view)  # the smallest scale named works
    check_objects("duck", 0.01)  # without a view: only loading and the largest size
    assert pixels_across(0.05, view) > MIN_PIXELS  # the paper's cube: ~80 px
    with pytest.raises(ConfigError, match="--object-scale 0.5: scales URDF and mesh files only"):
        check_objects("cube", 0.5, view=view)


def test_collect_refuses_a_tiny_object_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    proc = _collect_cli(out, "--object", "duck", "--object-scale", "0.01")
    assert proc.returncode == 1
    assert "(at least 3 px: --object-scale 0.60 or more)" in _error_line(proc)
    assert not out.exists() and not partial_path_for(out).exists()


def test_a_camera_too_low_to_see_the_clamped_object_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"camera_height: 0.2 m sees ±0.14 x ±0.22 m at the "
                                          r"object.*at least 0.352 m"):
        HandEyeConfig(camera_height=0.2)
    HandEyeConfig(camera_height=0.40)


def test_a_cortical_scale_that_squeezes_the_nodes_together_is_refused() -> None:
    from retinakit.retina import Retina, SSNNConfig, generate_ssnn

    points = generate_ssnn(SSNNConfig(nodes=300, iterations=200, seed=0), show_progress=False)
    retina = Retina.build(points, image_size=(64, 40))
    with pytest.raises(ConfigError, match=r"--scale 0.01: the retina's nodes span .* cortical px "
                                          r"per hemifield \(at least 2 px each way: --scale "
                                          r"0.12 or more\)"):
        retina.with_cortical_scale(0.01)
    assert retina.with_cortical_scale(0.12).cortical_shape[0] > 0  # the scale named works
