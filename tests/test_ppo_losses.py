"""The PPO losses (rl/ppo/losses.py) against a float64 reference written out element by element on
a tiny batch, and the learning rate (rl/ppo/learning_rate.py) under each schedule."""

import math

import pytest
import torch

from taichi_insect.rl.ppo import losses
from taichi_insect.rl.ppo.learning_rate import learning_rate
from taichi_insect.rl.ppo.ppo_config import PPOConfig

ADV = [1.5, -0.5, 2.0, -1.0]
LOGRATIO = [0.3, -0.4, 0.05, 0.25]
NEW_V, RET, OLD_V = [1.0, 2.0, -1.0, 0.5], [1.5, 1.0, 0.0, 0.5], [0.7, 2.5, -0.2, 0.1]
EPS = 0.2


def t(x):
    return torch.tensor(x, dtype=torch.float64)


def test_clipped_surrogate_against_the_elementwise_reference():
    ref = 0.0
    for a, lr in zip(ADV, LOGRATIO):
        r = math.exp(lr)
        ref += max(-a * r, -a * min(max(r, 1 - EPS), 1 + EPS)) / len(ADV)
    got = losses.policy_loss(t(ADV), t(LOGRATIO).exp(), EPS)
    assert float(got) == pytest.approx(ref, rel=1e-12)


def test_value_loss_plain_and_clipped():
    plain = sum(0.5 * (v - r) ** 2 for v, r in zip(NEW_V, RET)) / 4
    clipped = sum(0.5 * max((v - r) ** 2, (o + min(max(v - o, -EPS), EPS) - r) ** 2)
                  for v, r, o in zip(NEW_V, RET, OLD_V)) / 4
    assert float(losses.value_loss(t(NEW_V), t(RET), t(OLD_V), None)) == pytest.approx(plain, rel=1e-12)
    assert float(losses.value_loss(t(NEW_V), t(RET), t(OLD_V), EPS)) == pytest.approx(clipped, rel=1e-12)
    assert clipped > plain  # the clip binds on this batch


def test_kl_estimates_clip_fraction_advantages_and_total():
    old, new = losses.approx_kl(t(LOGRATIO), t(LOGRATIO).exp())
    assert float(old) == pytest.approx(-sum(LOGRATIO) / 4, rel=1e-12)
    assert float(new) == pytest.approx(sum(math.exp(x) - 1 - x for x in LOGRATIO) / 4, rel=1e-12)
    assert losses.clip_fraction(t(LOGRATIO).exp(), EPS) == 0.75  # all but exp(0.05) outside [0.8, 1.2]
    a = t(ADV)
    n = losses.normalised_advantages(a, a.mean(), a.std())
    assert float(n.mean()) == pytest.approx(0.0, abs=1e-12) and float(n.std()) == pytest.approx(1.0, rel=1e-6)
    total = losses.total_loss(t(0.5), t(2.0), t(1.25), 0.01, 0.5)
    assert float(total) == pytest.approx(0.5 - 0.01 * 1.25 + 0.5 * 2.0, rel=1e-12)
    assert losses.explained_variance(t(4.0), t(1.0)) == 0.75
    assert math.isnan(losses.explained_variance(t(0.0), t(1.0)))


def test_learning_rate_per_schedule():
    constant, anneal = PPOConfig(lr_schedule="constant"), PPOConfig(lr_schedule="anneal", learning_rate=1e-3)
    adaptive = PPOConfig(lr_schedule="adaptive_kl", desired_kl=0.01)
    kl = torch.tensor
    assert learning_rate(constant, 3, 10, 2e-4) == 2e-4  # kept (a resumed optimizer's)
    assert learning_rate(constant, 3, 10, 2e-4, kl(1.0)) == 2e-4
    assert learning_rate(anneal, 1, 4, 123.0) == 1e-3
    assert learning_rate(anneal, 3, 4, 123.0) == pytest.approx(0.5e-3)
    assert learning_rate(anneal, 3, 4, 7e-4, kl(1.0)) == 7e-4  # not moved after the update
    assert learning_rate(adaptive, 5, 10, 3e-4) == 3e-4  # not moved before the rollout
    assert learning_rate(adaptive, 5, 10, 3e-4, kl(0.03)) == pytest.approx(2e-4)
    assert learning_rate(adaptive, 5, 10, 3e-4, kl(0.001)) == pytest.approx(4.5e-4)
    assert learning_rate(adaptive, 5, 10, 3e-4, kl(0.01)) == 3e-4
    assert learning_rate(adaptive, 5, 10, 1e-6, kl(1.0)) == 1e-6  # the bounds
    assert learning_rate(adaptive, 5, 10, 9e-3, kl(0.0)) == 1e-2
