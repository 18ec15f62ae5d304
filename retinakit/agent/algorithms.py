"""The agents' algorithms (``train-agent --algo``): which model class each one trains, loads
and exports, and its deterministic actor.

- ``ddpg`` (the default, the paper's): :class:`~retinakit.agent.policies.PaperDDPG` with the
  hand-fused update (:mod:`retinakit.agent.fast_update`);
- ``td3``: :class:`~retinakit.agent.policies.PaperTD3`, SB3's TD3 on the same networks (two
  late-action critics), its target policy smoothing (noise 0.2 clipped at 0.5) and actor
  updates every second step, SB3's defaults;
- ``sac``: :class:`~retinakit.agent.policies.PaperSAC`, SB3's SAC with the same hidden sizes
  and LayerNorm (a squashed-Gaussian actor, two late-action critics, entropy coefficient
  learnt); it is evaluated deterministically (the squashed mean).

All three take the paper's learning rates, critic L2 decay, tau, gamma, buffer, batch and
warm-up from :class:`~retinakit.agent.train.TrainAgentConfig`; DDPG and TD3 explore with its
decaying Gaussian noise, SAC by sampling its own policy. A config without ``algo`` (older
files) means ``ddpg`` (:func:`algorithm_of`).
"""

from __future__ import annotations

from typing import Any

from retinakit.config import require

#: The algorithms ``train-agent --algo`` knows, the first the default.
ALGORITHMS = ("ddpg", "td3", "sac")
DEFAULT_ALGORITHM = ALGORITHMS[0]
#: How each is named in titles and cards.
TITLES = {"ddpg": "DDPG", "td3": "TD3", "sac": "SAC"}


def check_algorithm(algo: str) -> None:
    """One-line ConfigError for an unknown algorithm."""
    require(
        algo in ALGORITHMS,
        f"--algo: expected one of {', '.join(ALGORITHMS)}, found {algo!r}",
    )


def algorithm_of(config: dict[str, Any]) -> str:
    """The algorithm of a stored training config (absent: ``ddpg``, the only one before)."""
    return str(config.get("algo", DEFAULT_ALGORITHM))


def model_class(algo: str) -> type:
    """retinakit's model class of ``algo`` (what trains, checkpoints and loads it)."""
    from retinakit.agent.policies import PaperDDPG, PaperSAC, PaperTD3

    check_algorithm(algo)
    return {"ddpg": PaperDDPG, "td3": PaperTD3, "sac": PaperSAC}[algo]


def sb3_class(algo: str) -> type:
    """SB3's own class of ``algo`` (what loads an exported zip without retinakit)."""
    from stable_baselines3 import DDPG, SAC, TD3

    check_algorithm(algo)
    return {"ddpg": DDPG, "td3": TD3, "sac": SAC}[algo]


def policy_class(algo: str) -> type:
    """The policy (actor and critics) class of ``algo``."""
    from retinakit.agent.policies import PaperPolicy, PaperSACPolicy

    check_algorithm(algo)
    return PaperSACPolicy if algo == "sac" else PaperPolicy


def new_model(
    algo: str, venv: Any, *, update_mode: str, policy_kwargs: dict[str, Any],
    grad_clip: float | None = None, target_policy_noise: float | None = None,
    target_noise_clip: float = 0.5, **kwargs: Any
) -> Any:
    """A fresh model of ``algo`` on ``venv``. ``update_mode`` (DDPG's gradient step) applies to
    DDPG only; ``grad_clip`` (None: none) to every algorithm; ``target_policy_noise`` (None:
    the algorithm's own, DDPG none, TD3 SB3's 0.2) and ``target_noise_clip`` to DDPG and TD3;
    ``kwargs`` are the SB3 arguments every algorithm shares (learning_rate, buffer_size,
    action_noise, seed, ...)."""
    cls = model_class(algo)
    if algo == "ddpg":
        kwargs["update_mode"] = update_mode
    if target_policy_noise is not None:
        require(algo != "sac", "--target-policy-noise: DDPG and TD3 only (SAC's critic "
                "targets sample its own policy)")
        kwargs.update(target_policy_noise=float(target_policy_noise),
                      target_noise_clip=float(target_noise_clip))
    return cls(policy_class(algo), venv, policy_kwargs=policy_kwargs, grad_clip=grad_clip,
               **kwargs)


def deterministic_actor(model: Any) -> Any:
    """The module (``torch.nn.Module``) mapping a standardised state to the noiseless action in
    [-1, 1]: the actor itself, or SAC's squashed mean (:class:`SquashedMeanActor`)."""
    from stable_baselines3 import SAC

    from retinakit.agent.policies import SquashedMeanActor

    if isinstance(model, SAC):
        return SquashedMeanActor(model.actor)
    return model.actor
