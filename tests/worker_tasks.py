"""Module-level tasks that tests send to Ray workers through ``ordered_map``: a worker imports
this module to run one, so it imports little (not the test modules' agents and simulators)."""

from __future__ import annotations

import os


def auto_retina_path(_state: object, _item: object) -> tuple[str, str | None]:
    """What the retina's ``backend="auto"`` takes in this worker, and the environment's say."""
    from retinakit.retina import fast

    return fast.auto_choice(), os.environ.get(fast.BACKEND_ENV)
