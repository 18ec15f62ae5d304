"""Helpers shared by the simulation and collect tests (imported, not a pytest conftest)."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from contextlib import closing
from typing import Any

import numpy as np
import pytest

from retinakit.sim import HandEyeConfig

#: Small images keep rendering tests fast.
SMALL = {"width": 160, "height": 100}


def centring_action(info: dict) -> np.ndarray:
    """The action that moves the end effector straight over the target (an ideal policy)."""
    scale = np.asarray(HandEyeConfig().action_scale)
    offset = np.asarray(info["object_xyz"][:2]) - np.asarray(info["ee_xy"])
    return np.clip(offset / scale, -1, 1).astype(np.float32)


def in_fresh_process(function: Callable[..., Any], *args: Any) -> Any:
    """``function(*args)`` in a new (spawned) Python process: PyBullet allows one EGL context
    per process, and an earlier test in this one may hold it (the EGL renderer then falls back
    to tiny). ``function`` must be importable (module level)."""
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(function, args)


def run_with_renderer(case: Callable[..., bool], renderer: str, *args: Any) -> None:
    """A test case that renders: ``case(renderer, *args)`` asserts and returns False when the
    renderer it got is not the one asked for. EGL cases run in a process of their own (see
    :func:`in_fresh_process`) and skip where EGL is not available."""
    if renderer != "egl":
        assert case(renderer, *args), f"the {renderer} renderer was not available"
    elif not in_fresh_process(case, renderer, *args):
        pytest.skip("EGL is not available here")


__all__ = ["SMALL", "centring_action", "closing", "in_fresh_process", "run_with_renderer"]
