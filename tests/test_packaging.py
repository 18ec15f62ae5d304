"""Packaging: the CLI installs as ``retinakit_cli`` (never a top-level ``cli``), built from the
``cli/`` folder; pyproject.toml lists every package of the tree."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")  # Python >= 3.11


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _packages_on_disk() -> set[str]:
    """Every package folder (one with __init__.py) under retinakit/ and cli/, by the name it
    installs as (cli/ -> retinakit_cli)."""
    names = set()
    for top, installed in (("retinakit", "retinakit"), ("cli", "retinakit_cli")):
        for init in (ROOT / top).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / top).parts
            names.add(".".join((installed, *parts)))
    return names


def test_every_package_is_listed_and_cli_installs_as_retinakit_cli():
    tool = _pyproject()["tool"]["setuptools"]
    assert set(tool["packages"]) == _packages_on_disk()
    assert tool["package-dir"] == {"retinakit_cli": "cli"}
    assert not any(p == "cli" or p.startswith("cli.") for p in tool["packages"])


def test_console_script_is_the_cli_main():
    project = _pyproject()["project"]
    assert project["scripts"] == {"retinakit": "retinakit_cli.main:main"}
    from retinakit_cli import main

    assert Path(main.__file__).resolve() == ROOT / "cli" / "main.py"
    assert callable(main.main)
