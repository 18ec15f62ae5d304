"""``retinakit run EXP.yaml``: an experiment file's stages, only those missing or stale."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from retinakit_cli.app import err_console, handle_errors, out_console
from retinakit_cli.backend_options import ray_address_option
from retinakit_cli.stage_options import register_stage


@handle_errors
def run_command(
    experiment: Path = typer.Argument(..., help="experiments/X.yaml, or a run's config.yaml."),
    params: list[str] = typer.Option(
        None, "-p", "--param", help="Set a value: -p params.n=100, -p "
        "stages.vision.config.epochs=2 (repeatable).", show_default=False),
    only: list[str] = typer.Option(
        None, "--only", help="Run only this stage (repeatable) and what it needs that is "
        "missing or stale.", show_default=False),
    dry_run: bool = typer.Option(False, "--dry-run",
                                 help="Print the plan (each stage: run or skip, and why)."),
    backend: str = typer.Option("local", "--backend",
                                help="local, or ray: ready stages at once, a Ray task each."),
    ray_address: str = ray_address_option(),
) -> None:
    """Run an experiment's stages that are missing or stale (their artifact records another
    config or parent than the file gives); interrupted ones resume.

    Example: `retinakit run experiments/demo.yaml --dry-run`
    \f
    It also writes OUT_DIR/config.yaml: `retinakit run OUT_DIR/config.yaml` repeats the run.
    """
    from retinakit.experiments import build_plan, decide, load_experiment, run_plan
    from retinakit.experiments.runner import results

    exp = load_experiment(experiment, params or [])
    plan = build_plan(exp)
    steps = decide(plan, only or [])
    if dry_run:
        width = max(len(s.instance.name) for s in steps)
        out_console.print(f"plan of {experiment} ({len(steps)} stages, out_dir {exp.out_dir}):")
        for step in steps:
            verb = "run " if step.run else "skip"
            out_console.print(f"  {verb}  {step.instance.name:<{width}}  {step.reason}")
        return
    try:
        ran = run_plan(plan, steps, backend=backend, ray_address=ray_address)
    except KeyboardInterrupt:  # the stages keep their partial files: the same command goes on
        err_console.print(f"[yellow]interrupted:[/] what was written is kept; `retinakit run "
                          f"{escape(str(experiment))}` goes on from there", markup=True)
        raise typer.Exit(130) from None
    rows = results(plan)
    if rows:
        table = Table(title=f"{exp.name}: evaluations", title_justify="left", show_header=False)
        table.add_column(style="bold")
        table.add_column()
        for name, text in rows:
            table.add_row(name, text)
        out_console.print(table)
    skipped = len(steps) - len(ran)
    out_console.print(f"{exp.name}: {len(ran)} stages run, {skipped} up to date or skipped; "
                      f"artifacts in {exp.out_dir}")


def register(app: typer.Typer) -> None:
    register_stage(app, "run", run_command)
