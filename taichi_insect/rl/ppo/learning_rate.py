"""The networks' Adam learning rate under PPOConfig.lr_schedule: one rule for every schedule.

constant: ppo.learning_rate throughout. anneal: linear from ppo.learning_rate at iteration 1 toward 0
(CleanRL's anneal_lr): (1 - (i - 1) / num_iterations) * ppo.learning_rate, set before iteration i's
rollout. adaptive_kl: after each update, divided by 1.5 (at least 1e-6) when that update's
approximate KL is over 2 desired_kl, multiplied by 1.5 (at most 1e-2) when under desired_kl / 2
(rsl_rl's schedule); the new rate is the next iteration's, and the one the log row and the
checkpoint record.
"""

from __future__ import annotations

import torch

from taichi_insect.rl.ppo.ppo_config import PPOConfig


def learning_rate(ppo: PPOConfig, iteration: int, num_iterations: int, lr: float,
                  approx_kl: torch.Tensor | None = None) -> float:
    """The learning rate from now on, given the current one `lr`: before iteration `iteration`'s
    rollout (approx_kl None) or after its update (approx_kl: that update's approximate KL, a 0-dim
    tensor, the same on every rank)."""
    if approx_kl is None:
        if ppo.lr_schedule == "anneal":
            return (1.0 - (iteration - 1.0) / num_iterations) * ppo.learning_rate
        return lr
    if ppo.lr_schedule == "adaptive_kl":
        if approx_kl > 2 * ppo.desired_kl:
            return max(1e-6, lr / 1.5)
        if approx_kl < 0.5 * ppo.desired_kl:
            return min(1e-2, lr * 1.5)
    return lr
