"""mkdocs hook: the CLI reference page, generated from the Typer app at build time.

Each command's section is its ``--help`` as a user sees it (without colours), so the reference
cannot drift from the code.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = "reference/cli.md"


def _commands(command, path):
    yield path, command
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from _commands(sub, [*path, name])


def cli_reference() -> str:
    """The page's Markdown: one section per command, its help as a user sees it."""
    import typer
    from typer.testing import CliRunner

    sys.path.insert(0, str(ROOT))
    from tests.cli_entry import use_checkout_cli

    use_checkout_cli()
    from retinakit_cli.main import app

    runner = CliRunner()
    lines = ["# CLI reference", "",
             "Every command's `--help`, generated from the Typer app when the site is built.", ""]
    for path, command in _commands(typer.main.get_command(app), ["retinakit"]):
        if getattr(command, "hidden", False):
            continue
        # the rich help as printed to a 100-column terminal without colours
        result = runner.invoke(app, [*path[1:], "--help"], terminal_width=100,
                               env={"NO_COLOR": "1", "COLUMNS": "100", "TERM": "dumb"})
        if result.exit_code != 0:
            raise RuntimeError(f"{' '.join(path)} --help failed: {result.output[-300:]}")
        name = " ".join(path)
        lines += [f"## `{name}`", "", "```text", result.output.rstrip(), "```", ""]
    return "\n".join(lines)


def on_files(files, config):  # noqa: ARG001 - mkdocs hook signature
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=cli_reference()))
    return files
