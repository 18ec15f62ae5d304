"""The repository stays light for every clone: no tracked file above 5 MB outside the zoo, and no
training checkpoint tracked but the one carried file a long run may keep (CONTRIBUTING.md)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The largest tracked file allowed outside ``model_cards/`` (the zoo has its own limits).
MAX_TRACKED_BYTES = 5 * 1024 * 1024
#: Where a long run may carry its one checkpoint between machines (one file per run, replaced).
CARRY_FOLDERS = ("results/paper_camera/carried/",)


def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def test_no_tracked_file_above_5_mb_outside_the_zoo():
    big = [(p, (ROOT / p).stat().st_size) for p in _tracked_files()
           if not p.startswith("model_cards/") and (ROOT / p).stat().st_size > MAX_TRACKED_BYTES]
    assert big == [], f"tracked files above {MAX_TRACKED_BYTES} bytes outside model_cards/: {big}"


def test_partial_checkpoints_are_tracked_only_in_the_carry_folder():
    partial = [p for p in _tracked_files()
               if (".partial" in p or "/runs/" in f"/{p}") and not p.startswith(CARRY_FOLDERS)]
    assert partial == []


def test_gitignore_covers_partials_and_run_folders():
    probes = ["runs/demo/images.h5", "x/model.h5.partial", "x/model.partial.h5", "runs_algos/a.h5"]
    out = subprocess.run(["git", "check-ignore", "--no-index", *probes], cwd=ROOT,
                         capture_output=True, text=True)
    if out.returncode not in (0, 1):
        pytest.skip("not a git checkout")
    assert out.stdout.split() == probes


def test_scripts_holds_maintainer_tools_only():
    """Experiments are YAML files in experiments/ (retinakit run), reports are retinakit report:
    scripts/ keeps at most six maintainer tools (#54)."""
    tools = sorted(p.name for p in (ROOT / "scripts").iterdir() if p.is_file())
    assert len(tools) <= 6, tools
    assert not [name for name in tools if name.startswith("results_")], tools
