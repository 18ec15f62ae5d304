"""The Typer applications every command module registers on, and the shared error handling.

A command module in ``cli/commands/`` defines ``register(app)`` and is picked up by
``retinakit_cli.main``; it parses options into the stage's config dataclass and calls one library
function. User errors (RetinakitError) print one line and exit 1; Ctrl-C or a kill prints where
the partial work is and exits 130.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from retinakit.errors import RetinakitError

F = TypeVar("F", bound=Callable[..., Any])

# markup=False: what the CLI prints is mostly data (paths, configs, descriptions), where rich
# markup would read "run[cube].h5" as a tag and drop it; styled lines ask for markup=True.
err_console = Console(stderr=True, highlight=False, soft_wrap=True, markup=False)
out_console = Console(highlight=False, soft_wrap=True, markup=False)

app = typer.Typer(
    name="retinakit",
    help=(
        "Software-retina hand-eye coordination, from the paper 'Deep Reinforcement Learning "
        "Control of Hand-Eye Coordination with a Software Retina'.\n\n"
        "Pipeline: collect (camera images) -> convert (cortical images through the retina) -> "
        "train-vision (ResNet predicts the object's position) -> train-agent (DDPG centres the "
        "camera) -> evaluate -> export. Every stage reads and writes versioned HDF5 artifacts; "
        "`retinakit inspect FILE` shows what any of them holds."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)

bench_app = typer.Typer(
    help="Measure speed and memory of each stage on this machine (figures as ratios in one run).",
    no_args_is_help=True,
)


def fail(message: str, code: int = 1) -> None:
    """Print one error line on stderr and exit."""
    # escaped: a message may hold brackets ("pip install 'retinakit[ray]'")
    err_console.print(f"[bold red]error:[/] {escape(message)}", markup=True, highlight=False)
    raise typer.Exit(code)


def handle_errors(func: F) -> F:
    """Wrap a command so user errors print one line instead of a traceback."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except RetinakitError as exc:
            fail(str(exc))
        except OSError as exc:
            from retinakit.integrity import is_damage  # h5py: not at the CLI's start

            if not is_damage(exc):
                raise
            # a damaged chunk read where no reader named it: still one line, not a traceback
            fail(f"stored data failed its checksum while being read ({exc}); "
                 "`retinakit verify` on the input files names the damaged dataset")
        except KeyboardInterrupt:
            err_console.print(
                "[yellow]interrupted:[/] what was written is kept; rerun the same command "
                "with --resume to continue",
                markup=True,
            )
            sys.stderr.flush()
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def bench_json_option() -> Any:
    """The ``--json PATH`` option every ``retinakit bench`` command takes."""
    return typer.Option(
        None, "--json", metavar="PATH",
        help="Also write the figures, the machine's state (CPUs, load) and the options as JSON "
             "to PATH ('-': print only the JSON). RESULTS.md's tables are printed from such files.",
    )


def save_bench(path: Any, bench: str, figures: dict[str, Any], options: dict[str, Any],
               machine: dict[str, Any]) -> None:
    """Write a bench's ``--json`` record when a PATH was given (see retinakit.benchmarks.record)."""
    if path is None:
        return
    from retinakit.benchmarks.record import bench_record, write_bench_json

    out = write_bench_json(path, bench_record(bench, figures, options, machine))
    if str(out) != "-":
        err_console.print(f"wrote {out}")
