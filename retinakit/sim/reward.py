"""The task's reward, shared by the env and the datasets collected from it (no simulator import)."""

from __future__ import annotations

import numpy as np


def centring_reward(oracle_uv) -> float:
    """The paper's reward of a frame: -(|u| + |v|) of the target's (u, v), each clipped to
    [-1, 1] (a target out of view costs at most 2)."""
    uv = np.clip(np.asarray(oracle_uv, dtype=np.float64), -1.0, 1.0)
    return -float(np.abs(uv).sum())
