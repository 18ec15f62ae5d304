"""Tests of the DDPG policy (Tables III/IV), its noise schedule and the state normaliser."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import VectorizedActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn

from retinakit.agent import (
    LateActionQNetwork,
    MaskedVecNormalize,
    NoiseDecayCallback,
    NormaliserStats,
    PaperDDPG,
    PaperPolicy,
    ScaledNormalNoise,
    linear_noise_scale,
    make_state_env,
)
from retinakit.agent.noise import noise_copies
from retinakit.agent.normalise import stats_of
from retinakit.agent.states import normalise_mask

torch.set_num_threads(1)


def _venv(n_envs: int = 1, mask: np.ndarray | None = None) -> MaskedVecNormalize:
    return MaskedVecNormalize(
        DummyVecEnv([lambda: make_state_env("dynamics", "oracle")] * n_envs), mask
    )


def _model(venv, **kw) -> PaperDDPG:
    noise = ScaledNormalNoise(np.zeros(2), 0.2 * np.ones(2))
    args = dict(
        learning_rate=1e-4,
        buffer_size=2000,
        learning_starts=50,
        batch_size=32,
        tau=0.001,
        action_noise=noise,
        seed=0,
        device="cpu",
        policy_kwargs=dict(critic_learning_rate=1e-3, critic_weight_decay=0.01),
    )
    args.update(kw)
    return PaperDDPG(PaperPolicy, venv, **args)


@pytest.fixture(scope="module")
def model():
    venv = _venv()
    m = _model(venv)
    yield m
    venv.close()


def _layers(seq: nn.Sequential) -> list[tuple[str, tuple[int, ...]]]:
    out = []
    for layer in seq:
        if isinstance(layer, nn.Linear):
            out.append(("Linear", (layer.in_features, layer.out_features)))
        elif isinstance(layer, nn.LayerNorm):
            out.append(("LayerNorm", tuple(layer.normalized_shape)))
        else:
            out.append((type(layer).__name__, ()))
    return out


def test_actor_is_table_iii(model):
    for actor in (model.actor, model.actor_target):
        assert _layers(actor.mu) == [
            ("Linear", (4, 400)),
            ("ReLU", ()),
            ("LayerNorm", (400,)),
            ("Linear", (400, 300)),
            ("ReLU", ()),
            ("LayerNorm", (300,)),
            ("Linear", (300, 2)),
            ("Tanh", ()),
        ]


def test_critic_is_table_iv_with_the_action_at_layer_2(model):
    assert model.critic.n_critics == 1  # DDPG: one critic
    q = model.critic.q_networks[0]
    assert isinstance(q, LateActionQNetwork)
    assert _layers(q.state_net) == [("Linear", (4, 400)), ("ReLU", ()), ("LayerNorm", (400,))]
    assert _layers(q.joint_net) == [
        ("Linear", (400 + 2, 300)),
        ("ReLU", ()),
        ("LayerNorm", (300,)),
        ("Linear", (300, 1)),
    ]
    # The action enters at the second layer only: during q(obs, a), layer 1 receives the state
    # alone and gives the same output whatever the action.
    obs = torch.randn(3, 4)
    a1, a2 = torch.zeros(3, 2), torch.ones(3, 2)
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    hook = q.state_net.register_forward_hook(
        lambda _m, inputs, output: seen.append((inputs[0].clone(), output.clone())))
    try:
        with torch.no_grad():
            q1, q2 = q(obs, a1), q(obs, a2)
    finally:
        hook.remove()
    assert len(seen) == 2
    assert torch.equal(seen[0][0], obs) and torch.equal(seen[1][0], obs)
    assert torch.equal(seen[0][1], seen[1][1])
    assert not torch.allclose(q1, q2)
    # Table IV by hand from the weights: Fc400 ReLU LN on the state, then [h, a] Fc300 ReLU LN, Fc1.
    lin1, _, ln1 = q.state_net
    lin2, _, ln2, lin3 = q.joint_net
    with torch.no_grad():
        h = F.layer_norm(F.relu(obs @ lin1.weight.T + lin1.bias), (400,), ln1.weight, ln1.bias,
                         ln1.eps)
        z = F.layer_norm(F.relu(torch.cat([h, a2], dim=1) @ lin2.weight.T + lin2.bias), (300,),
                         ln2.weight, ln2.bias, ln2.eps)
        expected = z @ lin3.weight.T + lin3.bias
    torch.testing.assert_close(seen[1][1], h)
    torch.testing.assert_close(q2, expected)


def test_optimisers_keep_their_own_rates_and_decay(model):
    model.learn(120)  # past learning_starts: SB3 resets learning rates before every update
    actor_group = model.actor.optimizer.param_groups[0]
    critic_group = model.critic.optimizer.param_groups[0]
    assert actor_group["lr"] == pytest.approx(1e-4) and actor_group["weight_decay"] == 0
    assert critic_group["lr"] == pytest.approx(1e-3)
    assert critic_group["weight_decay"] == pytest.approx(0.01)
    assert model.tau == 0.001 and model.gamma == 0.99


def test_save_load_gives_identical_actions_and_parameters(model, tmp_path):
    buffer = io.BytesIO()
    model.save(buffer)
    obs = np.random.default_rng(1).normal(size=(16, 4)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    for cls in (PaperDDPG, DDPG):  # DDPG.load works too: the policy class travels in the zip
        buffer.seek(0)
        loaded = cls.load(buffer, device="cpu")
        assert isinstance(loaded.policy, PaperPolicy)
        np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    loaded = PaperDDPG.load(io.BytesIO(buffer.getvalue()), device="cpu")
    assert loaded.policy.critic_weight_decay == 0.01
    assert loaded.critic.optimizer.param_groups[0]["weight_decay"] == pytest.approx(0.01)
    assert loaded.critic.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    assert loaded.warmup == "noise"
    for a, b in zip(
        model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)


def test_subnormal_floats_are_flushed_for_fast_updates(model):
    # The critic's weight decay makes subnormal weights; left alone they slow updates ~100x.
    subnormal = torch.tensor([1e-40], dtype=torch.float32)
    assert (subnormal * 1.0).item() == 0.0


def test_linear_noise_scale():
    assert linear_noise_scale(0, 1000) == pytest.approx(1.0)
    assert linear_noise_scale(375, 1000) == pytest.approx(1.0 - 0.98 * 0.5)
    assert linear_noise_scale(750, 1000) == pytest.approx(0.02)
    assert linear_noise_scale(1000, 1000) == pytest.approx(0.02)


class _ScaleRecorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.seen: dict[int, list[float]] = {}

    def _on_step(self) -> bool:
        self.seen[self.num_timesteps] = [n.scale for n in noise_copies(self.model.action_noise)]
        return True


def test_noise_decay_reaches_every_copy_with_two_envs():
    venv = _venv(n_envs=2)
    try:
        m = _model(venv, learning_starts=400, buffer_size=1000)  # no updates: fast
        total = 400
        recorder = _ScaleRecorder()
        m.learn(total, callback=CallbackList([NoiseDecayCallback(total), recorder]))
        assert isinstance(m.action_noise, VectorizedActionNoise)
        assert len(m.action_noise.noises) == 2
        assert recorder.seen[150] == pytest.approx([1.0 - 0.98 * 150 / 300] * 2)
        assert recorder.seen[300] == pytest.approx([0.02, 0.02])  # 3/4 of the steps
        assert recorder.seen[400] == pytest.approx([0.02, 0.02])
        steps = sorted(recorder.seen)
        assert steps[0] == 2 and steps[-1] == 400 and len(steps) == 200
    finally:
        venv.close()


def test_warmup_actions_come_from_the_noise_function():
    venv = _venv()
    try:
        m = _model(venv, learning_starts=300, buffer_size=1000)
        m.learn(300)
        actions = m.replay_buffer.actions[:300, 0]
        # N(0, 0.2) at scale 1.0 (no decay callback): std 0.2; uniform on [-1, 1] would be 0.58.
        assert actions.std() == pytest.approx(0.2, abs=0.03)
        assert np.abs(actions).max() < 1.0
    finally:
        venv.close()


def test_masked_normaliser_standardises_only_the_masked_dimensions():
    mask = normalise_mask("features", 6)
    np.testing.assert_array_equal(mask, [False, False, False, False, True, True])
    np.testing.assert_array_equal(normalise_mask("dynamics", 4), [True] * 4)
    stats = NormaliserStats(
        mean=np.array([1.0, 2.0, 3.0]),
        var=np.array([4.0, 4.0, 0.25]),
        count=10.0,
        mask=np.array([False, True, True]),
        clip=5.0,
        epsilon=0.0,
    )
    out = stats.normalise(np.array([[5.0, 6.0, 3.5], [1.0, -100.0, 3.0]]))
    np.testing.assert_allclose(out, [[5.0, 2.0, 1.0], [1.0, -5.0, 0.0]])
    np.testing.assert_allclose(stats.unnormalise(np.array([[5.0, 2.0, 1.0]])), [[5.0, 6.0, 3.5]])
    again = NormaliserStats.from_arrays(stats.to_arrays())
    np.testing.assert_array_equal(again.mean, stats.mean)
    np.testing.assert_array_equal(again.mask, stats.mask)
    assert again.count == 10.0 and again.clip == 5.0


def test_vec_normaliser_tracks_the_running_statistics():
    venv = _venv(mask=np.array([True, True, False, False]))
    try:
        raw = [venv.reset()]
        obs_seen = [venv.get_original_obs()]
        for _ in range(20):
            obs, _, _, _ = venv.step(np.zeros((1, 2), np.float32))
            raw.append(obs)
            obs_seen.append(venv.get_original_obs())
        stats = stats_of(venv)
        original = np.concatenate(obs_seen)
        assert stats.count == pytest.approx(21, abs=1e-3)
        np.testing.assert_allclose(stats.mean, original.mean(axis=0), rtol=1e-4, atol=1e-6)
        # unmasked (x, y) pass through unchanged; masked (u, v) are standardised
        np.testing.assert_array_equal(raw[-1][:, 2:], original[-1:, 2:])
        np.testing.assert_allclose(raw[-1][:, :2], stats.normalise(original[-1:])[:, :2], rtol=1e-5)
    finally:
        venv.close()
