"""``retinakit inspect``: what an artifact holds."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from retinakit.config import require
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.stage_options import register_stage


def _fmt_bytes(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:,.0f} {unit}" if unit == "B" else f"{n:,.1f} {unit}"
        n /= 1024
    return str(n)


def parse_steps(text: str | None) -> tuple[int | None, int | None]:
    """``--steps 80000:100000`` (either end may be left out: ``80000:``) as (first, last)."""
    if not text:
        return None, None
    first, sep, last = text.partition(":")
    try:
        ends = tuple(int(x.replace("_", "")) if x.strip() else None for x in (first, last))
    except ValueError:
        ends = ()
    require(bool(sep) and len(ends) == 2,
            f"--steps: expected FIRST:LAST environment steps such as 80000:100000, found "
            f"{text!r}")
    return ends  # type: ignore[return-value]


@handle_errors
def inspect(
    file: Path = typer.Argument(..., help="An artifact (.h5) written by any retinakit stage."),
    as_json: bool = typer.Option(False, "--json", help="Print the description as JSON."),
    diagnostics: Path = typer.Option(
        None, "--diagnostics", help="An agent: draw its training diagnostics (Q, losses, "
        "actions at the clamp, gradient norms, normaliser, features) under its learning curve "
        "into this PNG."),
    steps: str = typer.Option(
        None, "--steps", help="With --diagnostics: the step range, FIRST:LAST (e.g. "
        "80000:100000; either end may be left out)."),
    seed: int = typer.Option(None, "--seed", help="With --diagnostics: which seed (default: "
                             "the primary one)."),
) -> None:
    """Show an artifact's kind, schema, id, config, parents and datasets.

    Example: `retinakit inspect model_cards/resnet64_retina/resnet64_retina.h5`
    \f
    A run's OUT.partial can be looked at while the run goes on (epochs_done, history and the
    rest as its last checkpoint left them). For an agent, --diagnostics draws what its training
    recorded (docs/design.md, "Training diagnostics").
    """
    require(diagnostics is not None or (steps is None and seed is None),
            "--steps/--seed: only with --diagnostics PNG")
    if diagnostics is not None:
        from retinakit.agent.diagnostics import plot_diagnostics

        png = plot_diagnostics(file, diagnostics, seed=seed, steps=parse_steps(steps))
        out_console.print(f"wrote {png}")
        return
    from retinakit.inspection import describe

    info = describe(file)
    if as_json:
        typer.echo(json.dumps(info, indent=2, sort_keys=True))
        return
    title = info["path"] + (" (being written by another process: as of its last checkpoint)"
                            if info["being_written"] else "")
    head = Table(title=title, show_header=False, title_justify="left")
    head.add_column(style="bold")
    head.add_column()
    for key in ("kind", "schema_version", "id", "created_utc", "seed"):
        head.add_row(key, str(info[key]))
    head.add_row("size", _fmt_bytes(info["size_bytes"]))
    software = info["software"]
    head.add_row(
        "software", ", ".join(f"{k} {v}" for k, v in software.items() if v and k != "platform")
    )
    for key, value in info["attributes"].items():
        head.add_row(key, str(value))
    out_console.print(head)

    config = Table(title="config", title_justify="left")
    config.add_column("field", style="bold")
    config.add_column("value")
    for key, value in sorted(info["config"].items()):
        config.add_row(key, json.dumps(value))
    out_console.print(config)

    if info["parents"]:
        parents = Table(title="parents", title_justify="left")
        for col in ("kind", "id", "path", "sha256"):
            parents.add_column(col)
        for p in info["parents"]:
            parents.add_row(
                p.get("kind", ""),
                p.get("id", ""),
                p.get("path", ""),
                p.get("sha256", "")[:16] + "…",
            )
        out_console.print(parents)

    data = Table(title="datasets", title_justify="left")
    for col in ("name", "shape", "dtype", "chunks", "compression", "stored"):
        data.add_column(col)
    for d in info["datasets"]:
        data.add_row(
            d["name"],
            "x".join(map(str, d["shape"])) or "scalar",
            d["dtype"],
            "-" if d["chunks"] is None else "x".join(map(str, d["chunks"])),
            d["compression"] or "-",
            _fmt_bytes(d["stored_bytes"]),
        )
    out_console.print(data)

    history = info["history"]
    if history:  # a training's epochs, e.g. to follow a run by its .partial
        order = [c for c in ("epoch", "lr", "train_loss", "val_loss", "seconds") if c in history]
        order += sorted(set(history) - set(order))
        table = Table(title="history", title_justify="left")
        for col in order:
            table.add_column(col, justify="right")
        for row in zip(*(history[c] for c in order), strict=True):
            table.add_row(*(f"{v:.5g}" if isinstance(v, float) else str(v) for v in row))
        out_console.print(table)
    batches = int(info["attributes"].get("batches_done", 0) or 0)
    if batches > 0:  # train-vision's checkpoint within the epoch under way
        epoch = int(info["attributes"].get("epochs_done", 0)) + 1
        size = info["config"].get("batch_size")
        of = f" of {size}" if size else ""
        out_console.print(f"epoch {epoch} under way: its first {batches:,} batches{of} are saved "
                          "(a mid-epoch checkpoint; --resume goes on from there)")


def register(app: typer.Typer) -> None:
    register_stage(app, "inspect", inspect, common=("file", "as_json"), panel="Agents: diagnostics")
