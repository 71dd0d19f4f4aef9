"""The env's reward of one step: the raw terms its config names (rewards.py) and their weighted
total, sum_i sign_i w_i r_i, the per-step terms clipped to +-reward_clip and the terms paid once
(finish) added after the clip."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from taichi_insect.physics.kinematics import AMP_CMD, FREQ_CMD
from taichi_insect.rl.env import pushes, rewards


@dataclass(frozen=True)
class RewardSetup:
    """names (K,) in the registry's order; signs (K,) float64 and clipped (K,) bool tensors;
    paid_once: a host-side flag (some term is outside the clip; no device sync per step);
    clip: the per-step clip (None: off)."""

    names: tuple
    signs: torch.Tensor
    clipped: torch.Tensor
    paid_once: bool
    clip: float | None


def reward_setup(weights: dict, clip: float | None, device) -> RewardSetup:
    """The setup of a config's rewards {term: initial weight}."""
    names = rewards.term_names(weights)
    clipped = rewards.clipped_of(names)
    return RewardSetup(names, torch.tensor(rewards.signs_of(names), device=device, dtype=torch.float64),
                       torch.tensor(clipped, device=device), not all(clipped), clip)


def step_quantities(env, d, distance_before, distance, q_before, terminated, first_reach, held,
                    d_before=None):
    """What the terms read after a step (rewards.StepQuantities): d (N, 3) m the displacement to
    the target, the distances (N,) m before and after, q_before (N, 4) the attitude before,
    terminated (N,) the failures, first_reach and held (N,) bool, d_before (N, 3) m the
    displacement before the step (None: the terms that need it pay 0)."""
    near_m = None
    if env.camera is not None:
        _, near = env.camera.nearest()
        near_m = near.double() * env.config.sensors.depth_range_m
    wb = env.sim.wingbeat.double()
    cfg = env.config.reward_settings
    return rewards.StepQuantities(
        d=d, distance_before=distance_before, distance_after=distance,
        amp_deg=torch.rad2deg(wb[..., AMP_CMD]), freq_hz=wb[..., FREQ_CMD], stats=env.stats,
        speed=env.sim.velocity.double().norm(dim=-1), accel=env.accel,
        omega=env.sim.angular_velocity.double(), omega_dot=env.omega_dot, near_m=near_m,
        sensing_m=cfg.sensing_range_m, delta_m=cfg.goal_delta_m,
        delta_fine_m=env.goal_fine_delta, terminated=terminated, q_before=q_before,
        q_after=env.sim.quaternion.double(), first_reach=first_reach,
        top_speed_step_m=env.top_speed_step_m(), reach_radius_m=env.reach_radius,
        approach_floor_m=env.approach_floor, track_scale_m=env.track_scale,
        steps_left=(env.max_steps - env.steps).clamp(min=0).double(), held=held,
        attitude_error_rad=pushes.rotation_error_rad(env) if env.tracks_attitude else None,
        bound_ratio=pushes.bound_ratio(env) if env.tracks_attitude else None,
        d_before=d_before, period_s=env.period.double(),
        track_velocity_scale_m_s=cfg.track_velocity_tolerance_m_s)


def step_reward(setup: RewardSetup, weights: torch.Tensor, quantities, diverged: torch.Tensor):
    """(raw terms (N, K), zero for diverged insects; the total (N,)), float64."""
    terms = rewards.compute_terms(setup.names, quantities)
    terms = torch.where(diverged[:, None], torch.zeros_like(terms), torch.nan_to_num(terms))
    w = weights.double()
    total = rewards.weighted_reward(terms * setup.clipped, w, setup.signs)
    if setup.clip is not None:
        total = total.clamp(-setup.clip, setup.clip)
    if setup.paid_once:
        total = total + rewards.weighted_reward(terms * ~setup.clipped, w, setup.signs)
    return terms, total
