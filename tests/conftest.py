"""Shared test settings: small thread counts keep the suite steady on a 2-core machine."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.cli_entry import use_checkout_cli

os.environ.setdefault("OMP_NUM_THREADS", "1")
# A test that asks torch for 2 threads (tests/test_threads.py) shares the 2 cores with the other
# xdist worker: OpenMP's spinning waits then burn a core each for every descheduled thread
# (test_threads.py: 46 s of CPU instead of 6 with other work beside it). Threads that sleep
# while they wait compute the same bits (this and subprocesses: read when torch loads).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
use_checkout_cli()  # `import retinakit_cli` loads this checkout's cli/ (see tests/cli_entry.py)

#: A folder of RetinaVision's data files (ret50k_loc.pkl, 8k_loc.pkl, 50k_tessellation.mat,
#: 8k_cort_leftloc.pkl): not shipped (no licence is stated); the tests that compare against them
#: run where this variable names such a folder, and skip elsewhere.
RETINAVISION_DATA = "RETINAKIT_RETINAVISION_DATA"


@pytest.fixture
def shared_reference() -> Path:
    """The folder $RETINAKIT_RETINAVISION_DATA names, or skip when it is unset or absent."""
    folder = os.environ.get(RETINAVISION_DATA)
    if not folder or not Path(folder).is_dir():
        pytest.skip(f"RetinaVision's data: set {RETINAVISION_DATA} to a folder that holds it")
    return Path(folder)


def start_local_ray(ray) -> None:
    """Start the suite's local Ray instance (2 CPUs, no dashboard); also what a test that
    restarts the head starts again."""
    os.environ.setdefault("RAY_worker_niceness", "0")  # workers at the suite's priority
    os.environ.setdefault("RAY_TQDM_PATCH_PRINT", "0")  # ray may replace builtins.print
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning", log_to_driver=False)


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray instance (2 CPUs, no dashboard) for the whole test session; skips when ray
    is not installed. Yields the ``ray`` module."""
    ray = pytest.importorskip("ray")
    import builtins

    started = not ray.is_initialized()
    original_print = builtins.print
    if started:
        start_local_ray(ray)
    yield ray
    if started:
        ray.shutdown()
    builtins.print = original_print  # later tests pickle `print` (tests/test_interop.py)
