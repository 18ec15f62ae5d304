"""``retinakit bench cli``: the start-up time of ``retinakit --help`` and of each ``CMD --help``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.stage_options import register_stage


def help_commands(command: object = None, path: tuple[str, ...] = ()) -> list[list[str]]:
    """Every ``--help`` of the CLI as argv: ``["--help"]``, ``["collect", "--help"]``, ...,
    ``["zoo", "list", "--help"]`` (the Typer app as click builds it, every group walked)."""
    if command is None:
        import typer.main

        from retinakit_cli.app import app

        command = typer.main.get_command(app)
    found = [[*path, "--help"]]
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        found += help_commands(sub, (*path, name))
    return found


@handle_errors
def bench_cli(
    repeats: int = typer.Option(3, min=1, help="Runs of each command (the median is shown)."),
    command: list[str] = typer.Option(
        None, "--command", help="Time only this command's --help, e.g. 'zoo list' (repeatable; "
        "default: the root's and every command's)."),
    baseline: bool = typer.Option(
        True, "--baseline/--no-baseline",
        help="Also time `retinakit --help` with the eager imports of the CLI before #55 "
             "(retinakit.benchmarks.cli.BASELINE_IMPORTS: torch, h5py, cv2, scipy), in the same "
             "rounds."),
    json_out: Path = bench_json_option(),
) -> None:
    """Start-up seconds of `retinakit --help` and of every `retinakit CMD --help`, each in a
    fresh Python process, beside the eager start-up of before as the baseline.

    Example: `retinakit bench cli --repeats 3 --no-baseline`
    """
    import retinakit_cli
    from retinakit.benchmarks.cli import BASELINE_IMPORTS
    from retinakit.benchmarks.cli import bench_cli as run
    from retinakit.benchmarks.record import machine_state
    from retinakit.config import require

    options = {"repeats": repeats, "baseline": baseline, "command": list(command or [])}
    commands = help_commands()
    if command:
        known = {" ".join(c[:-1]) for c in commands}
        unknown = [c for c in command if " ".join(c.split()) not in known]
        require(not unknown, f"--command: expected commands such as 'zoo list', found {unknown}")
        commands = [[*c.split(), "--help"] for c in command]
    machine = machine_state()
    rows = run(Path(retinakit_cli.__file__).parent, commands, repeats,
               baseline=[["--help"]] if baseline else [])
    slowest = max(rows, key=lambda r: r.seconds)
    figures = {"rows": rows, "slowest": slowest.command, "slowest_s": slowest.seconds,
               "baseline_imports": list(BASELINE_IMPORTS) if baseline else []}
    save_bench(json_out, "cli", figures, options, machine)
    if str(json_out) == "-":
        return
    table = Table(title=f"CLI start-up, median of {repeats} runs (fresh processes)")
    table.add_column("command", no_wrap=True)
    for col in ("seconds", "eager imports (before #55)", "ratio"):
        table.add_column(col, justify="right")
    for r in rows:
        old = r.baseline_seconds
        table.add_row(r.command, f"{r.seconds:.3f}", "" if old is None else f"{old:.3f}",
                      "" if old is None else f"{old / r.seconds:.1f}x")
    out_console.print(table)
    out_console.print(f"slowest: {slowest.command} ({slowest.seconds:.3f} s)")


def register(app: typer.Typer) -> None:
    register_stage(bench_app, "cli", bench_cli, common=("repeats", "command"))
