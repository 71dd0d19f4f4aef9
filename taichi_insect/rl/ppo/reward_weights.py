"""Learnable reward weights of Eq 12, over whatever terms the env config names (rewards.py):
r = sum_i sign_i w_i r_i (the paper's five: w_g r_g - w_k r_k - w_d r_d - w_b r_b - w_c r_c).

Parametrisation. w_i = w0_i * softplus(h_i) / ln 2 with h_i a free parameter initialised to
0, so w starts at the configured w0 and stays positive. This is the paper's w = softplus(w_hat)
up to a constant per-term scale w0_i / ln 2; the scale makes one Adam step move every weight by
about the same fraction, although the raw terms differ by six orders of magnitude (r_b is in
rad^2/s^4). A term with w0_i = 0 stays off.

Objective (the paper only says "jointly optimized ... by maximizing the RL objective"). Once
per iteration, after the rollout, one Adam step ASCENDS

    J(w) = mean over the rollout's (T, N) steps of r_t(w)  -  weights_reg * sum_i (w_i / w0_i - 1)^2

i.e. the average per-step reward the current policy collected, as a function of the weights,
with the raw terms of the rollout held fixed (no gradient flows into the policy, and the
policy's PPO loss does not flow into the weights). Since r is linear in w,
dJ/dw_g = mean r_g > 0 and dJ/dw_i = -mean r_i <= 0 for the penalties: maximising return
alone would inflate w_g and drive every penalty weight to 0 without bound. The L2 pull toward
w0 bounds this: the stationary point is

    w_g / w0_g = 1 + w0_g * mean(r_g) / (2 weights_reg)
    w_i / w0_i = max(0, 1 - w0_i * mean(r_i) / (2 weights_reg))   (approached, softplus > 0)

so the goal weight grows by at most 1 / (2 weights_reg) of its value (r_g <= 1) and a penalty
shrinks in proportion to the mean weighted penalty the policy still pays: penalties the policy
already avoids keep their weight, large ones relax. It is a bounded, slowly drifting reward
shaping, logged every iteration (weights/w_*). The PPO update of an iteration uses the weights
its rollout was collected with (rewards recomputed from the stored raw terms); the new weights
act from the next rollout. Eval success never depends on the weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from taichi_insect.rl.env.config_checks import check_field_types, checked_replace
from taichi_insect.rl.env.rewards import weighted_reward


@dataclass(frozen=True)
class WeightLearning:
    """How the trainer learns the reward weights."""

    learn: bool = True
    """Learn the weights (the objective above); off: the config's weights stay fixed."""
    lr: float = 1e-3
    """Adam learning rate of the weight parameters (one step per iteration)."""
    reg: float = 1.0
    """L2 coefficient pulling each weight toward its initial value (in units of that value)."""

    def __post_init__(self):
        check_field_types(self, "reward-weight setting", {"lr": (0.0, None), "reg": (0.0, None)})

    def replace(self, **overrides) -> WeightLearning:
        return checked_replace(self, "reward-weight setting", overrides)


class RewardWeights(nn.Module):
    """Weights (K,) from parameters `h` (K,) for the named terms; `rewards(terms)` for raw
    terms (..., K)."""

    def __init__(self, initial, names, signs, learn: bool = True, reg: float = 1.0):
        super().__init__()
        self.register_buffer("w0", torch.as_tensor(initial, dtype=torch.float32).clone())
        self.register_buffer("signs", torch.as_tensor(signs, dtype=torch.float32).clone())
        if not len(names) == len(self.w0) == len(self.signs):
            raise ValueError(f"{len(names)} reward names for {len(self.w0)} weights and "
                             f"{len(self.signs)} signs")
        self.names = tuple(names)
        self.h = nn.Parameter(torch.zeros(len(self.w0)), requires_grad=bool(learn))
        self.learn, self.reg = bool(learn), float(reg)

    def weights(self) -> torch.Tensor:
        return self.w0 * nn.functional.softplus(self.h) / math.log(2.0)

    def rewards(self, terms: torch.Tensor) -> torch.Tensor:
        """Eq 12 for raw terms (..., K): (...)."""
        return weighted_reward(terms, self.weights(), self.signs)

    def objective(self, terms: torch.Tensor) -> torch.Tensor:
        """J(w) of the module docstring for a rollout's raw terms (T, N, K)."""
        w = self.weights()
        on = self.w0 > 0
        rel = torch.where(on, w / torch.where(on, self.w0, torch.ones_like(self.w0)) - 1.0,
                          torch.zeros_like(w))
        return self.rewards(terms).mean() - self.reg * (rel * rel).sum()

    def as_dict(self) -> dict:
        return {f"weights/{n}": float(v) for n, v in zip(self.names, self.weights().detach())}
