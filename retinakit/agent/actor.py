"""The trained actor as a plain ``torch.nn.Module`` with the state normaliser folded in.

What ``retinakit export`` writes for an agent: raw state in, action in [-1, 1] out, the same as
``AgentModel.predict(state, deterministic=True)`` without SB3 or the statistics around it (for
SAC the squashed mean of its Gaussian policy).
"""

from __future__ import annotations

import os

import numpy as np
import torch
from torch import nn

from retinakit.agent.algorithms import deterministic_actor
from retinakit.agent.artifact import AgentModel, load
from retinakit.agent.normalise import NormaliserStats


class NormalisedActor(nn.Module):
    """``actor(clip((state - mean) / sqrt(var + eps)))`` on the standardised dimensions."""

    def __init__(self, actor: nn.Module, stats: NormaliserStats) -> None:
        super().__init__()
        self.actor = actor
        self.register_buffer("mean", torch.as_tensor(np.asarray(stats.mean), dtype=torch.float32))
        scale = np.sqrt(np.asarray(stats.var) + stats.epsilon)
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
        self.register_buffer("mask", torch.as_tensor(np.asarray(stats.mask), dtype=torch.bool))
        self.clip = float(stats.clip)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        scaled = ((state - self.mean) / self.scale).clamp(-self.clip, self.clip)
        return self.actor(torch.where(self.mask, scaled, state))


def actor_module(agent: AgentModel | str | os.PathLike) -> tuple[NormalisedActor, int]:
    """The agent's deterministic actor with its normaliser, and the state dimension."""
    if not isinstance(agent, AgentModel):
        agent = load(agent)
    actor = deterministic_actor(agent.model).to("cpu").eval()
    return NormalisedActor(actor, agent.normaliser).eval(), agent.obs_dim
