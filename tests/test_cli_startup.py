"""The CLI starts without the heavy libraries (#55): every ``--help`` renders with none of
torch, PyBullet, SB3, Ray, OpenCV, matplotlib, h5py, SciPy, pyarrow... (``HEAVY_MODULES``)
loaded; and ``retinakit bench cli`` (retinakit/benchmarks/cli.py), which times those
start-ups. No timings are asserted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from retinakit.benchmarks.cli import HEAVY_MODULES, bench_cli, child_code, time_command
from retinakit_cli.commands.bench_cli import help_commands
from retinakit_cli.main import app
from tests.cli_entry import CLI_DIR, ROOT

# In a fresh process (this one has them loaded by other tests): build the app, render every
# --help, then list what is in sys.modules.
_PROBE = f"""
import json, sys
sys.path.insert(0, {str(ROOT)!r})
from tests.cli_entry import use_checkout_cli
use_checkout_cli()
from typer.testing import CliRunner
from retinakit_cli.main import app
from retinakit_cli.commands.bench_cli import help_commands
runner = CliRunner()
failed = []
commands = help_commands()
for argv in commands:
    result = runner.invoke(app, argv)
    if result.exit_code != 0 or "Usage" not in result.output:
        failed.append([argv, result.exit_code, result.output[-300:]])
heavy = {list(HEAVY_MODULES)!r}
print(json.dumps({{"commands": commands, "failed": failed,
                  "loaded": [m for m in heavy if m in sys.modules]}}))
"""


def test_every_help_renders_without_heavy_libraries() -> None:
    done = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                          check=True)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["failed"] == []
    assert found["loaded"] == [], (
        f"{found['loaded']} loaded while building the CLI and rendering --help: command modules "
        "import heavy libraries inside the command (CONTRIBUTING.md)")
    # the walk reaches the root, every command, and the sub-apps' commands
    commands = [" ".join(c) for c in found["commands"]]
    for expected in ("--help", "collect --help", "train-vision --help", "bench --help",
                     "bench cli --help", "bench vision --help", "retina build --help",
                     "zoo list --help"):
        assert expected in commands


def test_help_commands_lists_every_registered_command() -> None:
    import typer.main

    root = typer.main.get_command(app)
    commands = help_commands()
    assert commands[0] == ["--help"]
    assert sorted(c[0] for c in commands[1:] if len(c) == 2) == sorted(root.commands)
    zoo = root.commands["zoo"]
    assert [c[1] for c in commands if c[0] == "zoo" and len(c) == 3] == sorted(zoo.commands)


def test_bench_times_the_lazy_and_the_eager_start_up() -> None:
    rows = bench_cli(CLI_DIR, [["--help"], ["zoo", "--help"]], repeats=1,
                     baseline=[["--help"]])
    assert [r.command for r in rows] == ["retinakit --help", "retinakit zoo --help"]
    assert all(r.seconds > 0 for r in rows)
    assert rows[0].baseline_seconds is not None and rows[0].baseline_seconds > 0
    assert rows[1].baseline_seconds is None


def test_baseline_child_loads_the_heavy_libraries() -> None:
    """The baseline is honest: its child imports what the eager start-up imported (torch...)."""
    code = child_code(CLI_DIR, baseline=True).replace(
        "main()\n", f"import json; print(json.dumps([m for m in {HEAVY_MODULES!r} "
                     "if m in sys.modules]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert {"torch", "h5py", "cv2", "scipy"} <= set(loaded)


def test_a_failing_command_is_reported() -> None:
    with pytest.raises(RuntimeError, match="no-such-command --help exited 2"):
        time_command(child_code(CLI_DIR), ["no-such-command", "--help"])


def test_bench_cli_command_writes_its_record(tmp_path: Path) -> None:
    out = tmp_path / "cli.json"
    result = CliRunner().invoke(app, ["bench", "cli", "--repeats", "1", "--no-baseline",
                                      "--command", "zoo list", "--command", "",
                                      "--json", str(out)])
    assert result.exit_code == 0, result.output
    record = json.loads(out.read_text())
    assert record["bench"] == "cli"
    assert record["options"] == {"repeats": 1, "baseline": False, "command": ["zoo list", ""]}
    assert {"cpu_count", "load_average"} <= set(record["machine"])
    assert [r["command"] for r in record["rows"]] == ["retinakit zoo list --help",
                                                      "retinakit --help"]
    assert record["slowest"] in ("retinakit zoo list --help", "retinakit --help")
    assert all(r["baseline_seconds"] is None for r in record["rows"])


def test_bench_cli_rejects_an_unknown_command() -> None:
    result = CliRunner().invoke(app, ["bench", "cli", "--command", "zoo lst"])
    assert result.exit_code == 1
    assert "--command: expected commands such as 'zoo list', found ['zoo lst']" in result.output
