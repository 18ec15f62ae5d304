"""The CLI package as the tests import it: ``retinakit_cli``, built from this checkout's ``cli/``.

``pip install`` (editable or not) installs ``cli/`` under the name ``retinakit_cli``
(``[tool.setuptools.package-dir]`` in pyproject.toml). A checkout run with only ``PYTHONPATH``
has no such folder name, so :func:`use_checkout_cli` registers this checkout's ``cli/`` under
that name (also when another install of ``retinakit_cli`` is on the path: the tests test this
checkout). ``COMMAND`` runs the real console entry point in a subprocess the same way.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI_DIR = ROOT / "cli"


def use_checkout_cli() -> None:
    """Make ``import retinakit_cli`` load ``ROOT/cli`` (idempotent)."""
    module = sys.modules.get("retinakit_cli")
    if module is not None and Path(module.__file__).resolve().parent == CLI_DIR:
        return
    spec = importlib.util.spec_from_file_location(
        "retinakit_cli", CLI_DIR / "__init__.py", submodule_search_locations=[str(CLI_DIR)]
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["retinakit_cli"] = module
    spec.loader.exec_module(module)


def main() -> None:
    """The ``retinakit`` console script, run from this checkout."""
    use_checkout_cli()
    from retinakit_cli.main import main as cli_main

    sys.argv[0] = "retinakit"
    cli_main()


#: argv prefix that runs ``retinakit`` from this checkout in a subprocess.
COMMAND = [sys.executable, "-c",
           f"import sys; sys.path.insert(0, {str(ROOT)!r}); "
           "from tests.cli_entry import main; main()"]
