"""keep_freed_memory: large buffers allocated and freed again reuse their pages (no new page
faults), in the process and in the processes it starts; a setting in the environment stands."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from retinakit.allocator import SETTINGS, keep_freed_memory, keeps_freed_memory
from retinakit.benchmarks.record import machine_state

# A fresh interpreter allocates, fills and frees a 48 MiB buffer (above glibc's 32 MiB mmap
# ceiling, like a batch of ResNet activations) 20 times and prints its minor page faults, in
# 4 KiB pages whatever the machine's transparent-huge-page mode (prctl PR_SET_THP_DISABLE).
_FAULTS = textwrap.dedent(
    """
    import ctypes, resource, sys
    from retinakit.allocator import keep_freed_memory
    if sys.argv[1] == "keep":
        assert keep_freed_memory()
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    libc.prctl(41, 1, 0, 0, 0)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(20):
        buffer = libc.malloc(48 * 2**20)
        ctypes.memset(buffer, 1, 48 * 2**20)
        libc.free(buffer)
    print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    """
)
_PAGES_PER_BUFFER = 48 * 2**20 // 4096


def _faults(mode: str, **env: str) -> int:
    clean = {k: v for k, v in os.environ.items() if k not in {s[0] for s in SETTINGS}}
    out = subprocess.run(
        [sys.executable, "-c", _FAULTS, mode], env={**clean, **env},
        capture_output=True, text=True, check=True,
    )
    return int(out.stdout)


pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="glibc's malloc settings (Linux)"
)


def test_freed_buffers_are_reused_without_page_faults():
    stock = _faults("stock")
    kept = _faults("keep")
    # glibc's default maps and unmaps each buffer: every page faults in again, every time
    assert stock > 15 * _PAGES_PER_BUFFER
    # kept: the pages of the first buffer serve all the others
    assert kept < 2 * _PAGES_PER_BUFFER


def test_children_inherit_the_settings_and_the_environment_wins():
    # what keep_freed_memory exports is what a spawned child's glibc reads at start-up
    exported = {variable: str(value) for variable, _, value in SETTINGS}
    assert _faults("stock", **exported) < 2 * _PAGES_PER_BUFFER
    # a value already in the environment (here glibc's defaults) is left as it is
    script = (
        "import os; from retinakit.allocator import keep_freed_memory, keeps_freed_memory; "
        "keep_freed_memory(); "
        "print(os.environ['MALLOC_MMAP_MAX_'], os.environ['MALLOC_TRIM_THRESHOLD_'], "
        "keeps_freed_memory())"
    )
    out = subprocess.run(
        [sys.executable, "-c", script],
        env={**os.environ, "MALLOC_MMAP_MAX_": "65536", "MALLOC_TRIM_THRESHOLD_": "131072"},
        capture_output=True, text=True, check=True,
    )
    assert out.stdout.split() == ["65536", "131072", "False"]  # what bench records say
    defaults = {"MALLOC_MMAP_MAX_": "65536", "MALLOC_TRIM_THRESHOLD_": "131072"}
    assert _faults("keep", **defaults) > 15 * _PAGES_PER_BUFFER


def test_the_settings_are_what_bench_records_report(monkeypatch):
    for variable, _, _ in SETTINGS:
        monkeypatch.delenv(variable, raising=False)
    assert not keeps_freed_memory() and not machine_state()["keeps_freed_memory"]
    keep_freed_memory()  # this test process from here on: harmless, the arithmetic is the same
    assert keeps_freed_memory() and machine_state()["keeps_freed_memory"]
