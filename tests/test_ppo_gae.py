"""PPO pieces: GAE against a plain loop, reward weights, normaliser, warm start."""

import random

import numpy as np
import pytest
import torch

from taichi_insect.rl.ppo.gae import gae, next_values
from taichi_insect.rl.ppo.networks import ActorCritic, RunningNorm, warm_start
from taichi_insect.rl.ppo.reward_weights import RewardWeights


def reference_gae(rewards, values, last_value, final_values, terminated, truncated, gamma, lam):
    T, N = len(rewards), len(rewards[0])
    adv = [[0.0] * N for _ in range(T)]
    for i in range(N):
        running = 0.0
        for t in reversed(range(T)):
            if terminated[t][i]:
                nxt = 0.0
            elif truncated[t][i]:
                nxt = final_values[t][i]
            elif t == T - 1:
                nxt = last_value[i]
            else:
                nxt = values[t + 1][i]
            delta = rewards[t][i] + gamma * nxt - values[t][i]
            done = terminated[t][i] or truncated[t][i]
            running = delta + gamma * lam * (0.0 if done else running)
            adv[t][i] = running
    return adv


def test_gae_matches_python_loop_with_mixed_terminations_and_truncations():
    rng = random.Random(3)
    T, N, gamma, lam = 9, 6, 0.97, 0.9
    r = [[rng.uniform(-1, 1) for _ in range(N)] for _ in range(T)]
    v = [[rng.uniform(-2, 2) for _ in range(N)] for _ in range(T)]
    fv = [[rng.uniform(-2, 2) for _ in range(N)] for _ in range(T)]
    last = [rng.uniform(-2, 2) for _ in range(N)]
    flags = [[rng.choice("....TX") for _ in range(N)] for _ in range(T)]  # T: terminated, X: truncated
    term = [[f == "T" for f in row] for row in flags]
    trunc = [[f == "X" for f in row] for row in flags]
    assert any(map(any, term)) and any(map(any, trunc))
    t64 = lambda x: torch.tensor(x, dtype=torch.float64)  # noqa: E731
    te, tr = torch.tensor(term), torch.tensor(trunc)
    nv = next_values(t64(v), t64(last), t64(fv), te, tr)
    adv, ret = gae(t64(r), t64(v), nv, te | tr, gamma, lam)
    ref = reference_gae(r, v, last, fv, term, trunc, gamma, lam)
    np.testing.assert_allclose(adv.numpy(), np.array(ref), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ret.numpy(), np.array(ref) + np.array(v), rtol=1e-12)


def test_time_limit_is_not_a_death():
    """A truncated step bootstraps from V(final_obs); a terminated one from 0."""
    v, last, fv = torch.zeros(1, 1), torch.zeros(1), torch.full((1, 1), 5.0)
    r = torch.ones(1, 1)
    no = torch.zeros(1, 1, dtype=torch.bool)
    yes = ~no
    a_trunc, _ = gae(r, v, next_values(v, last, fv, no, yes), yes, 0.9, 0.95)
    a_term, _ = gae(r, v, next_values(v, last, fv, yes, no), yes, 0.9, 0.95)
    assert a_trunc.item() == pytest.approx(1 + 0.9 * 5.0) and a_term.item() == pytest.approx(1.0)


def test_reward_weights_start_at_config_and_reach_the_documented_fixed_point():
    w0 = torch.tensor([1.0, 0.02, 0.01, 1e-6, 0.0])
    rw = RewardWeights(w0, ("goal", "kinematic", "dynamics", "balance", "collision"), (1, -1, -1, -1, -1),
                       learn=True, reg=1.0)
    torch.testing.assert_close(rw.weights(), w0)
    terms = torch.tensor([0.5, 10.0, 20.0, 4e5, 3.0]).expand(4, 8, 5)
    opt = torch.optim.Adam([rw.h], lr=0.02)
    for _ in range(3000):
        opt.zero_grad()
        (-rw.objective(terms)).backward()
        opt.step()
    rel = (rw.weights() / torch.where(w0 > 0, w0, torch.ones(5))).detach()
    # w_g/w0_g = 1 + w0_g r_g / 2; w_i/w0_i = 1 - w0_i r_i / 2 (i = k, d, b); w_c stays 0 (w0 = 0)
    expect = torch.tensor([1 + 0.5 / 2, 1 - 0.2 / 2, 1 - 0.2 / 2, 1 - 0.4 / 2])
    torch.testing.assert_close(rel[:4], expect, atol=2e-3, rtol=0)
    assert rw.weights()[4] == 0.0
    r = rw.rewards(terms[0, 0]).detach()
    signed = rw.weights().detach() * torch.tensor([1, -1, -1, -1, -1.0])
    assert r.item() == pytest.approx(float((signed * terms[0, 0]).sum()))


def test_running_norm_equals_batch_statistics():
    x = torch.randn(500, 3, dtype=torch.float64) * torch.tensor([1.0, 5.0, 0.1]) + 2.0
    norm = RunningNorm(3, clip=100.0)
    for chunk in x.split(37):
        norm.update(chunk)
    torch.testing.assert_close(norm.mean, x.mean(0), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(norm.var, x.var(0, unbiased=False), rtol=1e-4, atol=1e-5)


def test_warm_start_into_a_vision_policy_acts_as_before():
    torch.manual_seed(0)
    src = ActorCritic(19, 4, (32, 32))
    dst = ActorCritic(19, 4, (32, 32), image_size=16, encoder_dim=8)
    warm_start(dst, src.state_dict())
    obs = {"state": torch.randn(5, 19), "depth": torch.rand(5, 1, 16, 16)}
    torch.testing.assert_close(dst.action_mean(obs), src.action_mean(obs))
    torch.testing.assert_close(dst.get_value(obs), src.get_value(obs))
    assert sum(p.numel() for p in dst.actor.encoder.parameters()) > 0


def test_widened_state_keeps_the_warm_started_policy_acting_as_before():
    """Values appended to the state (observe_time) between the old state and the depth
    features: zero weights and a unit normaliser for them, the rest copied."""
    torch.manual_seed(1)
    src = ActorCritic(21, 6, (32, 32), image_size=16, encoder_dim=8)
    norm = RunningNorm(21)
    norm.update(torch.randn(50, 21) * 3 + 1)
    dst, dst_norm = ActorCritic(22, 6, (32, 32), image_size=16, encoder_dim=8), RunningNorm(22)
    assert warm_start(dst, src.state_dict(), state_dims=(21, 22)) == []
    dst_norm.load_widened(norm.state_dict())
    raw = torch.randn(5, 21) * 3
    depth = torch.rand(5, 1, 16, 16)
    wide = torch.cat([raw, torch.rand(5, 1)], -1)  # any value of the new input
    before = {"state": norm(raw), "depth": depth}
    after = {"state": dst_norm(wide), "depth": depth}
    torch.testing.assert_close(dst.action_mean(after), src.action_mean(before))
    torch.testing.assert_close(dst.get_value(after), src.get_value(before))
    assert float(dst_norm(wide)[0, -1]) == pytest.approx(float(wide[0, -1]), rel=1e-6)
    with pytest.raises(ValueError, match="widen"):
        warm_start(dst, src.state_dict(), state_dims=(21, 20))
    with pytest.raises(ValueError, match="widen"):
        RunningNorm(20).load_widened(norm.state_dict())


def test_channels_last_block_keeps_values_and_restores_the_standard_layout():
    """convs_channels_last: inside, the conv weights are channels-last and give the gradients of
    the standard layout up to float32 rounding; outside, the same Parameter objects are back in
    the standard layout, so the forward pass of the rollout and eval is the one of before, bit
    for bit."""
    from taichi_insect.rl.ppo.networks import convs_channels_last

    torch.manual_seed(3)
    model = ActorCritic(7, 4, (32, 32), image_size=16, encoder_dim=8)
    obs = {"state": torch.randn(256, 7), "depth": torch.rand(256, 1, 16, 16)}
    params = [id(p) for p in model.parameters()]
    before = model.action_mean(obs).detach().clone()

    def grads():
        model.zero_grad()
        (model.action_mean(obs).square().sum() + model.get_value(obs).square().sum()).backward()
        return [p.grad.detach().clone() for p in model.parameters() if p.grad is not None]

    standard = grads()
    convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    with convs_channels_last(model):
        assert all(m.weight.is_contiguous(memory_format=torch.channels_last) for m in convs)
        assert not convs[1].weight.is_contiguous()  # (the first's one input channel fits both)
        inside = grads()
    for g_std, g_cl in zip(standard, inside):
        scale = g_std.abs().max().clamp(min=1e-12)
        assert torch.allclose(g_cl, g_std, rtol=0.0, atol=1e-4 * float(scale))
    assert [id(p) for p in model.parameters()] == params
    assert all(m.weight.is_contiguous() for m in convs)
    assert all(p.grad is None or p.grad.is_contiguous() for p in model.parameters())
    assert torch.equal(model.action_mean(obs), before)
