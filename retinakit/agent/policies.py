"""The paper's DDPG actor (Table III) and critic (Table IV) as a stable-baselines3 policy.

SB3's stock TD3/DDPG networks have no LayerNorm and feed the action into the critic's first
layer. The paper (after He et al.) uses::

    actor : state -> Fc400 ReLU -> LayerNorm -> Fc300 ReLU -> LayerNorm -> Fc(action) tanh
    critic: state -> Fc400 ReLU -> LayerNorm -> [., action] -> Fc300 ReLU -> LayerNorm -> Fc 1

:class:`PaperPolicy` subclasses :class:`~stable_baselines3.td3.policies.TD3Policy` and only
overrides ``make_actor`` / ``make_critic`` (plus the critic's own optimiser: lr 1e-3 with L2
decay 0.01, where SB3 would give both networks one learning rate and one weight decay), so
``save`` / ``load`` work unchanged. :class:`PaperDDPG` is SB3's DDPG with the two learning
rates kept apart and the warm-up phase drawing its actions from the noise function.

The other algorithms of ``train-agent --algo`` use the same networks where they apply:
:class:`PaperTD3` (SB3's TD3 on :class:`PaperPolicy` with two critics) and :class:`PaperSAC`
(SB3's SAC on :class:`PaperSACPolicy`: Table III's LayerNorm trunk under SAC's Gaussian heads,
two late-action critics). The policy classes import nothing of retinakit, so an exported zip
can carry them by value (``retinakit export --format sb3``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DDPG
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import update_learning_rate
from stable_baselines3.sac import SAC
from stable_baselines3.sac.policies import Actor as SACActor
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3 import TD3
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn

from retinakit.agent.diagnostics import (
    UNSAVED,
    clip_coefficient,
    grad_norm,
    recorder_of,
    sb3_update,
    update_row,
)
from retinakit.agent.fast_update import UPDATE_MODES, FusedDDPGStep, UnsupportedNetwork
from retinakit.errors import NonFiniteError

#: Layers that compute the same in training and eval mode (set_training_mode skips them).
_MODE_FREE_MODULES = (nn.Linear, nn.ReLU, nn.LayerNorm, nn.Tanh, nn.Flatten, nn.Identity)


def _hidden_block(n_in: int, n_out: int, layer_norm: bool) -> list[nn.Module]:
    """Fc -> ReLU -> LayerNorm, in the paper's order (the norm comes after the activation)."""
    layers: list[nn.Module] = [nn.Linear(n_in, n_out), nn.ReLU()]
    if layer_norm:
        layers.append(nn.LayerNorm(n_out))
    return layers


class LayerNormActor(Actor):
    """Table III: Fc400 ReLU -> LayerNorm -> Fc300 ReLU -> LayerNorm -> Fc(action) tanh."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        layer_norm: bool = True,
    ):
        # Skip Actor.__init__ (it builds SB3's plain MLP); set up what it would have set.
        BasePolicy.__init__(
            self,
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
            squash_output=True,
        )
        self.net_arch = list(net_arch)
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self.layer_norm = layer_norm
        layers: list[nn.Module] = []
        n_in = features_dim
        for width in self.net_arch:
            layers += _hidden_block(n_in, width, layer_norm)
            n_in = width
        layers += [nn.Linear(n_in, get_action_dim(action_space)), nn.Tanh()]
        self.mu = nn.Sequential(*layers)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["layer_norm"] = self.layer_norm
        return data


class LateActionQNetwork(nn.Module):
    """Table IV: the state goes through Fc400 ReLU LayerNorm, then the action joins at Fc300."""

    def __init__(self, state_dim: int, action_dim: int, net_arch: list[int], layer_norm: bool):
        super().__init__()
        if len(net_arch) < 2:
            raise ValueError(f"the critic needs at least 2 hidden layers, got net_arch={net_arch}")
        self.state_net = nn.Sequential(*_hidden_block(state_dim, net_arch[0], layer_norm))
        layers: list[nn.Module] = []
        n_in = net_arch[0] + action_dim
        for width in net_arch[1:]:
            layers += _hidden_block(n_in, width, layer_norm)
            n_in = width
        layers.append(nn.Linear(n_in, 1))
        self.joint_net = nn.Sequential(*layers)

    def forward(self, state: th.Tensor, action: th.Tensor) -> th.Tensor:
        hidden = self.state_net(state)
        return self.joint_net(th.cat([hidden, action], dim=1))


class LateActionCritic(ContinuousCritic):
    """SB3's ContinuousCritic with :class:`LateActionQNetwork` heads (``n_critics`` of them)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 1,
        share_features_extractor: bool = False,
        layer_norm: bool = True,
    ):
        from stable_baselines3.common.policies import BaseModel

        # Skip ContinuousCritic.__init__ (it builds action-at-the-input MLPs).
        BaseModel.__init__(
            self,
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        action_dim = get_action_dim(action_space)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.layer_norm = layer_norm
        self.q_networks: list[nn.Module] = []
        for idx in range(n_critics):
            q_net = LateActionQNetwork(features_dim, action_dim, list(net_arch), layer_norm)
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net(features, actions) for q_net in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class PaperNetworks:
    """What the paper's TD3/DDPG and SAC policies share: the late-action critic, the critic's
    own Adam optimiser, and the extra keyword arguments (all saved with the model):

    - ``layer_norm``: LayerNorm after each hidden ReLU (True, as Tables III/IV).
    - ``critic_learning_rate``: the critic's Adam learning rate (1e-3); the actor uses the
      algorithm's ``learning_rate`` (1e-4).
    - ``critic_weight_decay``: L2 decay on the critic only (0.01).

    A mixin: it comes before SB3's policy class in the bases.
    """

    def __init__(
        self,
        *args: Any,
        layer_norm: bool = True,
        critic_learning_rate: float = 1e-3,
        critic_weight_decay: float = 0.01,
        **kwargs: Any,
    ):
        self.layer_norm = layer_norm
        self.critic_learning_rate = float(critic_learning_rate)
        self.critic_weight_decay = float(critic_weight_decay)
        kwargs.setdefault("net_arch", [400, 300])
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        # SB3 gives both networks one optimizer_kwargs: the L2 decay belongs to the critic only.
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(),
            lr=self.critic_learning_rate,
            **{**self.optimizer_kwargs, "weight_decay": self.critic_weight_decay},
        )

    def make_critic(
        self, features_extractor: BaseFeaturesExtractor | None = None
    ) -> LateActionCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LateActionCritic(**critic_kwargs, layer_norm=self.layer_norm).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            layer_norm=self.layer_norm,
            critic_learning_rate=self.critic_learning_rate,
            critic_weight_decay=self.critic_weight_decay,
        )
        return data


class PaperPolicy(PaperNetworks, TD3Policy):
    """TD3/DDPG policy with the paper's LayerNorm actor and late-action critic (the extra
    keyword arguments: :class:`PaperNetworks`)."""

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> LayerNormActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return LayerNormActor(**actor_kwargs, layer_norm=self.layer_norm).to(self.device)

    def set_training_mode(self, mode: bool) -> None:
        # SB3 flips the mode twice per environment step (predict, then train); walking every
        # module each time costs ~0.25 ms here. These networks compute the same in both modes
        # (no dropout, no batch norm), so only the flag is kept; others walk on a change.
        if self._mode_free():
            self.training = mode
            return
        if self.training == mode and self.actor.training == mode and self.critic.training == mode:
            return
        super().set_training_mode(mode)

    def _mode_free(self) -> bool:
        """Whether no module of the policy behaves differently in training and eval mode."""
        cached = self.__dict__.get("_mode_free_cache")
        if cached is None:
            leaves = [m for m in self.modules() if next(m.children(), None) is None]
            cached = all(type(m) in _MODE_FREE_MODULES for m in leaves)
            self.__dict__["_mode_free_cache"] = cached
        return cached


def refuse_nonfinite_losses(model: Any, critic_loss: float, actor_loss: float) -> None:
    """Stop a training whose losses came out NaN or infinite (NonFiniteError, one line): what
    follows would train on nothing; its checkpoint keeps the last good state."""
    if not (np.isfinite(critic_loss) and np.isfinite(actor_loss)):
        raise NonFiniteError(
            f"train-agent: the losses came out critic {critic_loss}, actor {actor_loss} "
            f"(updates up to {model._n_updates}); stopped: its checkpoint keeps the last "
            "saved state")


def refuse_nonfinite_logged_losses(model: Any) -> None:
    """:func:`refuse_nonfinite_losses` on the losses SB3's own ``train`` logged (TD3, SAC)."""
    logged = model.logger.name_to_value
    refuse_nonfinite_losses(model, logged.get("train/critic_loss", 0.0),
                            logged.get("train/actor_loss", 0.0))


def _check_warmup(warmup: str) -> None:
    if warmup not in ("noise", "uniform"):
        raise ValueError(f"warmup must be 'noise' or 'uniform', got {warmup!r}")


def _flush_denormals() -> None:
    # The critic's L2 decay drives weights into subnormal floats, which x86 CPUs compute
    # ~100x slower (measured: 101 ms vs 1.2 ms per critic forward after 10k steps).
    # Flushing them to zero changes no result that matters and keeps updates fast.
    th.set_flush_denormal(True)


def paper_learning_rates(model: Any) -> None:
    """The paper's two Adam rates on an SB3 off-policy model: the actor follows the model's
    ``learning_rate`` schedule, the critic keeps its policy's ``critic_learning_rate`` (SB3
    would set one rate on every optimiser before each update); SAC's entropy-coefficient
    optimiser follows the critic's rate (at the actor's 1e-4 the coefficient would need ~46k
    updates to fall from 1 to 0.01)."""
    actor_lr = model.lr_schedule(model._current_progress_remaining)
    model.logger.record("train/learning_rate", actor_lr)
    update_learning_rate(model.actor.optimizer, actor_lr)
    update_learning_rate(model.critic.optimizer, model.policy.critic_learning_rate)
    entropy = getattr(model, "ent_coef_optimizer", None)
    if entropy is not None:
        update_learning_rate(entropy, model.policy.critic_learning_rate)


def noise_warmup_action(
    model: Any, learning_starts: int, action_noise: ActionNoise | None, n_envs: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """``warmup="noise"``: during the first ``learning_starts`` steps the action drawn from the
    noise function (``(env action, buffer action)``); None when the model acts itself."""
    if (
        model.warmup == "noise"
        and action_noise is not None
        and model.num_timesteps < learning_starts
    ):
        noise = np.asarray(action_noise(), dtype=np.float32).reshape(n_envs, -1)
        buffer_action = np.clip(noise, -1.0, 1.0)
        return model.policy.unscale_action(buffer_action), buffer_action
    return None


class PaperDDPG(DDPG):
    """SB3 DDPG as the paper trains it.

    - The actor follows ``learning_rate``; the critic keeps its policy's ``critic_learning_rate``
      (SB3 would reset both optimisers to one rate before every update).
    - ``warmup="noise"``: during the first ``learning_starts`` steps the action is drawn from
      the action-noise function (the paper's "random exploration using actions drawn from the
      noise function"), not uniformly; ``warmup="uniform"`` keeps SB3's behaviour.
    - ``update_mode``: how a gradient step is computed, the same maths each time:
      ``"fused"`` (default) the hand-fused step of :mod:`retinakit.agent.fast_update`
      (falls back to ``"autograd"`` for networks it does not know); ``"compiled"`` the same
      with its gradient functions through ``torch.compile`` (Adam and the soft updates stay
      eager; compiling takes ~10-60 s on first use); ``"autograd"`` the step
      written out with autograd below; ``"sb3"`` SB3's own ``TD3.train`` (the reference the
      others are tested and benchmarked against).
    - Options off by default (the paper's DDPG has neither), the same in every ``update_mode``:
      ``target_policy_noise`` (> 0: TD3's target policy smoothing, Gaussian noise of that std
      clipped at +-``target_noise_clip`` on the target actor's action; SB3's own attribute
      names) and ``grad_clip`` (each network's gradient clipped to that global L2 norm before
      Adam, as ``clip_grad_norm_`` and SB3's ``max_grad_norm`` of PPO/A2C do).
    - Every update records its diagnostics (:mod:`retinakit.agent.diagnostics`).
    """

    def __init__(
        self, *args: Any, warmup: str = "noise", update_mode: str = "fused",
        target_policy_noise: float = 0.0, target_noise_clip: float = 0.5,
        grad_clip: float | None = None, **kwargs: Any
    ):
        _check_warmup(warmup)
        if update_mode not in UPDATE_MODES:
            raise ValueError(f"update_mode must be one of {UPDATE_MODES}, got {update_mode!r}")
        self.warmup = warmup
        self.update_mode = update_mode
        self._fused: FusedDDPGStep | None | bool = None
        _flush_denormals()
        super().__init__(*args, **kwargs)
        # after DDPG's __init__, which sets TD3's smoothing off (what TD3.train then reads)
        self.target_policy_noise = float(target_policy_noise)
        self.target_noise_clip = float(target_noise_clip)
        self.grad_clip = None if grad_clip is None else float(grad_clip)

    def _update_learning_rate(
        self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer
    ) -> None:
        paper_learning_rates(self)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_fused", *UNSAVED]

    def fused_step(self) -> FusedDDPGStep | None:
        """The hand-fused step of this model's networks (None where they are not the paper's)."""
        fused = getattr(self, "_fused", None)
        if fused is False:
            return None
        if fused is None or fused.policy is not self.policy or not fused.intact():
            try:
                fused = FusedDDPGStep(self)
            except UnsupportedNetwork:
                fused = False
            if fused and getattr(self, "update_mode", "fused") == "compiled":
                fused.compile()
            self._fused = fused
        return fused or None

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """``gradient_steps`` DDPG updates in the model's ``update_mode``."""
        mode = getattr(self, "update_mode", "fused")
        if mode == "sb3":
            with sb3_update(self, gradient_steps):
                TD3.train(self, gradient_steps, batch_size)
            return
        fused = self.fused_step() if mode in ("fused", "compiled") else None
        if fused is not None and fused.supports(self.replay_buffer):
            self._train_fused(fused, gradient_steps, batch_size)
        else:
            self._train_autograd(gradient_steps, batch_size)

    def _train_fused(self, fused: FusedDDPGStep, gradient_steps: int, batch_size: int) -> None:
        """The same updates as :meth:`_train_autograd`, through :class:`FusedDDPGStep`."""
        from retinakit.agent.normalise import MaskedVecNormalize, stats_of

        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        env = self._vec_normalize_env
        normalise_obs = normalise_reward = None
        if isinstance(env, MaskedVecNormalize):
            normalise_obs = stats_of(env).normalise  # frozen: the same for every batch here
        elif env is not None:
            normalise_obs = env.normalize_obs
        if env is not None and env.norm_reward:
            normalise_reward = env.normalize_reward
        options = dict(grad_clip=getattr(self, "grad_clip", None),
                       target_noise=float(getattr(self, "target_policy_noise", 0.0)),
                       noise_clip=float(getattr(self, "target_noise_clip", 0.5)))
        recorder = recorder_of(self)
        losses = []
        for _ in range(gradient_steps):
            self._n_updates += 1
            batch = fused.sample(self.replay_buffer, batch_size, normalise_obs, normalise_reward)
            critic_loss, actor_loss, row = fused.step(*batch, self.gamma, self.tau, **options)
            losses.append(th.stack((critic_loss, actor_loss)))
            recorder.add_row(row)
        mean = th.stack(losses).mean(0).tolist()
        self._refuse_nonfinite(mean[0], mean[1])
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_loss", mean[1])
        self.logger.record("train/critic_loss", mean[0])

    def _refuse_nonfinite(self, critic_loss: float, actor_loss: float) -> None:
        refuse_nonfinite_losses(self, critic_loss, actor_loss)

    def _train_autograd(self, gradient_steps: int, batch_size: int = 100) -> None:
        """DDPG updates (Lillicrap et al.), one minibatch per gradient step.

        Same maths as SB3's TD3.train with DDPG's settings (one critic, no target smoothing
        unless ``target_policy_noise``, actor updated every step), written out so it reads like
        the paper, and leaner: the critic's weights are frozen while the actor's loss is
        back-propagated through it, and the soft target updates are one fused ``lerp`` per
        network.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        critic_params = list(self.critic.parameters())
        actor_params = list(self.actor.parameters())
        smoothing = float(getattr(self, "target_policy_noise", 0.0))
        noise_clip = float(getattr(self, "target_noise_clip", 0.5))
        clip = getattr(self, "grad_clip", None)
        recorder = recorder_of(self)
        critic_losses, actor_losses = [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discount = batch.discounts if batch.discounts is not None else self.gamma

            # Critic: regress Q(s, a) on y = r + gamma * (1 - done) * Q'(s', mu'(s')).
            with th.no_grad():
                next_action = self.actor_target(batch.next_observations)
                if smoothing > 0:  # TD3's target policy smoothing, its draw as TD3.train's
                    noise = batch.actions.clone().data.normal_(0, smoothing)
                    noise = noise.clamp(-noise_clip, noise_clip)
                    next_action = (next_action + noise).clamp(-1, 1)
                next_q = self.critic_target.q1_forward(batch.next_observations, next_action)
                target_q = batch.rewards + (1.0 - batch.dones) * discount * next_q
            current_q = self.critic(batch.observations, batch.actions)
            critic_loss = sum(F.mse_loss(q, target_q) for q in current_q)
            self.critic.optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()  # type: ignore[union-attr]
            critic_norm = self._clip_grads(critic_params, clip)
            self.critic.optimizer.step()
            critic_losses.append(float(critic_loss.detach()))  # type: ignore[union-attr]

            # Actor: ascend Q(s, mu(s)); the critic only passes the gradient on.
            for param in critic_params:
                param.requires_grad_(False)
            action = self.actor(batch.observations)
            actor_loss = -self.critic.q1_forward(batch.observations, action).mean()
            self.actor.optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            actor_norm = self._clip_grads(actor_params, clip)
            self.actor.optimizer.step()
            for param in critic_params:
                param.requires_grad_(True)
            actor_losses.append(float(actor_loss.detach()))
            recorder.add_row(update_row(critic_loss, actor_loss, current_q[0], action,
                                        critic_norm, actor_norm))

            # Soft target updates: theta' <- (1 - tau) theta' + tau theta.
            with th.no_grad():
                for net, target in (
                    (self.critic, self.critic_target),
                    (self.actor, self.actor_target),
                ):
                    th._foreach_lerp_(list(target.parameters()), list(net.parameters()), self.tau)
        self._refuse_nonfinite(float(np.mean(critic_losses)), float(np.mean(actor_losses)))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))

    @staticmethod
    def _clip_grads(params: list[th.Tensor], clip: float | None) -> th.Tensor:
        """The gradients' global norm; scaled down to ``clip`` where given (as
        ``clip_grad_norm_``)."""
        grads = [p.grad for p in params if p.grad is not None]
        norm = grad_norm(grads)
        if clip is not None:
            th._foreach_mul_(grads, clip_coefficient(norm, float(clip)))
        return norm

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        warm = noise_warmup_action(self, learning_starts, action_noise, n_envs)
        if warm is not None:
            return warm
        mode = getattr(self, "update_mode", "fused")
        fused = self.fused_step() if mode in ("fused", "compiled") else None
        if fused is None or self.num_timesteps < learning_starts or self.use_sde:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        # SB3's path (predict, scale, add noise, clip, unscale) with the actor run directly:
        # the same kernels give the same action, without predict's per-call overhead.
        unscaled_action = self.policy.unscale_action(fused.act(self._last_obs))
        scaled_action = self.policy.scale_action(unscaled_action)
        if action_noise is not None:
            scaled_action = np.clip(scaled_action + action_noise(), -1, 1)
        return self.policy.unscale_action(scaled_action), scaled_action


class PaperOffPolicy:
    """What PaperTD3 and PaperSAC add to SB3's algorithm (a mixin, before it in the bases): the
    noise-drawn warm-up (``warmup``), the paper's two learning rates, and NaN losses refused
    after SB3's own ``train``; ``grad_clip`` (each network's gradient clipped to that global
    norm before Adam, through a hook: :func:`~retinakit.agent.diagnostics.install_sb3_probes`)
    and the diagnostics of every update. ``noise_after_warmup``: whether the action noise still
    applies once the policy acts (TD3: yes; SAC samples its own policy)."""

    noise_after_warmup = True

    def __init__(self, *args: Any, warmup: str = "noise", grad_clip: float | None = None,
                 **kwargs: Any):
        _check_warmup(warmup)
        self.warmup = warmup
        self.grad_clip = None if grad_clip is None else float(grad_clip)
        _flush_denormals()
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *UNSAVED]

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        with sb3_update(self, gradient_steps):
            super().train(gradient_steps, batch_size)
        refuse_nonfinite_logged_losses(self)

    def _update_learning_rate(
        self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer
    ) -> None:
        paper_learning_rates(self)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        warm = noise_warmup_action(self, learning_starts, action_noise, n_envs)
        if warm is not None:
            return warm
        noise = action_noise if self.noise_after_warmup else None
        return super()._sample_action(learning_starts, noise, n_envs)


class PaperTD3(PaperOffPolicy, TD3):
    """SB3's TD3 (twin critics, target policy smoothing, delayed actor updates) on the paper's
    networks (:class:`PaperPolicy`, ``n_critics`` 2) and learning rates, with the same
    noise-drawn warm-up as :class:`PaperDDPG`. Its updates are SB3's own ``TD3.train``."""


class LayerNormSACActor(SACActor):
    """SAC's squashed-Gaussian actor with Table III's trunk: Fc400 ReLU -> LayerNorm -> Fc300
    ReLU -> LayerNorm, then SB3's mean and log-std heads (tanh after sampling)."""

    def __init__(self, *args: Any, layer_norm: bool = True, **kwargs: Any):
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("LayerNormSACActor: gSDE (use_sde) is not supported")
        self.layer_norm = layer_norm
        layers: list[nn.Module] = []
        n_in = self.features_dim
        for width in self.net_arch:
            layers += _hidden_block(n_in, width, layer_norm)
            n_in = width
        self.latent_pi = nn.Sequential(*layers)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["layer_norm"] = self.layer_norm
        return data


class PaperSACPolicy(PaperNetworks, SACPolicy):
    """SAC policy with the paper's networks: :class:`LayerNormSACActor` and the late-action
    critic (:class:`LateActionCritic`, two of them), and the critic's own optimiser (lr 1e-3,
    L2 0.01), as :class:`PaperNetworks` gives :class:`PaperPolicy`."""

    def make_actor(
        self, features_extractor: BaseFeaturesExtractor | None = None
    ) -> LayerNormSACActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return LayerNormSACActor(**actor_kwargs, layer_norm=self.layer_norm).to(self.device)


class PaperSAC(PaperOffPolicy, SAC):
    """SB3's SAC (entropy coefficient learnt, ``ent_coef="auto"``) on :class:`PaperSACPolicy`
    with the paper's learning rates (:func:`paper_learning_rates`) and warm-up: the first
    ``learning_starts`` actions from the noise function, then the stochastic policy's own
    samples, no noise added (the action noise is kept only for the warm-up). Its updates are
    SB3's own ``SAC.train``; evaluation acts deterministically (the squashed mean)."""

    noise_after_warmup = False


class SquashedMeanActor(nn.Module):
    """SAC's deterministic action as a plain module: ``tanh(mu(trunk(state)))``, what
    ``predict(..., deterministic=True)`` gives (for exports)."""

    def __init__(self, actor: SACActor) -> None:
        super().__init__()
        self.latent_pi = actor.latent_pi
        self.mu = actor.mu

    def forward(self, state: th.Tensor) -> th.Tensor:
        return th.tanh(self.mu(self.latent_pi(state.flatten(1))))
