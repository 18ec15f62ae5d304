"""Options that say what a stage does with an output that exists already (``--resume``,
``--restart``, ``--force``), shared by every command that writes an artifact (one wording);
:func:`on_existing` turns them into a :class:`retinakit.artifacts.OnExisting`.

Without any of them a stage refuses to run over an existing output or partial file, in one line
that says what is there and which flag applies (the policy: ``retinakit.artifacts.guard_output``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import typer

from retinakit_cli.panels import OUTPUT_PANEL

if TYPE_CHECKING:  # retinakit.artifacts loads h5py: not at --help time
    from retinakit.artifacts import OnExisting


def resume_option(what: str = "Finish an interrupted run (OUT.partial) with the same options; "
                              "a finished OUT with the same options is kept as it is.") -> Any:
    return _option(False, "--resume", help=what + " A changed option is refused, naming "
                        "each that differs (old -> new).")


def restart_option(partial: str = "OUT.partial") -> Any:
    return _option(False, "--restart",
                        help=f"Discard what an interrupted earlier run left ({partial}) and start "
                             "again (a finished OUT still needs --force).")


def force_option() -> Any:
    return _option(False, "--force",
                        help="Replace OUT when it exists (it stays in place until the new one is "
                             "complete). Without it, an existing OUT is refused.")


def on_existing(resume: bool = False, restart: bool = False, force: bool = False) -> OnExisting:
    """The policy of the flags (more than one: a one-line error)."""
    from retinakit.artifacts import on_existing_of

    return on_existing_of(resume=resume, restart=restart, force=force)


def _option(*args, **kwargs):
    """typer.Option in this file's help panel."""
    kwargs.setdefault("rich_help_panel", OUTPUT_PANEL)
    return typer.Option(*args, **kwargs)

