"""``retinakit report``: RESULTS.md's tables and README.md's summary from the shipped files."""

from __future__ import annotations

import typer

from retinakit_cli.app import err_console, handle_errors, out_console


@handle_errors
def report(
    write: bool = typer.Option(False, "--write",
                               help="Write them into RESULTS.md, README.md, docs/results/."),
    check: bool = typer.Option(False, "--check",
                               help="Exit 1 (and diff) where those files differ."),
    sections: list[str] = typer.Option(
        [], "--section", help="Only this module (repeatable): summary, table5, fig8, "
                              "paper_camera, why_retina, any_object, tracking, algos, bench.",
        show_default=False),
    from_run: str = typer.Option(
        "", "--from-run", help="An experiment's out_dir: the artifacts it made, not the "
                               "shipped ones.",
        show_default=False),
) -> None:
    """Print RESULTS.md's tables and README.md's summary from results/ and model_cards/.

    Each block names the experiment file that makes its artifacts; nothing is typed in.

    Example: retinakit report --check"""
    from retinakit.errors import ConfigError
    from retinakit.report import ReportConfig
    from retinakit.report import report as run_report

    if write and check:
        raise ConfigError("report: --write or --check, not both")
    mode = "write" if write else "check" if check else "print"
    result = run_report(ReportConfig(mode=mode, sections=list(sections), from_run=from_run))
    if mode == "check":
        for diff in result.diffs:
            out_console.print(diff)
        if result.changed:
            err_console.print(f"not what the shipped files give: {', '.join(result.changed)}; "
                              "run `retinakit report --write`")
            raise typer.Exit(1)
        out_console.print(f"{len(result.blocks)} blocks up to date")
    elif mode == "write":
        out_console.print(f"wrote {len(result.changed)} of {len(result.blocks)} blocks"
                          + (f": {', '.join(result.changed)}" if result.changed else ""))


def register(app: typer.Typer) -> None:
    app.command("report")(report)
