"""The PPO losses and their diagnostics, as pure functions of tensors (no module, no optimizer).

Shapes: (M,) over a minibatch of M samples. ratio = pi_new(a|s) / pi_old(a|s) = exp(logratio),
logratio = log pi_new(a|s) - log pi_old(a|s). The objective minimised per minibatch is
policy_loss - ent_coef * entropy + vf_coef * value_loss (total_loss), as in CleanRL's
ppo_continuous_action.py (Schulman et al. 2017, Eqs 7 and 9).
"""

from __future__ import annotations

import torch


def normalised_advantages(advantages: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """(A - mean) / (std + 1e-8): the minibatch's advantages at zero mean and unit SD (mean, std of
    the global minibatch: distributed.mean_std)."""
    return (advantages - mean) / (std + 1e-8)


def policy_loss(advantages: torch.Tensor, ratio: torch.Tensor, clip_coef: float) -> torch.Tensor:
    """The clipped surrogate, negated: mean of max(-A ratio, -A clip(ratio, 1 - eps, 1 + eps))."""
    return torch.max(-advantages * ratio,
                     -advantages * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)).mean()


def value_loss(new_values: torch.Tensor, returns: torch.Tensor, old_values: torch.Tensor,
               clip_coef: float | None) -> torch.Tensor:
    """0.5 mean (V - R)^2; with clip_coef, the larger of that and the error of the rollout's value
    moved by at most clip_coef toward V (CleanRL's clip_vloss); None: plain squared error."""
    if clip_coef is None:
        return 0.5 * ((new_values - returns) ** 2).mean()
    unclipped = (new_values - returns) ** 2
    clipped = old_values + torch.clamp(new_values - old_values, -clip_coef, clip_coef)
    return 0.5 * torch.max(unclipped, (clipped - returns) ** 2).mean()


def total_loss(pg_loss: torch.Tensor, v_loss: torch.Tensor, entropy: torch.Tensor, ent_coef: float,
               vf_coef: float) -> torch.Tensor:
    """policy_loss - ent_coef * mean entropy + vf_coef * value_loss (entropy: the mean, a scalar)."""
    return pg_loss - ent_coef * entropy + v_loss * vf_coef


def approx_kl(logratio: torch.Tensor, ratio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(old estimate mean(-logratio), the unbiased one mean((ratio - 1) - logratio)) of
    KL(pi_old || pi_new) (J. Schulman, "Approximating KL divergence", 2020)."""
    return (-logratio).mean(), ((ratio - 1) - logratio).mean()


def clip_fraction(ratio: torch.Tensor, clip_coef: float) -> float:
    """The fraction of samples whose ratio lies outside [1 - eps, 1 + eps]."""
    return ((ratio - 1.0).abs() > clip_coef).float().mean().item()


def explained_variance(var_returns: torch.Tensor, var_residual: torch.Tensor) -> float:
    """1 - Var(R - V) / Var(R) of the rollout's values V against the returns R (0-dim tensors of
    Var(R) and Var(R - V)); NaN when Var(R) = 0."""
    return float("nan") if var_returns == 0 else float(1 - var_residual / var_returns)
