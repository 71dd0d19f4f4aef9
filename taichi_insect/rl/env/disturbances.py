"""The disturbed world's share of an env step: the wind (world.py), the push (pushes.py), the
muscle-response delay (action_delay.py) and the sensor noise (sensor_noise.py).

`build` sets them up once (the wind field, the push setup and buffers, whether the attitude error
is tracked); each step runs `before_physics` (the air at every insect, the push's torque),
`after_physics` (the recovery's bookkeeping) and `record` (the push records into info, before the
autoreset). With still air and no pushes every call returns at once.
"""

from __future__ import annotations

import torch

from taichi_insect.rl.env import action_delay, observations, pushes, sensor_noise, world


def build(env):
    """The env's wind field, push setup and push buffers; env.tracks_attitude: the attitude error
    is needed (pushes, the attitude reward or the attitude_error observation)."""
    cfg = env.config
    wings = torch.tensor([s.wing_pairs[0].length_m for s in env.sim.species], dtype=torch.float64)
    env.wind = world.build_field(cfg, env.scene, env.num_envs, wings[env.sim.species_id.cpu().long()])
    env.pushes = pushes.PushSetup(env)
    pushes.allocate(env)
    env.tracks_attitude = env.pushes.on or cfg.rewards.get("attitude", 0) > 0 \
        or "attitude_error" in env.observation_terms
    action_delay.allocate(env)
    names = [n for n in env.observation_terms if not observations.TERMS[n].image]
    sizes = [observations.TERMS[n].size(env) for n in names]
    env.state_noise_scale = sensor_noise.state_scale(env, names, sizes)


def delayed(env, actions: torch.Tensor) -> torch.Tensor:
    """The actions that act now (action_delay.py)."""
    return action_delay.delayed(env, actions)


def before_physics(env):
    world.blow(env)
    pushes.apply(env)


def after_physics(env):
    if env.tracks_attitude:
        pushes.track(env, pushes.attitude_error_rad(env))


def record(env, failed: torch.Tensor, info: dict):
    if env.pushes.on:
        info["push"] = pushes.record(env, failed)
