"""Warm starts: a run that begins from another run's policy (a curriculum stage after the first).

The networks and the observation normaliser are copied where they fit (networks.warm_start:
a depth encoder or state values added since start at zero, so the policy first acts as
before); the optimiser, reward weights and counters start fresh.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import torch

from taichi_insect.rl.env.config_checks import check_field_types, checked_replace
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.networks import NetworkConfig, encoder_strides
from taichi_insect.rl.ppo.networks import warm_start as copy_matching


@dataclass(frozen=True)
class WarmStart:
    """Where a run starts from, and what it resets there."""

    init_from: str | None = None
    """Checkpoint file or run directory to start from (None: a fresh policy)."""
    log_std: float | None = None
    """Reset the actor's log SD to this value (None: keep the checkpoint's), to explore again
    at a new level of the curriculum."""
    critic_warmup_iterations: int = 0
    """The first this many iterations update only the critic: the actor keeps its parameters
    while the value function catches up. For warm starts whose returns change meaning (a new
    reward term, `observe_time`): the warm-started critic's values are then wrong, and the
    advantages it gives are noise. Measured (policies README): a Morpho `avoid` policy
    warm-started with `observe_time` and no warm-up lost two thirds of its speed within 15
    iterations (explained variance 0.02 at the first, clip fraction 0.64)."""

    def __post_init__(self):
        check_field_types(self, "warm-start setting", {"log_std": (-20.0, 5.0),
                                                       "critic_warmup_iterations": (0, None)})

    def replace(self, **overrides) -> WarmStart:
        return checked_replace(self, "warm-start setting", overrides)


def check_encoder(data: dict, model, source) -> None:
    """Refuse a warm start whose source has a depth encoder of other conv strides than the model's:
    its conv weights have the same shapes and would copy, but compute other features."""
    if not any(k.startswith("actor.encoder.") for k in data["model"]):
        return
    theirs, ours = NetworkConfig.from_saved(data.get("network", {})).conv_strides, encoder_strides(model)
    if ours is not None and theirs != ours:
        raise ValueError(f"warm start from {source}: its depth encoder has conv strides {list(theirs)} and "
                         f"this run's {list(ours)}; set network.conv_strides={list(theirs)} "
                         "(--set network.conv_strides=[...]) to start from it")


def apply(policy, spec: WarmStart) -> str:
    """Copy spec.init_from's networks and normaliser into `policy` (policy.Policy); returns the
    resolved checkpoint path."""
    data = ckpt.load(spec.init_from)
    check_encoder(data, policy.model, spec.init_from)
    old_dim, dim = int(data["normalizer"]["mean"].shape[0]), int(policy.norm.mean.shape[0])
    fresh = copy_matching(policy.model, data["model"], state_dims=(old_dim, dim) if old_dim < dim else None)
    if spec.log_std is not None:
        with torch.no_grad():
            policy.model.actor_logstd.fill_(float(spec.log_std))
    if old_dim <= dim:  # values appended to the state (observe_phase, observe_time) or none
        policy.norm.load_widened(data["normalizer"])
    source = str(ckpt.resolve(spec.init_from))
    print(f"warm start from {source}; fresh: {fresh or 'none'}", file=sys.stderr)
    return source
