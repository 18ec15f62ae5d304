"""The DDPG agent (paper III.C, IV): the policy, its exploration noise, state statistics,
states (dynamics, features), training, the agent artifact and evaluation.

- :class:`PaperPolicy`, :class:`PaperDDPG`: Tables III/IV actor and critic on SB3's DDPG;
  :class:`PaperTD3`, :class:`PaperSAC` (:class:`PaperSACPolicy`): SB3's TD3 and SAC on the same
  networks (``train-agent --algo``; :mod:`retinakit.agent.algorithms`);
- :class:`ScaledNormalNoise`, :class:`NoiseDecayCallback`: Gaussian noise, scale 1.0 -> 0.02;
- :class:`MaskedVecNormalize`, :class:`NormaliserStats`: running mean/std of (part of) the state;
- :func:`make_state_env`, :class:`FeatureState`: the agent's state from the environment;
  :class:`BatchedVisionState`: features states of parallel environments, one vision batch;
- :class:`FusedDDPGStep`: the hand-fused DDPG gradient step (``PaperDDPG(update_mode=...)``);
- :func:`train_agent` with :class:`TrainAgentConfig`: ``retinakit train-agent``;
- :func:`load` -> :class:`AgentModel` (``.predict(state)``), :func:`read_curve`;
- :func:`actor_module`: the actor with the normaliser folded in (what ``export`` writes);
- :func:`evaluate_agent` with :class:`EvaluateAgentConfig`: ``retinakit evaluate AGENT``;
- :func:`track` with :class:`TrackConfig`: ``retinakit track AGENT`` (a moving target).
"""

from retinakit.agent.actor import NormalisedActor, actor_module
from retinakit.agent.artifact import AgentModel, load, read_curve
from retinakit.agent.batched import BatchedVisionState
from retinakit.agent.episodes import EpisodeRecord, mean_episode_reward, run_episode
from retinakit.agent.evaluate import (
    AgentEvaluation,
    EvaluateAgentConfig,
    evaluate_agent,
    write_agent_evaluation,
)
from retinakit.agent.fast_update import FusedDDPGStep
from retinakit.agent.noise import NoiseDecayCallback, ScaledNormalNoise, linear_noise_scale
from retinakit.agent.normalise import MaskedVecNormalize, NormaliserStats
from retinakit.agent.policies import (
    LateActionCritic,
    LateActionQNetwork,
    LayerNormActor,
    PaperDDPG,
    PaperPolicy,
    PaperSAC,
    PaperSACPolicy,
    PaperTD3,
)
from retinakit.agent.states import FeatureState, make_state_env
from retinakit.agent.tracking import TrackConfig, TrackResult, track, write_tracking
from retinakit.agent.train import TrainAgentConfig, TrainAgentResult, train_agent

__all__ = [
    "NormalisedActor",
    "actor_module",
    "AgentEvaluation",
    "AgentModel",
    "BatchedVisionState",
    "EpisodeRecord",
    "EvaluateAgentConfig",
    "FeatureState",
    "FusedDDPGStep",
    "LateActionCritic",
    "LateActionQNetwork",
    "LayerNormActor",
    "MaskedVecNormalize",
    "NoiseDecayCallback",
    "NormaliserStats",
    "PaperDDPG",
    "PaperPolicy",
    "PaperSAC",
    "PaperSACPolicy",
    "PaperTD3",
    "ScaledNormalNoise",
    "TrackConfig",
    "TrackResult",
    "TrainAgentConfig",
    "TrainAgentResult",
    "evaluate_agent",
    "linear_noise_scale",
    "load",
    "make_state_env",
    "mean_episode_reward",
    "read_curve",
    "run_episode",
    "track",
    "train_agent",
    "write_agent_evaluation",
    "write_tracking",
]
