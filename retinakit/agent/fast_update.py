"""A hand-fused DDPG gradient step for the paper's actor and critic (Tables III/IV).

SB3's update (``TD3.train`` with DDPG's settings) costs ~7-20 ms per step on this CPU for two
small MLPs at batch 128 whose matrix work is ~2 ms: the rest is per-step framework work
(building two autograd graphs, ``zero_grad``/``step`` bookkeeping, a VecNormalize deep copy per
sampled batch, parameter iteration for the soft updates). :class:`FusedDDPGStep` does the same
maths with none of it:

- the replay batch is gathered straight from the SB3 :class:`ReplayBuffer`'s arrays with the
  same NumPy draws as ``ReplayBuffer.sample`` (so the same seed samples the same batches) and
  standardised once per call with frozen statistics;
- forward and backward passes are written out (``addmm``, ``native_layer_norm`` and their
  backward kernels, no autograd graph); the actor's gradient through the critic goes to the
  action only (the critic's weights are not differentiated there, and the 400 state columns
  of its second layer never enter that product);
- Adam is one fused kernel per network (``torch._fused_adam_``, on the optimisers' own state,
  so SB3's save/load of the optimisers is unchanged), falling back to ``optimizer.step()``
  where that kernel is missing;
- the soft target update is one ``torch._foreach_lerp_`` over cached parameter lists.

The order of the maths is SB3's: critic step first, then the actor's loss through the updated
critic, then both target updates. Two options of SB3's TD3 family, off by default (the paper's
DDPG): target policy smoothing (``target_noise``: Gaussian noise clipped at ``noise_clip``
added to the target actor's action, drawn from torch's generator as ``TD3.train`` draws it) and
gradient-norm clipping (``grad_clip``: each network's flat gradient scaled as
``clip_grad_norm_`` scales it, before Adam). Each step also returns its diagnostics row
(:func:`retinakit.agent.diagnostics.update_row`: losses, Q on the batch, the actor's actions,
the gradient norms before clipping), computed from what the step holds anyway.
``tests/test_agent_fast_update.py`` checks that one step gives the stock update's weights
within float tolerance, with the options off and on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

#: Update implementations of :class:`~retinakit.agent.policies.PaperDDPG`.
UPDATE_MODES = ("fused", "compiled", "autograd", "sb3")


class UnsupportedNetwork(ValueError):
    """The networks are not the paper's MLPs (the fused step then is not used)."""


@dataclass
class _Layer:
    """Linear, then optionally ReLU, LayerNorm, tanh (the order of the paper's blocks)."""

    weight: th.Tensor
    bias: th.Tensor
    relu: bool = False
    ln_weight: th.Tensor | None = None
    ln_bias: th.Tensor | None = None
    ln_eps: float = 1e-5
    tanh: bool = False

    @property
    def params(self) -> list[th.Tensor]:
        out = [self.weight, self.bias]
        if self.ln_weight is not None:
            out += [self.ln_weight, self.ln_bias]  # type: ignore[list-item]
        return out


def _parse(seq: nn.Sequential) -> list[_Layer]:
    """A Sequential of Linear [ReLU] [LayerNorm] [Tanh] blocks as :class:`_Layer` records."""
    layers: list[_Layer] = []
    for module in seq:
        if isinstance(module, nn.Linear):
            if module.bias is None:
                raise UnsupportedNetwork("a Linear layer without bias")
            layers.append(_Layer(module.weight, module.bias))
        elif not layers:
            raise UnsupportedNetwork(f"{type(module).__name__} before the first Linear")
        elif isinstance(module, nn.ReLU) and not layers[-1].relu and layers[-1].ln_weight is None:
            layers[-1].relu = True
        elif isinstance(module, nn.LayerNorm) and layers[-1].ln_weight is None:
            if not module.elementwise_affine or module.bias is None:
                raise UnsupportedNetwork("a LayerNorm without affine weight and bias")
            layers[-1].ln_weight, layers[-1].ln_bias = module.weight, module.bias
            layers[-1].ln_eps = float(module.eps)
        elif isinstance(module, nn.Tanh) and not layers[-1].tanh:
            layers[-1].tanh = True
        else:
            raise UnsupportedNetwork(f"unsupported layer {type(module).__name__}")
    if not layers:
        raise UnsupportedNetwork("no Linear layer")
    return layers


def _forward(layers: list[_Layer], x: th.Tensor, cache: list | None) -> th.Tensor:
    """The stack's output; ``cache`` collects what the backward pass needs."""
    for layer in layers:
        inp = x
        x = th.addmm(layer.bias, x, layer.weight.t())
        if layer.relu:
            x = th.relu(x)
        pre_norm, mean, rstd = x, None, None
        if layer.ln_weight is not None:
            x, mean, rstd = th.native_layer_norm(
                x, (x.shape[1],), layer.ln_weight, layer.ln_bias, layer.ln_eps
            )
        if layer.tanh:
            x = th.tanh(x)
        if cache is not None:
            cache.append((inp, pre_norm, mean, rstd, x))
    return x


def _backward_to_pre(layer: _Layer, saved: tuple, grad: th.Tensor, want_ln: bool):
    """Gradient at the Linear's output (through tanh, LayerNorm, ReLU) and the LN's grads."""
    _, pre_norm, mean, rstd, out = saved
    if layer.tanh:
        grad = th.ops.aten.tanh_backward(grad, out)
    ln_grads: tuple = ()
    if layer.ln_weight is not None:
        if want_ln:
            # The LN's own grads summed here, over the batch: the kernel's sums split the batch
            # among threads, so their bits would depend on the thread count (these do not).
            normed = (pre_norm - mean) * rstd
            ln_grads = ((grad * normed).sum(0), grad.sum(0))
        grad = th.ops.aten.native_layer_norm_backward(
            grad,
            pre_norm,
            (pre_norm.shape[1],),
            mean,
            rstd,
            layer.ln_weight,
            layer.ln_bias,
            [True, False, False],
        )[0]
    if layer.relu:
        grad = th.ops.aten.threshold_backward(grad, pre_norm, 0)
    return grad, ln_grads


def _backward(
    layers: list[_Layer],
    cache: list,
    grad: th.Tensor,
    input_cols: int | None,
    out: list[th.Tensor] | None,
) -> tuple[th.Tensor | None, list[th.Tensor]]:
    """The stack's parameter gradients (in ``params`` order; written into the views ``out``
    when given) and the gradient at the first ``input_cols`` columns of its input (None when
    ``input_cols`` is None)."""
    grads: list[th.Tensor] = list(out) if out is not None else []
    rev: list[list[th.Tensor]] = []
    slot = len(grads)
    grad_in = None
    for index in range(len(layers) - 1, -1, -1):
        layer, saved = layers[index], cache[index]
        grad, ln_grads = _backward_to_pre(layer, saved, grad, want_ln=True)
        if out is not None:
            slot -= len(layer.params)
            th.mm(grad.t(), saved[0], out=grads[slot])
            th.sum(grad, 0, out=grads[slot + 1])
            for k, g in enumerate(ln_grads):
                grads[slot + 2 + k].copy_(g)
        else:
            rev.append([grad.t().mm(saved[0]), grad.sum(0), *ln_grads])
        if index > 0:
            grad = grad.mm(layer.weight)
        elif input_cols is not None:
            grad_in = grad.mm(layer.weight[:, :input_cols])
    if out is None:
        grads = [g for layer_grads in reversed(rev) for g in layer_grads]
    return grad_in, grads


class _FlatParams:
    """Parameters re-seated as views of one contiguous buffer, with a gradient buffer of the
    same layout, so that Adam and the soft update are one kernel on one tensor each."""

    def __init__(self, params: list[th.Tensor]) -> None:
        self.params = params
        total = sum(p.numel() for p in params)
        first = params[0]
        self.flat = th.empty(total, dtype=first.dtype, device=first.device)
        self.grad = th.zeros_like(self.flat)
        self.grads = []
        offset = 0
        for p in params:
            n = p.numel()
            view = self.flat[offset : offset + n].view_as(p)
            view.copy_(p.data)
            p.data = view
            self.grads.append(self.grad[offset : offset + n].view_as(p))
            offset += n
        self._ptrs = [p.data_ptr() for p in params]

    def intact(self) -> bool:
        """Whether every parameter still lives in the buffer (``.to()`` etc. re-seat them)."""
        return [p.data_ptr() for p in self.params] == self._ptrs

    def views_of(self, buffer: th.Tensor) -> list[th.Tensor]:
        """``buffer`` (of the flat layout) cut into one view per parameter."""
        out, offset = [], 0
        for p in self.params:
            out.append(buffer[offset : offset + p.numel()].view_as(p))
            offset += p.numel()
        return out


class _Adam:
    """An SB3 optimiser's Adam step as one fused kernel over the flat buffer of its network.

    The optimiser keeps its own state (``exp_avg``, ``exp_avg_sq``, ``step`` per parameter, as
    saved and loaded by SB3); after its first step those tensors are re-seated as views of flat
    buffers too (one ``step`` tensor shared by all: they are always equal), and re-seated again
    whenever the state is replaced (``load_state_dict``).
    """

    def __init__(self, optimizer: th.optim.Optimizer, flat: _FlatParams) -> None:
        self.optimizer = optimizer
        self.flat = flat
        params = flat.params
        groups = optimizer.param_groups
        ordered = [p for group in groups for p in group["params"]]
        if len(groups) != 1 or [id(p) for p in ordered] != [id(p) for p in params]:
            raise UnsupportedNetwork("one parameter group holding the network's parameters")
        group = groups[0]
        if (
            not isinstance(optimizer, th.optim.Adam)
            or group.get("amsgrad")
            or group.get("maximize")
            or group.get("decoupled_weight_decay")
        ):
            raise UnsupportedNetwork("plain Adam expected")
        if not hasattr(th, "_fused_adam_"):
            raise UnsupportedNetwork("this torch has no fused Adam kernel")
        self._state: Any = None  # the state dict the flat buffers were made for (kept alive)
        self._flat_state: tuple | None = None

    def _flat_state_of(self):
        """(exp_avg, exp_avg_sq, step) flat tensors, or None before the optimiser's first step."""
        state = self.optimizer.state
        params = self.flat.params
        fs = self._flat_state
        if fs is not None and state is self._state and state[params[0]]["exp_avg"] is fs[3]:
            return fs
        if any(p not in state for p in params):
            return None
        exp_avg = th.empty_like(self.flat.flat)
        exp_avg_sq = th.empty_like(self.flat.flat)
        step = th.tensor(float(state[params[0]]["step"]), dtype=th.float32)
        for p, va, vs in zip(
            params, self.flat.views_of(exp_avg), self.flat.views_of(exp_avg_sq), strict=True
        ):
            if float(state[p]["step"]) != float(step):
                raise UnsupportedNetwork("parameters at different Adam steps")
            va.copy_(state[p]["exp_avg"])
            vs.copy_(state[p]["exp_avg_sq"])
            state[p]["exp_avg"], state[p]["exp_avg_sq"], state[p]["step"] = va, vs, step
        self._state = state
        self._flat_state = (exp_avg, exp_avg_sq, step, state[params[0]]["exp_avg"])
        return self._flat_state

    def step(self, grad: th.Tensor) -> None:
        """One Adam step from a flat gradient (of the flat parameters' layout)."""
        fs = self._flat_state_of()
        if fs is None:
            # The first step creates the optimiser's state: let the optimiser take it.
            for p, g in zip(self.flat.params, self.flat.views_of(grad), strict=True):
                p.grad = g
            self.optimizer.step()
            for p in self.flat.params:
                p.grad = None
            return
        exp_avg, exp_avg_sq, step, _ = fs
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        step.add_(1)
        th._fused_adam_(
            [self.flat.flat],
            [grad],
            [exp_avg],
            [exp_avg_sq],
            [],
            [step],
            lr=float(group["lr"]),
            beta1=float(beta1),
            beta2=float(beta2),
            weight_decay=float(group["weight_decay"]),
            eps=float(group["eps"]),
            amsgrad=False,
            maximize=False,
        )


class FusedDDPGStep:
    """DDPG gradient steps on a :class:`~retinakit.agent.policies.PaperPolicy`, hand-fused.

    Built from a model (its policy, optimisers and replay buffer); raises
    :class:`UnsupportedNetwork` for networks that are not the paper's plain MLPs (several
    critics, a shared or non-flat features extractor, other layers).
    """

    def __init__(self, model: Any) -> None:
        from stable_baselines3.common.torch_layers import FlattenExtractor

        from retinakit.agent.policies import LateActionQNetwork

        policy = model.policy
        self.policy = policy
        critic = policy.critic
        if critic.n_critics != 1 or critic.share_features_extractor:
            raise UnsupportedNetwork("one critic with its own features extractor expected")
        for net in (policy.actor, policy.actor_target, critic, policy.critic_target):
            if not isinstance(net.features_extractor, FlattenExtractor):
                raise UnsupportedNetwork("a flat (Box) state expected")
        if len(policy.observation_space.shape) != 1:
            raise UnsupportedNetwork("a 1-d state expected")
        q, q_target = critic.q_networks[0], policy.critic_target.q_networks[0]
        if not isinstance(q, LateActionQNetwork) or not isinstance(q_target, LateActionQNetwork):
            raise UnsupportedNetwork("the paper's late-action critic expected")
        if not self.supports(model.replay_buffer):
            raise UnsupportedNetwork("SB3's plain ReplayBuffer expected")
        self.actor = _parse(policy.actor.mu)
        self.actor_target = _parse(policy.actor_target.mu)
        self.q_state, self.q_joint = _parse(q.state_net), _parse(q.joint_net)
        self.qt_state, self.qt_joint = _parse(q_target.state_net), _parse(q_target.joint_net)
        if not self.actor[-1].tanh or self.q_joint[-1].weight.shape[0] != 1:
            raise UnsupportedNetwork("a tanh actor and a scalar critic expected")
        self.hidden_dim = self.q_state[-1].weight.shape[0]
        actor_params = [p for layer in self.actor for p in layer.params]
        critic_params = [p for layer in self.q_state + self.q_joint for p in layer.params]
        self.n_state_params = sum(len(layer.params) for layer in self.q_state)
        targets = (
            [p for layer in self.qt_state + self.qt_joint for p in layer.params],
            [p for layer in self.actor_target for p in layer.params],
        )
        self._check_same_order(policy, critic_params, actor_params, targets)
        self.critic_flat = _FlatParams(critic_params)
        self.actor_flat = _FlatParams(actor_params)
        self.critic_target_flat = _FlatParams(targets[0])
        self.actor_target_flat = _FlatParams(targets[1])
        self.actor_adam = _Adam(policy.actor.optimizer, self.actor_flat)
        self.critic_adam = _Adam(critic.optimizer, self.critic_flat)

    @staticmethod
    def _check_same_order(policy, critic_params, actor_params, targets) -> None:
        """The parsed layers must hold all the networks' parameters, targets like online."""
        pairs = (
            (policy.critic, critic_params),
            (policy.actor, actor_params),
            (policy.critic_target, targets[0]),
            (policy.actor_target, targets[1]),
        )
        for net, params in pairs:
            if [id(p) for p in net.parameters()] != [id(p) for p in params]:
                raise UnsupportedNetwork("unexpected parameters in the networks")
        for online, target in ((critic_params, targets[0]), (actor_params, targets[1])):
            if [p.shape for p in online] != [p.shape for p in target]:
                raise UnsupportedNetwork("target networks unlike their online networks")

    @staticmethod
    def supports(buffer: Any) -> bool:
        """Whether :meth:`sample` can read this replay buffer (SB3's plain ReplayBuffer)."""
        from stable_baselines3.common.buffers import ReplayBuffer

        return type(buffer) is ReplayBuffer and not buffer.optimize_memory_usage

    def intact(self) -> bool:
        """Whether the flat buffers still hold the networks' parameters."""
        return all(
            f.intact()
            for f in (
                self.critic_flat,
                self.actor_flat,
                self.critic_target_flat,
                self.actor_target_flat,
            )
        )

    # ---------------------------------------------------------------------------- sampling

    @staticmethod
    def sample(
        buffer: Any,
        batch_size: int,
        normalise_obs: Any = None,
        normalise_reward: Any = None,
    ) -> tuple[th.Tensor, ...]:
        """``ReplayBuffer.sample(batch_size, env)``'s batch (the same NumPy draws, the same
        values) as ``(obs, actions, next_obs, dones, rewards)`` tensors, without its deep
        copies; ``normalise_obs``/``normalise_reward`` are the VecNormalize's functions (or
        frozen statistics' ``normalise``), None for none."""
        upper = buffer.buffer_size if buffer.full else buffer.pos
        batch = np.random.randint(0, upper, size=batch_size)
        envs = np.random.randint(0, high=buffer.n_envs, size=(batch_size,))
        obs = buffer.observations[batch, envs, :]
        next_obs = buffer.next_observations[batch, envs, :]
        if normalise_obs is not None:
            obs, next_obs = normalise_obs(obs), normalise_obs(next_obs)
        dones = (buffer.dones[batch, envs] * (1 - buffer.timeouts[batch, envs])).reshape(-1, 1)
        rewards = buffer.rewards[batch, envs].reshape(-1, 1)
        if normalise_reward is not None:
            rewards = normalise_reward(rewards)
        device = buffer.device
        return tuple(
            th.as_tensor(np.ascontiguousarray(a), device=device)
            for a in (obs, buffer.actions[batch, envs, :], next_obs, dones, rewards)
        )

    @th.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """The actor's output (in [-1, 1]) for a batch of standardised states, as
        ``policy.predict`` computes it before unscaling."""
        x = th.as_tensor(np.asarray(obs, dtype=np.float32), device=self.actor[0].weight.device)
        return _forward(self.actor, x.reshape(x.shape[0], -1), None).cpu().numpy()

    # ---------------------------------------------------------------------------- the step

    def _critic(self, state_layers, joint_layers, obs, actions, cache_state, cache_joint):
        hidden = _forward(state_layers, obs, cache_state)
        return _forward(joint_layers, th.cat([hidden, actions], dim=1), cache_joint)

    def critic_grads(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        next_obs: th.Tensor,
        dones: th.Tensor,
        rewards: th.Tensor,
        gamma: float,
        out: list[th.Tensor] | None,
        target_noise: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """The critic's loss, its gradient (flat; written into ``out`` when given) and Q(s, a)
        of the batch. ``target_noise``: target policy smoothing's noise (already clipped),
        added to the target actor's action (then clamped to [-1, 1])."""
        # y = r + gamma * (1 - done) * Q'(s', mu'(s')), then the MSE of Q(s, a) against y.
        next_action = _forward(self.actor_target, next_obs, None)
        if target_noise is not None:
            next_action = (next_action + target_noise).clamp(-1, 1)
        next_q = self._critic(self.qt_state, self.qt_joint, next_obs, next_action, None, None)
        target_q = rewards + (1.0 - dones) * gamma * next_q
        cache_s: list = []
        cache_j: list = []
        q = self._critic(self.q_state, self.q_joint, obs, actions, cache_s, cache_j)
        diff = q - target_q
        critic_loss = diff.square().mean()
        n = self.n_state_params
        grad_hidden, joint = _backward(
            self.q_joint,
            cache_j,
            diff * (2.0 / diff.numel()),
            self.hidden_dim,
            None if out is None else out[n:],
        )
        _, state = _backward(
            self.q_state, cache_s, grad_hidden, None, None if out is None else out[:n]
        )
        if out is not None:
            return critic_loss, self.critic_flat.grad, q
        return critic_loss, th.cat([g.reshape(-1) for g in state + joint]), q

    def actor_grads(self, obs: th.Tensor, out: list[th.Tensor] | None):
        """The actor's loss -Q(s, mu(s)), its gradient (flat), through the current critic
        with only the action differentiated there, and the action mu(s)."""
        batch = obs.shape[0]
        cache_a: list = []
        action = _forward(self.actor, obs, cache_a)
        cache_j: list = []
        q_pi = self._critic(self.q_state, self.q_joint, obs, action, None, cache_j)
        actor_loss = -q_pi.mean()
        grad = th.full_like(q_pi, -1.0 / batch)
        for index in range(len(self.q_joint) - 1, -1, -1):
            layer = self.q_joint[index]
            grad, _ = _backward_to_pre(layer, cache_j[index], grad, want_ln=False)
            cols = layer.weight if index > 0 else layer.weight[:, self.hidden_dim :]
            grad = grad.mm(cols)
        _, grads = _backward(self.actor, cache_a, grad, None, out)
        if out is not None:
            return actor_loss, self.actor_flat.grad, action
        return actor_loss, th.cat([g.reshape(-1) for g in grads]), action

    def compile(self) -> None:
        """Run the two gradient computations through ``torch.compile`` (Adam and the soft
        updates stay eager: in-place updates of the optimiser's state do not compile)."""
        self._critic_compiled = th.compile(
            lambda *args: self.critic_grads(*args[:6], None, *args[6:]), dynamic=False,
            fullgraph=True,
        )
        self._actor_compiled = th.compile(
            lambda obs: self.actor_grads(obs, None), dynamic=False, fullgraph=True
        )

    def _run(self, compiled_name: str, eager, args: tuple, out: list[th.Tensor],
             extra: tuple = ()):
        """The compiled gradient function where there is one (falling back to the eager one,
        with a warning, if compiling fails), else the eager one writing into ``out``
        (``extra``: arguments after ``out``)."""
        compiled = getattr(self, compiled_name, None)
        if compiled is not None:
            try:
                return compiled(*args, *extra)
            except Exception as exc:  # no C++ compiler, an unsupported op, ...
                import warnings

                warnings.warn(
                    f"torch.compile failed ({type(exc).__name__}); using the eager fused step",
                    stacklevel=3,
                )
                self._critic_compiled = self._actor_compiled = None
        return eager(*args, out, *extra)

    @th.no_grad()
    def step(
        self,
        obs: th.Tensor,
        actions: th.Tensor,
        next_obs: th.Tensor,
        dones: th.Tensor,
        rewards: th.Tensor,
        gamma: float,
        tau: float,
        *,
        grad_clip: float | None = None,
        target_noise: float = 0.0,
        noise_clip: float = 0.5,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """One DDPG update on one batch; returns (critic loss, actor loss) as 0-d tensors and
        the step's diagnostics row (:func:`retinakit.agent.diagnostics.update_row`).
        ``grad_clip``: clip each network's gradient to this global norm; ``target_noise``
        (> 0): target policy smoothing with this std, clipped at +-``noise_clip``."""
        from retinakit.agent.diagnostics import clip_coefficient, update_row

        noise = None
        if target_noise > 0:
            # as TD3.train draws it: the same shape from torch's generator, the same numbers
            noise = th.empty_like(actions).normal_(0, target_noise).clamp(-noise_clip, noise_clip)
        # Critic first, as SB3 does; then the actor through the updated critic.
        critic_loss, grad, q = self._run(
            "_critic_compiled",
            self.critic_grads,
            (obs, actions, next_obs, dones, rewards, gamma),
            self.critic_flat.grads,
            () if noise is None else (noise,),
        )
        critic_norm = th.linalg.vector_norm(grad)
        if grad_clip is not None:
            grad.mul_(clip_coefficient(critic_norm, grad_clip))
        self.critic_adam.step(grad)
        actor_loss, grad, action = self._run(
            "_actor_compiled", self.actor_grads, (obs,), self.actor_flat.grads
        )
        actor_norm = th.linalg.vector_norm(grad)
        if grad_clip is not None:
            grad.mul_(clip_coefficient(actor_norm, grad_clip))
        self.actor_adam.step(grad)

        # Soft target updates: theta' <- (1 - tau) theta' + tau theta, one op per network.
        th._foreach_lerp_(
            [self.critic_target_flat.flat, self.actor_target_flat.flat],
            [self.critic_flat.flat, self.actor_flat.flat],
            tau,
        )
        return critic_loss, actor_loss, update_row(critic_loss, actor_loss, q, action,
                                                   critic_norm, actor_norm)
