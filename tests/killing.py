"""SIGKILL a stage at a chosen moment: the helper behind the tests that a killed stage's
``--resume`` gives the file of an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from retinakit.artifacts import partial_path_for

ROOT = Path(__file__).resolve().parents[1]


def own_sigint_handler(signum: int, frame: Any) -> None:  # noqa: ARG001
    """A SIGINT handler of the test's own: what a stage must put back when it ends."""
    raise KeyboardInterrupt


@contextmanager
def sigint_handled(handler: Callable[[int, Any], None] = own_sigint_handler) -> Iterator[None]:
    """Handle SIGINT with ``handler`` in the block, as in a process that has Ctrl-C, then put
    back the launch's own: a suite started from a background shell starts with SIGINT ignored
    (which a stage leaves ignored, retinakit/progress.py), one from a terminal with Python's."""
    launched = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, launched)


def run_and_kill(code: str, args: list[str], out: Path, moment: str) -> None:
    """Run ``python -c code *args`` (this checkout's retinakit) and SIGKILL it.

    ``moment`` "early": as soon as ``out``'s partial file appears (the file and its layout are
    being created); "late": once the child prints its first line, which ``code`` does after
    its first checkpoint, and then waits (so the kill lands at a known point, whatever the
    machine's load). The child must not have finished: the partial file is there and ``out``
    is not. Kills inside a write are what "early" hits; random moments are left to stress runs
    outside the suite."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE,
                            text=True, env=env)
    try:
        if moment == "early":
            deadline = time.monotonic() + 300
            while not partial_path_for(out).exists() and proc.poll() is None:
                assert time.monotonic() < deadline, "the stage never started"
                time.sleep(0.0005)
        else:
            line = proc.stdout.readline()
            assert line.strip(), "the stage ended before its first checkpoint"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL, f"the stage exited with {proc.returncode}"
    assert partial_path_for(out).exists() and not out.exists()


def assert_one_warning_at_most(err: str) -> None:
    """What resuming a killed stage may print: where it goes on from (it continued), or one
    warning line (the partial file was damaged and started again)."""
    lines = [line for line in err.splitlines()
             if line.strip() and not line.startswith(("resuming ", "seed "))]
    assert not lines or (len(lines) == 1 and "cannot be resumed" in lines[0]), err
