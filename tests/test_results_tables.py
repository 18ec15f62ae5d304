"""RESULTS.md's tables are what the shipped files give: every tables script, run with --check,
regenerates its blocks from results/ and finds the committed RESULTS.md byte for byte."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "scripts").glob("results_*_tables.py")) + [
    "results_tables.py"]


def test_every_tables_script_is_run_by_make_results_tables():
    makefile = (ROOT / "Makefile").read_text().replace("\\\n", " ")  # join continued lines
    line = next(x for x in makefile.splitlines() if x.startswith("RESULTS_TABLES :="))
    assert sorted(f"{name}.py" for name in line.split(":=")[1].split()) == sorted(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_results_tables_regenerate_from_shipped_files(script):
    res = subprocess.run([sys.executable, script, "--check"], cwd=ROOT / "scripts",
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "up to date" in res.stdout


def test_check_fails_when_a_cell_was_edited_by_hand(tmp_path):
    """--check compares the block with the file, so an edited number is caught."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import results_block
    finally:
        sys.path.pop(0)
    begin, end = "<!-- t tables: begin -->", "<!-- t tables: end -->"
    results = tmp_path / "RESULTS.md"
    results.write_text(f"prose\n{begin}\n| a | 0.159 |\n{end}\nmore prose\n")
    good = lambda: f"{begin}\n| a | 0.159 |\n{end}"  # noqa: E731
    results_block.main(["--check"], good, begin, end, results=results)
    with pytest.raises(SystemExit, match="not what the shipped files give"):
        results_block.main(["--check"], lambda: f"{begin}\n| a | 0.160 |\n{end}", begin, end,
                           results=results)
    results_block.main(["--write"], lambda: f"{begin}\n| a | 0.160 |\n{end}", begin, end,
                       results=results)
    assert results.read_text() == f"prose\n{begin}\n| a | 0.160 |\n{end}\nmore prose\n"
