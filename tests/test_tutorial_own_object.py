"""The "Your own object" tutorial cannot rot: its shell commands run, at a tiny scale.

Every ```bash block of docs/tutorials/own-object.md is run line by line (comments dropped,
``\\`` continuations joined) in a temporary folder, with ``retinakit`` this checkout's CLI.
:data:`TINY` scales the sizes down and swaps the tutorial's mesh (pybullet_data's
objects/mug.obj, the one the page's figures were measured on) for another pybullet_data mesh
that nothing else in the project uses (toys/prism.obj, checked below). Each substitution must
apply to the page somewhere, and no size the page names may be left at full scale: a command
added to the page with another size fails here until the table scales it.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path

import h5py
import pytest

from retinakit.artifacts import read_info
from tests.cli_entry import COMMAND, ROOT

pytestmark = pytest.mark.integration  # make test-integration (.ci/run's second step)

PAGE = ROOT / "docs" / "tutorials" / "own-object.md"
MESH = "objects/mug.obj"
TEST_MESH = "toys/prism.obj"
#: pattern -> tiny replacement (each must match the page at least once).
TINY = {
    re.escape(MESH): TEST_MESH,
    r"--images \d+": "--images 16",
    r"--n \d+": "--n 16",
    r"--epochs \d+": "--epochs 1",
    r"--episodes \d+": "--episodes 2",
    r"--steps \d+": "--steps 16 --eval-every 16 --eval-episodes 1 --learning-starts 8 "
                    "--batch-size 8 --buffer-size 64",
}
#: Sizes that must be small once substituted (option -> largest value).
LIMITS = {"--images": 16, "--n": 16, "--epochs": 1, "--episodes": 2, "--steps": 16}


def page_commands(text: str) -> list[str]:
    """The shell commands of the page's ```bash blocks, in order."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split(" #")[0].strip() if not line.lstrip().startswith("#") else ""
            if line:
                commands.append(line)
    return commands


def tiny_commands(text: str) -> list[str]:
    for pattern, tiny in TINY.items():
        assert re.search(pattern, text), f"{PAGE.name} no longer has {pattern!r}: update TINY"
        text = re.sub(pattern, tiny, text)
    commands = page_commands(text)
    for command in commands:
        words = shlex.split(command)
        for option, limit in LIMITS.items():
            for i, word in enumerate(words[:-1]):
                if word == option:
                    assert int(words[i + 1]) <= limit, f"not scaled down: {command}"
    return commands


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> Path:
    """The page's commands run in a fresh folder; the folder."""
    folder = tmp_path_factory.mktemp("own_object")
    bin_dir = folder / "bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "retinakit"
    wrapper.write_text("#!/bin/sh\nexec " + " ".join(shlex.quote(c) for c in COMMAND)
                       + ' "$@"\n')
    wrapper.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
           "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    for command in tiny_commands(PAGE.read_text()):
        done = subprocess.run(command, shell=True, cwd=folder, env=env, capture_output=True,
                              text=True, timeout=300, executable="/bin/bash")
        assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return folder


def test_the_pages_commands_run_and_write_what_it_says(ran):
    locator = ran / "runs" / "mug" / "locator.h5"
    assert read_info(locator).kind == "vision_model"
    with h5py.File(ran / "runs" / "mug" / "locator_work" / "cortical.h5", "r") as fh:
        assert {o.decode() for o in fh["labels/object"][:]} == {TEST_MESH}
    for name in ("eval.h5", "benchmark.h5"):
        assert read_info(ran / "runs" / "mug" / name).kind == "evaluation"
    assert read_info(ran / "runs" / "mug" / "agent.h5").config["object"] == TEST_MESH
    assert (ran / "runs" / "mug" / "exported" / "locator.md").is_file()
    assert (ran / "runs" / "mug" / "zoo" / "zoo.json").is_file()


def test_the_tests_mesh_is_used_nowhere_else():
    """The mesh the page's commands run on here appears in no other project file, so nothing
    else was trained or tuned on it."""
    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout: no list of the project's files")
    mine = {"docs/tutorials/own-object.md", "tests/test_tutorial_own_object.py"}
    for path in listed.stdout.split():
        if path not in mine and path.endswith((".py", ".md", ".yaml", ".yml", ".sh", ".json")):
            assert TEST_MESH not in (ROOT / path).read_text(errors="replace"), path
