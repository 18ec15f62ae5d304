"""Keep freed memory in the process instead of handing it back to the kernel (glibc malloc).

glibc serves every allocation above 32 MiB (one of ResNet64's activations at 104x54, batch 32,
is 44 MiB) with its own ``mmap`` and unmaps it on free, and gives the top of the heap back once
twice its mmap threshold (at most 64 MiB) of it is free. A training step then faults every
page of its large tensors in again, zeroed by the kernel: ~70,000 page faults a second per
ResNet training here, a quarter of its CPU time as system time. :func:`keep_freed_memory`
makes malloc serve those from the heap and keep what is freed, so the next step reuses the
same pages. The arithmetic, and so every
result, is unchanged. The cost is memory: up to :data:`KEEP_BYTES` (2 GiB) freed at the top of
the heap stay with the process (a 1280x800 ResNet64 training here: ~3 GiB resident, 5 GiB just
after a validation pass, against ~1.1 GiB with glibc's defaults).

The ``retinakit`` command calls it before any command runs. glibc reads the same settings from
the environment at start-up; they are exported for the processes it starts (collect workers,
subprocess environments, a local Ray), and a value already in the environment is left as it is,
e.g. ``MALLOC_MMAP_MAX_=65536 MALLOC_TRIM_THRESHOLD_=131072`` (glibc's defaults) to compare.
"""

from __future__ import annotations

import ctypes
import os
import sys

# mallopt() parameters, from glibc's <malloc.h>
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4

#: Free memory at the top of the heap kept before any is returned (mallopt takes a C int).
KEEP_BYTES = 2**31 - 1

#: (environment variable glibc reads at start-up, mallopt parameter, value set here)
SETTINGS = (
    ("MALLOC_MMAP_MAX_", M_MMAP_MAX, 0),  # no allocation gets its own mapping
    ("MALLOC_TRIM_THRESHOLD_", M_TRIM_THRESHOLD, KEEP_BYTES),
)


def keep_freed_memory() -> bool:
    """Set this process's malloc to keep freed memory, and export the same for its children.

    Returns whether glibc's ``mallopt`` took the settings (False off Linux/glibc, where nothing
    changes). A setting already in the environment is neither overridden nor re-exported.
    """
    libc = _glibc()
    applied = libc is not None
    for variable, parameter, value in SETTINGS:
        if variable in os.environ:  # the user's (or a parent's) choice stands
            continue
        if libc is not None:
            applied = bool(libc.mallopt(parameter, value)) and applied
        os.environ[variable] = str(value)
    return applied


def keeps_freed_memory() -> bool:
    """Whether this process (and what it starts) runs with :func:`keep_freed_memory`'s settings:
    a figure measured without them is glibc's default malloc (every record before them was)."""
    return all(os.environ.get(variable) == str(value) for variable, _, value in SETTINGS)


def _glibc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018 (musl and others have no such symbol)
        return libc
    except (OSError, AttributeError):
        return None
