"""Entry point of the ``retinakit`` console script.

Command modules live in ``cli/commands/`` (installed as ``retinakit_cli.commands``); each
defines ``register(app)``. They are registered in pipeline order (``COMMAND_ORDER``) so
``retinakit --help`` reads like the paper's pipeline.
"""

from __future__ import annotations

import importlib
import pkgutil

import typer

import retinakit_cli.commands
from retinakit import __version__
from retinakit.allocator import keep_freed_memory
from retinakit_cli.app import app, bench_app

#: Pipeline order of the command modules; modules not listed come after, alphabetically.
COMMAND_ORDER = [
    "scene",
    "collect",
    "convert",
    "merge",
    "retina",
    "train_vision",
    "finetune_locator",
    "train_agent",
    "evaluate",
    "export",
    "zoo",
    "inspect",
    "verify",
]


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"retinakit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_version_callback,
        is_eager=True,
        help="Print the version and exit.",
    ),
) -> None:
    """Software-retina hand-eye coordination toolkit."""


def _register_commands() -> None:
    found = pkgutil.iter_modules(retinakit_cli.commands.__path__)
    names = [m.name for m in found if not m.name.startswith("_")]
    rank = {name: i for i, name in enumerate(COMMAND_ORDER)}
    for name in sorted(names, key=lambda n: (rank.get(n, len(rank)), n)):
        module = importlib.import_module(f"retinakit_cli.commands.{name}")
        module.register(app)
    if bench_app.registered_commands or bench_app.registered_groups:
        app.add_typer(bench_app, name="bench")


_register_commands()


def main() -> None:
    """Run the CLI (the ``retinakit`` console script)."""
    keep_freed_memory()  # a quarter of a training's CPU time was page faults (allocator.py)
    app()


if __name__ == "__main__":
    main()
