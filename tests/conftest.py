"""Shared test settings: small thread counts keep the suite steady on a 2-core machine."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.cli_entry import use_checkout_cli

os.environ.setdefault("OMP_NUM_THREADS", "1")
use_checkout_cli()  # `import retinakit_cli` loads this checkout's cli/ (see tests/cli_entry.py)

#: The shared reference data (RetinaVision tables), present beside the project on dev machines.
SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture
def shared_reference() -> Path:
    """Path of ../shared/reference/retinavision, or skip when ../shared is absent."""
    path = SHARED / "reference" / "retinavision"
    if not path.is_dir():
        pytest.skip("../shared/reference/retinavision is not present")
    return path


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
