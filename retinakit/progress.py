"""Progress bars and interruption handling shared by every long-running stage."""

from __future__ import annotations

import signal
import time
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
#: be copied from a log whole, and they are not read as rich markup (a "[cube]" in a path stays).
console = Console(stderr=True, soft_wrap=True, markup=False)
#: Where stderr is not a terminal (a log file, nohup, a batch job) no bar is drawn (rich would
#: draw it once, at the end, cut to 80 columns): a long stage writes one plain progress line
#: this often instead (seconds), and one when it ends.
LOG_EVERY_S = 60.0


class ProgressBar:
    """One rich progress bar with rate, ETA and a free-text status field.

    ``with progress_bar(total, "collect") as bar: bar.advance(n); bar.status("loss 0.01")``.
    Off a terminal it writes a plain line every :data:`LOG_EVERY_S` seconds instead.
    """

    def __init__(self, progress: Progress, task_id: int, unit: str, log: bool = False) -> None:
        self._progress = progress
        self._task = task_id
        self.unit = unit
        self._log = log
        self._logged_at = time.monotonic()
        self._logged: float | None = None  # the count the last line showed

    def advance(self, n: float = 1) -> None:
        self._progress.advance(self._task, n)
        self._log_line()

    def update(self, completed: float) -> None:
        self._progress.update(self._task, completed=completed)
        self._log_line()

    def status(self, text: str) -> None:
        self._progress.update(self._task, status=text)

    def _log_line(self, final: bool = False) -> None:
        """One line for a log: description, count, percent, rate, elapsed, ETA and status."""
        if not self._log or (not final and time.monotonic() - self._logged_at < LOG_EVERY_S):
            return
        task = self._progress.tasks[self._task]
        if final and self._logged == task.completed:
            return  # its last line said it already
        self._logged_at, self._logged = time.monotonic(), task.completed
        parts = [f"{task.description}: {task.completed:,.0f}"]
        if task.total:
            parts[0] += f"/{task.total:,.0f} ({task.percentage:.0f}%)"
        speed = task.speed
        if final or not speed:  # at the end: the run's mean rate (as the bar's _Rate shows)
            done = task.completed - task.fields.get("resumed_from", 0)
            speed = done / task.elapsed if final and task.elapsed else speed
        if speed:
            parts.append(f"{speed:,.1f} {self.unit}/s")
        parts.append(f"elapsed {_clock(task.elapsed)}")
        if task.time_remaining is not None and not final:
            parts.append(f"eta {_clock(task.time_remaining)}")
        if task.fields.get("status"):
            parts.append(str(task.fields["status"]))
        self._progress.console.print(", ".join(parts), highlight=False, markup=False)


def _clock(seconds: float | None) -> str:
    """h:mm:ss, as rich's own columns show times."""
    seconds = int(seconds or 0)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class _Rate(ProgressColumn):
    """Items per second, in the stage's own unit (images/s, steps/s)."""

    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:  # type: ignore[override]
        speed = task.finished_speed or task.speed
        if speed is None and task.finished and task.elapsed:
            # rich measures no speed from a single advance: the whole run's mean rate then.
            speed = (task.completed - task.fields.get("resumed_from", 0)) / task.elapsed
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
        TextColumn("{task.description}", style="bold", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        _Rate(unit),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[status]}", markup=False),
        console=console,
        transient=False,
        # off a terminal the bar is not drawn; the tasks still count (plain lines instead)
        disable=disable or not console.is_terminal,
    )
    with progress:
        task_id = progress.add_task(description, total=total, completed=completed, status="",
                                    resumed_from=completed)
        bar = ProgressBar(progress, task_id, unit, log=not disable and not console.is_terminal)
        yield bar
        bar._log_line(final=True)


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


class StopRequest:
    """Set by :func:`stop_at_safe_point` when Ctrl-C or SIGTERM arrives: the job should save
    its state at its next safe point and then raise :class:`Interrupted`."""

    def __init__(self) -> None:
        self.requested = False


@contextmanager
def stop_at_safe_point() -> Iterator[StopRequest]:
    """Defer Ctrl-C and SIGTERM for a loop whose state is torn mid-step (an optimiser step
    half applied): the first signal only sets ``requested``, which the loop checks between
    steps, saves and stops; a second one interrupts at once. Outside the main thread signals
    are left alone (``requested`` then stays False).

    A process started with SIGINT ignored keeps ignoring Ctrl-C here too (SIGTERM still
    stops it): a shell starts a background job (``cmd &``) that way so that a Ctrl-C typed at
    the terminal is not for it, and Python then never raises KeyboardInterrupt either."""
    request = StopRequest()

    def handler(signum, frame):  # noqa: ARG001
        if request.requested:
            raise Interrupted()
        request.requested = True
        console.print("stopping after this step, once its state is saved "
                      "(again to stop at once, losing it)")

    signals = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signals.insert(0, signal.SIGINT)
    try:
        previous = {sig: signal.signal(sig, handler) for sig in signals}
    except ValueError:  # not the main thread
        yield request
        return
    try:
        yield request
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
