"""``retinakit verify``: check the recorded checksums of artifacts (and of a zoo folder)."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit_cli.app import err_console, handle_errors, out_console
from retinakit_cli.stage_options import register_stage


@handle_errors
def verify(
    paths: list[Path] = typer.Argument(
        ..., help="Artifacts (.h5) and folders (every .h5 under them, e.g. the zoo).",
        show_default=False),
) -> None:
    """Check each artifact's datasets against the checksums recorded when it was written.

    Example: `retinakit verify model_cards/ runs/collect/images.h5`
    \f
    One line per file (ok / damaged: the datasets / no checksums recorded); exit 1 on any
    damage. Files written before retinakit checksummed artifacts pass unless a dataset does not
    even read.
    """
    from retinakit.integrity import verify_paths  # h5py: imported by the command only

    verdicts = verify_paths(list(paths))
    for verdict in verdicts:
        (err_console if verdict.failed else out_console).print(verdict.line())
    bad = sum(v.failed for v in verdicts)
    if bad:
        err_console.print(f"{bad} of {len(verdicts)} files damaged or unreadable")
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    register_stage(app, "verify", verify)
