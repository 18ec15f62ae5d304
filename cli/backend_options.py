"""Options that say where a stage's work runs (``--backend local|ray`` and its Ray settings),
shared by every heavy command (one wording); :func:`make_backend` turns them into a
:class:`retinakit.backends.Backend`."""

from __future__ import annotations

from typing import Any

import typer
from rich.markup import escape

from retinakit.backends import Backend
from retinakit.config import require
from retinakit_cli.panels import RUNTIME_PANEL


def backend_option() -> Any:
    return _option(
        "local", "--backend",
        # escape(): help is rich markup, where "[ray]" would read as a tag and vanish.
        help=escape("Where the work runs: local (this machine's processes) or ray (a Ray "
                    "cluster: pip install 'retinakit[ray]'). The artifact is the same either "
                    "way; its config records the backend."))


def ray_address_option() -> Any:
    return _option(
        None, "--ray-address",
        help="With --backend ray: auto (the cluster `ray start` made on this machine), "
             "HOST:PORT or ray://HOST:PORT. Default: RAY_ADDRESS, else a Ray instance started "
             "for this run.", show_default=False)


def task_cpus_option(default: float = 1.0) -> Any:
    return _option(default, "--task-cpus",
                        help="With --backend ray: CPUs reserved per worker.")


def task_gpus_option(default: float = 0.0) -> Any:
    return _option(default, "--task-gpus",
                        help="With --backend ray: GPUs reserved per worker (vision work).")


def make_backend(name: str, address: str | None, *, workers: int | None = None,
                 cpus: float = 1.0, gpus: float = 0.0) -> Backend:
    """The validated backend of the options (``workers`` None: the default count)."""
    require(workers is None or workers >= 1,
            f"--workers: expected an integer >= 1, found {workers!r}")
    backend = Backend(name=name, address=address, workers=workers or 0, num_cpus=cpus,
                      num_gpus=gpus)
    backend.validate()
    return backend


def _option(*args, **kwargs):
    """typer.Option in this file's help panel."""
    kwargs.setdefault("rich_help_panel", RUNTIME_PANEL)
    return typer.Option(*args, **kwargs)

