"""Helpers shared by the simulation and collect tests (imported, not a pytest conftest)."""

from __future__ import annotations

from contextlib import closing

import numpy as np

from retinakit.sim import HandEyeConfig

#: Small images keep rendering tests fast.
SMALL = {"width": 160, "height": 100}


def centring_action(info: dict) -> np.ndarray:
    """The action that moves the end effector straight over the target (an ideal policy)."""
    scale = np.asarray(HandEyeConfig().action_scale)
    offset = np.asarray(info["object_xyz"][:2]) - np.asarray(info["ee_xy"])
    return np.clip(offset / scale, -1, 1).astype(np.float32)


__all__ = ["SMALL", "centring_action", "closing"]
