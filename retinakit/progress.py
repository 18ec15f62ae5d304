"""Progress bars and interruption handling shared by every long-running stage."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

#: Progress and status go to stderr, so stdout stays clean for --json output and pipes. Status
#: lines are never hard-wrapped (soft_wrap: a terminal wraps them itself), so a path in one can
#: be copied from a log whole.
console = Console(stderr=True, soft_wrap=True)


class ProgressBar:
    """One rich progress bar with rate, ETA and a free-text status field.

    ``with progress_bar(total, "collect") as bar: bar.advance(n); bar.status("loss 0.01")``.
    """

    def __init__(self, progress: Progress, task_id: int, unit: str) -> None:
        self._progress = progress
        self._task = task_id
        self.unit = unit

    def advance(self, n: float = 1) -> None:
        self._progress.advance(self._task, n)

    def update(self, completed: float) -> None:
        self._progress.update(self._task, completed=completed)

    def status(self, text: str) -> None:
        self._progress.update(self._task, status=text)


class _Rate(ProgressColumn):
    """Items per second, in the stage's own unit (images/s, steps/s)."""

    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:  # type: ignore[override]
        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{speed:,.1f} {self.unit}/s", style="cyan")


@contextmanager
def progress_bar(
    total: float | None,
    description: str,
    *,
    unit: str = "it",
    completed: float = 0,
    disable: bool = False,
) -> Iterator[ProgressBar]:
    """A progress bar on stderr showing count, rate, elapsed time, ETA and a status text."""
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        _Rate(unit),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[status]}"),
        console=console,
        transient=False,
        disable=disable,
    )
    with progress:
        task_id = progress.add_task(description, total=total, completed=completed, status="")
        yield ProgressBar(progress, task_id, unit)


class Interrupted(KeyboardInterrupt):
    """Raised in the main process on SIGTERM, so a kill unwinds like Ctrl-C and saves state."""


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into a KeyboardInterrupt for the duration of a long job.

    Stages write their partial artifacts in ``with`` blocks, so unwinding on a kill flushes and
    keeps what was written; ``--resume`` continues from there.
    """

    def handler(signum, frame):  # noqa: ARG001
        raise Interrupted()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
