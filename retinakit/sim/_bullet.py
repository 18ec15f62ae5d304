"""PyBullet, imported quietly, and a helper to silence the C-level output it prints.

``import pybullet`` prints its build time on stdout and the EGL plugin prints GL details on
stdout and stderr; CLI commands promise clean stdout (``--json``), so sim modules import
PyBullet from here.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

_libc = ctypes.CDLL(None)


@contextmanager
def quiet_output() -> Iterator[None]:
    """Silence C-level stdout and stderr (the EGL plugin prints GL details to both), so CLI
    output stays clean."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    _libc.fflush(None)
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        _libc.fflush(None)  # C-level buffers must drain into /dev/null, not later into stdout
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


with quiet_output():
    import pybullet as p  # noqa: E402

__all__ = ["p", "quiet_output"]
