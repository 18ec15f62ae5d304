"""``retinakit merge``: one dataset from several of the same kind and geometry."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option, on_existing


@handle_errors
def merge_command(
    inputs: list[Path] = typer.Argument(..., help="Two or more images artifacts (one image "
                                                  "size), or cortical artifacts (one retina "
                                                  "and size)."),
    out: Path = typer.Option(..., "--out", "-o", help="The merged artifact to write."),
    force: bool = force_option(),
) -> None:
    """Merge datasets: rows in input order, episodes renumbered so they stay distinct.

    /labels/source records the input of every row. For example, random exploration plus
    episodes guided by an agent (data near the image centre, where an agent looks after its
    first move): collect --policy agent.h5 --policy-fraction 1 --retina retina.h5 --out
    guided.h5, then merge cortical.h5 guided.h5 --out mixed.h5.
    """
    from retinakit.data.merge import merge

    path = merge([str(p) for p in inputs], out, on_existing=on_existing(force=force))
    out_console.print(f"wrote {path} (merged {len(inputs)} datasets)")


def register(app: typer.Typer) -> None:
    app.command("merge")(merge_command)
