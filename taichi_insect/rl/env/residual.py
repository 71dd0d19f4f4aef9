"""Residual actions: the policy's action corrects a non-learned controller's instead of commanding
the wings alone (residual reinforcement learning: Johannink et al. 2019, ICRA; Silver et al. 2018,
arXiv 1812.06298).

With `action.residual` naming a controller (RESIDUAL_BASES), each step's wing command is that of
clip(b + s a, -1, 1): b (N, A) the controller's action for the current state, a (N, A) the policy's
in [-1, 1] and s = `action.residual_scale`. The neutral action (the env's `trim_action`, where a
fresh policy's mean starts and what replaces a non-finite action) is then 0: the controller alone.
The controller is named by an entry point (module:attribute), loaded when an env asks for it, as
gymnasium's registry loads envs: the controllers live in rl/baselines, above the env, and read
the env's state (`act()`); their per-episode state travels in the env's snapshot (state_dict).
"""

from __future__ import annotations

import dataclasses
import importlib

import torch

RESIDUAL_BASES = {"tracking": "taichi_insect.rl.baselines.tracking_controller:TrackingController",
                  "hold": "taichi_insect.rl.baselines.hold_controller:HoldController"}
"""{name: entry point} of the controllers `action.residual` may name."""
RESIDUAL_TERMS = {"tracking": ("extended", "steering"), "hold": ("steering",)}
"""{name: the action terms its controller flies} (rl/baselines: the measured effectiveness's)."""


def build(env):
    """The env's residual base controller (None without `action.residual`); sets the env's neutral
    action to 0. Call after the env's trim action and simulator exist."""
    name = env.config.action.residual
    if not name:
        return None
    module, attr = RESIDUAL_BASES[name].split(":")
    base = getattr(importlib.import_module(module), attr)(env)
    env.trim_action = torch.zeros_like(env.trim_action)
    return base


def combine(env, a: torch.Tensor) -> torch.Tensor:
    """(N, A): the actions the wings are commanded by, for the policy's (sanitised) actions a (N, A)."""
    if env.residual_base is None:
        return a
    b = env.residual_base.act().to(a.dtype)
    return (b + env.config.action.residual_scale * a).clamp(-1.0, 1.0)


def fingerprint(env) -> dict | None:
    """{"name": the controller, "gains": its settings (a dataclass's fields)} of the env's residual
    base, None without one: what a residual policy was trained to correct, recorded in its
    checkpoint (trainer settings) and checked when it is loaded (checkpoint.check_residual_base),
    since the controller's defaults live in code, not in the env's settings."""
    base = getattr(env, "residual_base", None)
    if base is None:
        return None
    gains = getattr(base, "gains", None)
    return {"name": env.config.action.residual,
            "gains": dataclasses.asdict(gains) if dataclasses.is_dataclass(gains) else {}}


def state_dict(env) -> dict | None:
    base = env.residual_base
    return None if base is None else base.state_dict()


def load_state_dict(env, state: dict | None):
    if env.residual_base is not None and state is not None:
        env.residual_base.load_state_dict(state)
