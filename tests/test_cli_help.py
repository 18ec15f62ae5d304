"""``--help`` that teaches (#56): every command's help shows its common options within 25 lines
of an 80-column terminal, the rest grouped in help panels after them, and an example line."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from retinakit_cli.commands.bench_cli import help_commands
from retinakit_cli.main import app

#: The panels the common part ends before (Typer's own first two, and a group's commands).
_FIRST_PANELS = ("─ Arguments ", "─ Options ", "─ Commands ")
_LINES = 25


def _help(argv: list[str]) -> list[str]:
    result = CliRunner().invoke(app, argv, env={"COLUMNS": "80", "TERMINAL_WIDTH": "80"})
    assert result.exit_code == 0, result.output
    return result.output.splitlines()


def _leaves() -> list[list[str]]:
    """Every command's ``--help`` argv (the groups' own left out: they list commands)."""
    paths = [argv[:-1] for argv in help_commands()]
    return [[*p, "--help"] for p in paths
            if p and not any(len(o) > len(p) and o[:len(p)] == p for o in paths)]


@pytest.mark.parametrize("argv", _leaves(), ids=lambda argv: " ".join(argv[:-1]))
def test_common_options_fit_25_lines_with_an_example(argv: list[str]) -> None:
    lines = _help(argv)
    assert max(len(line) for line in lines) <= 80
    end = next((i for i, line in enumerate(lines)
                if line.startswith("╭─") and not any(t in line for t in _FIRST_PANELS)),
               len(lines))
    assert end <= _LINES, (
        f"retinakit {' '.join(argv)}: {end} lines before the first extra panel; move options "
        f"into rich_help_panel groups (cli/panels.py) or the details into the epilog:\n"
        + "\n".join(lines[:end]))
    head = "\n".join(lines[:end])
    assert "Example: " in head and "retinakit " in head.split("Example: ", 1)[1], (
        f"retinakit {' '.join(argv)}: no 'Example: retinakit ...' line in its help")
