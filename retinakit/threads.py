"""How many CPU threads torch uses: one rule for every stage.

``0`` asks for the CPUs this process may use: ``OMP_NUM_THREADS`` where it is set (a Ray
worker sets it to its reservation; a user sets it to share a machine), else every core the
process may run on. On two cores every core was the faster choice for each stage measured
(the DDPG dynamics training loop ~1.3x, the 2-env features loop ~1.2x against one thread, in
alternating rounds of one process). Beside another job on a small machine ask for 1: torch's
threads wait for each other at every operation when another process holds a core.

An agent trains to the same bits on any thread count with the fused update (the default): at
the paper's sizes its matrix products and column sums give the same bits on one thread and on
two, and it sums LayerNorm's weight and bias gradients itself (torch's backward kernel splits
the batch among threads, so its sums do not). ``tests/test_threads.py`` trains an agent on one
thread and on two and compares the weights; for agents the count is a runtime setting, which
``--resume`` may change. SB3's own update (``--update sb3``) and autograd's differ in the last
bits between counts.
"""

from __future__ import annotations

import os


def cpu_threads(requested: int = 0) -> int:
    """The thread count ``requested`` stands for (``0``: ``OMP_NUM_THREADS``, else every
    core this process may run on)."""
    if requested > 0:
        return int(requested)
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_threads(requested: int = 0) -> int:
    """Use :func:`cpu_threads` ``(requested)`` CPU threads in torch; returns the number set."""
    import torch

    n = cpu_threads(requested)
    torch.set_num_threads(n)
    return n
