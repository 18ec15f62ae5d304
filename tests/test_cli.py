"""The CLI skeleton: --help, --version, and `inspect` with its error cases."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from retinakit import __version__
from retinakit.errors import ArtifactError
from retinakit_cli.main import app
from tests.cli_entry import COMMAND
from tests.test_artifacts import write_toy

runner = CliRunner()


def test_help_lists_commands() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "inspect" in result.output


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"retinakit {__version__}"


def _commands(command, path):
    yield path, command
    for name, sub in getattr(command, "commands", {}).items():
        yield from _commands(sub, [*path, name])


def test_help_texts_survive_rich_markup() -> None:
    """Help is rendered as rich markup, where "[ray]" or "[u, v]" reads as a tag and vanishes:
    every command's and option's text must come out as written (brackets escaped)."""
    import typer
    from rich.text import Text

    lost = []
    for path, command in _commands(typer.main.get_command(app), ["retinakit"]):
        texts = [command.help or "", *(getattr(p, "help", None) or "" for p in command.params)]
        for text in texts:
            if Text.from_markup(text).plain != text.replace("\\[", "["):
                lost.append(f"{' '.join(path)}: {text[:60]}")
    assert not lost, lost
    result = runner.invoke(app, ["train-agent", "--help"])
    assert "'retinakit[ray]'" in result.output  # the install hint, as rendered


def test_inspect_table(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path)
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 0, result.output
    for text in ("images", "schema_version", "/images", "5x4x5x3", "uint8", "1x4x5x3", "gzip"):
        assert text in result.output


def test_inspect_prints_brackets_as_written(tmp_path: Path) -> None:
    path = tmp_path / "run[cube].h5"  # rich markup would take "[cube]" for a tag
    write_toy(path)
    result = runner.invoke(app, ["inspect", str(path)], terminal_width=400)
    assert result.exit_code == 0, result.output
    assert "run[cube].h5" in result.output


def test_a_file_another_process_writes_is_inspected_and_refused_elsewhere(tmp_path) -> None:
    """A run's .partial, held open for writing by the run: `inspect` shows it as flushed; any
    stage that would compute from it says why it cannot, in one line."""
    import sys

    from retinakit.artifacts import read_info

    path = tmp_path / "a.h5"
    write_toy(path)
    writer = subprocess.Popen(
        [sys.executable, "-c", "import h5py, sys, time; f = h5py.File(sys.argv[1], 'a'); "
         "print('open', flush=True); time.sleep(60)", str(path)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline().strip() == "open"
        result = runner.invoke(app, ["inspect", str(path)], terminal_width=400)
        assert result.exit_code == 0, result.output
        assert "(being written by another process: as of its last checkpoint)" in result.output
        assert "/images" in result.output
        as_json = json.loads(runner.invoke(app, ["inspect", str(path), "--json"]).output)
        assert as_json["being_written"] is True
        with pytest.raises(ArtifactError, match="is open for writing in another process"):
            read_info(path)
    finally:
        writer.kill()
        writer.wait()
    assert json.loads(runner.invoke(app, ["inspect", str(path), "--json"]).output)[
        "being_written"] is False


def test_inspect_json(tmp_path: Path) -> None:
    path = tmp_path / "a.h5"
    write_toy(path)
    result = runner.invoke(app, ["inspect", str(path), "--json"])
    assert result.exit_code == 0
    info = json.loads(result.stdout)
    assert info["kind"] == "images"
    assert info["seed"] == 7
    by_name = {d["name"]: d for d in info["datasets"]}
    assert by_name["/images"]["shape"] == [5, 4, 5, 3]
    assert by_name["/images"]["chunks"] == [1, 4, 5, 3]
    assert by_name["/labels/target_uv"]["dtype"] == "float32"


def _one_line_error(args: list[str]) -> str:
    """Run the real console entry point and check: non-zero exit, one line, no traceback."""
    proc = subprocess.run(
        [*COMMAND, *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_inspect_missing_file(tmp_path: Path) -> None:
    line = _one_line_error(["inspect", str(tmp_path / "nope.h5")])
    assert line.startswith("error: ") and "no such file" in line


def test_inspect_not_hdf5(tmp_path: Path) -> None:
    path = tmp_path / "x.txt"
    path.write_text("not hdf5")
    assert "not an HDF5 file" in _one_line_error(["inspect", str(path)])


def test_inspect_plain_hdf5(tmp_path: Path) -> None:
    path = tmp_path / "plain.h5"
    with h5py.File(path, "w") as fh:
        fh["x"] = np.zeros(2)
    assert "not a retinakit artifact" in _one_line_error(["inspect", str(path)])
