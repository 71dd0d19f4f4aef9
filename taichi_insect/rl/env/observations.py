"""Observation terms: the parts of the observation, each a function of the env after a step.

`observation["state"]` (N, S) float32 is the concatenation, in the order of `TERMS`, of the
state terms the env's config names (non-finite values read as 0); an image term fills its
own key. The terms (frames: body = the insect's, world = the scene's):
- target (3, m): displacement to the target in the body frame, its length capped at
  `target_observation_max_m` (0: no cap) with the direction kept, so that a far goal reads as
  a waypoint at that distance. The paper's d.
- body_angles (3, rad): roll, pitch (nose up), yaw. The paper's b.
- velocity (3, m/s, body). The paper's v.
- acceleration (3, m/s^2, body): the mean over the last control interval. The paper's a.
- angular_velocity (3, rad/s, body).
- commands (4 or 6): the current commands A_l, A_r, f_l, f_r mapped to [-1, 1], and with an
  action set that commands them the stroke-mean offsets o_l, o_r / offset range.
- phase (4): cos and sin of 2 pi x the left and the right wingbeat phase: where in the
  wingbeat the next command will act.
- time_left (1): the fraction of the episode left, 1 - step / time limit in [0, 1]; with it the
  time limit is part of the task and the trainer ends the return there instead of
  bootstrapping it (Pardo et al. 2018, "Time limits in reinforcement learning"). Ours.
- target_velocity (3, m/s, body): the target's velocity over the control interval ahead, zero
  for a fixed target: for follow tasks, where the displacement alone shows where the reference
  is, not where it goes (flybody's tracking tasks show the reference ahead, Vaxenburg et al.
  2024). Ours; on `drosophila-track` it did not help (docs/training.md).
- attitude_error (3, rad): the rotation from the reference attitude (the spawn's, replaced by the
  one before a push: pushes.py) as a rotation vector in its body axes. Ours (the `recover` task).
- reference_ahead (6 K, K = task_options.track_ahead, default 5): the target (the `track`
  task's reference) at K times ahead, the k-th k x task_options.track_ahead_s (default 0.01 s, one
  sample of the 100 Hz flydra tracks) after the current time, linear between the control steps'
  targets and held at the end: per point its position relative to the insect in the body frame
  in body lengths (3, the K points first), then per point its velocity in the body frame over the
  species' top speed (3 each). flybody's flight imitation shows its fly 5 points ahead
  (Vaxenburg et al. 2025). Ours; the `track` task observes it (task_options.track_observe_ahead).
- neighbours (7 K): the K = `neighbours` nearest other insects of the insect's world within
  R = `neighbour_range_m` (centre to centre), nearest first: relative position in the body frame
  / R, relative velocity (world, in body axes) / the species' top speed, and a flag 1; a slot
  without one reads (1, 0, 0, 0, 0, 0, 0), R ahead at rest with flag 0, as does every slot of an
  insect alone (simulation.insects_per_world = 1). Ours (insect_world.py).
- airspeed (3, m/s, body): the body's velocity through the air at its centre of mass, v - u
  with u the wind field's velocity there now (world.py; v in still air). Flies sense the airflow
  with their antennae and use it in flight (Fuller, Straw, Peek, Murray & Dickinson 2014, PNAS
  111:E1182); the ground velocity alone cannot tell a head wind from a slow flight. Ours.
- depth (image, (N, 1, H, W) in [0, 1], 1 = nothing within range): the depth camera's
  image, rendered in place; on when the env's vision is. When insects share worlds (the env's
  `insect_grid`, rebuilt at the insects' current positions) it shows the other present insects
  of each one's world as their body ellipsoids.
The paper's state is (target, body_angles, velocity, acceleration). Adding a term: a function
(env, frame) -> (N, size) float64 and a line in TERMS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

from taichi_insect.physics.kinematics import AMP_CMD, FEATHER_CMD, FREQ_CMD, OFF_CMD, PHASE, PLANE_CMD
from taichi_insect.rl.env import insect_world, sensor_noise
from taichi_insect.rl.env.body_frame import euler_angles, rotate_into_body, rotation_matrices
from taichi_insect.rl.env.term_order import in_registry_order


@dataclass(frozen=True)
class BodyFrame:
    """What several terms share in one observation: q (N, 4) float64 body->world quaternions,
    r (N, 3, 3) their rotation matrices, render_mask (N,) bool or None (images: render only
    these, the others' images being current)."""

    q: torch.Tensor
    r: torch.Tensor
    render_mask: torch.Tensor | None = None


def target(env, f: BodyFrame) -> torch.Tensor:
    d = rotate_into_body(f.q, env.target_m() - env.sim.position.double(), f.r)
    cap = env.config.observation.target_max_m
    if cap > 0:
        d = d * torch.clamp(cap / d.norm(dim=-1, keepdim=True).clamp(min=1e-12), max=1.0)
    return d


def body_angles(env, f: BodyFrame) -> torch.Tensor:
    return euler_angles(f.q)


def velocity(env, f: BodyFrame) -> torch.Tensor:
    return rotate_into_body(f.q, env.sim.velocity.double(), f.r)


def acceleration(env, f: BodyFrame) -> torch.Tensor:
    return rotate_into_body(f.q, env.accel, f.r)


def angular_velocity(env, f: BodyFrame) -> torch.Tensor:
    return env.sim.angular_velocity.double()


BIAS_CMD = {"stroke_offset": OFF_CMD, "stroke_plane": PLANE_CMD, "feathering": FEATHER_CMD}
"""The wingbeat-state column of each commanded bias (actions.BIASES)."""

def commands(env, f: BodyFrame) -> torch.Tensor:
    wb, r = env.sim.wingbeat.double(), env.ranges
    parts = [2 * (wb[..., AMP_CMD] - r.amp_lo) / r.amp_span - 1,
             2 * (wb[..., FREQ_CMD] - r.f_lo) / r.f_span - 1]
    for name in env.action_term.biases:
        parts.append(wb[..., BIAS_CMD[name]] / max(r.bias_range(name), 1e-12))
    return parts


def phase(env, f: BodyFrame) -> torch.Tensor:
    angle = 2 * math.pi * env.sim.wingbeat[..., PHASE].double()
    return [torch.cos(angle), torch.sin(angle)]


def time_left(env, f: BodyFrame) -> torch.Tensor:
    return env.time_left()[:, None]


def target_velocity(env, f: BodyFrame) -> torch.Tensor:
    return rotate_into_body(f.q, env.target_velocity(), f.r)


def attitude_error(env, f: BodyFrame) -> torch.Tensor:
    from taichi_insect.rl.env.pushes import rotation_vector_body

    return rotation_vector_body(env)


def reference_ahead(env, f: BodyFrame) -> torch.Tensor:
    pos, vel = env.reference_ahead()
    rel = torch.einsum("nji,nkj->nki", f.r, pos - env.sim.position.double()[:, None])
    vel_body = torch.einsum("nji,nkj->nki", f.r, vel)
    scale = env.body_length.double()[:, None, None]
    top = env.stats["v_max"].double()[:, None, None]
    return torch.cat([rel / scale, vel_body / top], -1).flatten(1)


def neighbours(env, f: BodyFrame) -> torch.Tensor:
    return insect_world.neighbour_features(env)


def airspeed(env, f: BodyFrame) -> torch.Tensor:
    v = env.sim.velocity.double()
    if env.wind.nonzero:
        air = env.wind.sample(env.sim.position.detach().double().cpu(), env.sim.time.detach().double().cpu())
        v = v - air.velocity.to(v)
    return rotate_into_body(f.q, v, f.r)


def depth(env, f: BodyFrame) -> None:
    """Renders the image; with an insect grid (insects sharing worlds) the other insects show too."""
    env.camera.render_pose(env.sim.state, mask=f.render_mask, insects=getattr(env, "insect_grid", None))


@dataclass(frozen=True)
class ObservationTerm:
    """One named term: its width in `state` for the env (0 for an image term), its function,
    whether it is one of the paper's and whether it is an image (a key of its own)."""

    name: str
    size: Callable
    fn: Callable
    paper: bool = False
    image: bool = False


TERMS = {t.name: t for t in (
    ObservationTerm("target", lambda env: 3, target, paper=True),
    ObservationTerm("body_angles", lambda env: 3, body_angles, paper=True),
    ObservationTerm("velocity", lambda env: 3, velocity, paper=True),
    ObservationTerm("acceleration", lambda env: 3, acceleration, paper=True),
    ObservationTerm("angular_velocity", lambda env: 3, angular_velocity),
    ObservationTerm("commands", lambda env: 4 + 2 * len(env.action_term.biases), commands),
    ObservationTerm("phase", lambda env: 4, phase),
    ObservationTerm("time_left", lambda env: 1, time_left),
    ObservationTerm("target_velocity", lambda env: 3, target_velocity),
    ObservationTerm("attitude_error", lambda env: 3, attitude_error),
    ObservationTerm("neighbours", lambda env: 7 * env.config.observation.neighbours, neighbours),
    ObservationTerm("reference_ahead", lambda env: 6 * env.config.task_options.track_ahead, reference_ahead),
    ObservationTerm("airspeed", lambda env: 3, airspeed),
    ObservationTerm("depth", lambda env: 0, depth, image=True),
)}
PAPER_STATE = tuple(n for n, t in TERMS.items() if t.paper)
DEFAULT_STATE = (*PAPER_STATE, "angular_velocity", "commands")


def observation_terms(config) -> tuple:
    """The terms an env config observes (its task's own, Task.observed, included)."""
    from taichi_insect.rl.env.tasks import get as get_task

    names = set(config.observation.state) | set(get_task(config.task).observed(config))
    if config.vision_on:
        names.add("depth")
    return in_registry_order("observation", names, TERMS)


def single_space(env, names) -> gym.spaces.Dict:
    """The observation space of one insect: "state" (S,) and "depth" (1, H, H) with the depth term."""
    spaces = {"state": gym.spaces.Box(-np.inf, np.inf, (sum(TERMS[n].size(env) for n in names),), np.float32)}
    if "depth" in names:
        h = env.camera.depth.shape[-1]
        spaces["depth"] = gym.spaces.Box(0.0, 1.0, (1, h, h), np.float32)
    return gym.spaces.Dict(spaces)


def observe(env, names, render_mask=None):
    """Every insect's observation into env.obs (in place); images render only `render_mask`."""
    q = env.sim.quaternion.double()
    frame = BodyFrame(q, rotation_matrices(q), render_mask)
    parts = []
    for n in names:
        if not TERMS[n].image:  # a term gives one (N, k) tensor or a list of them
            value = TERMS[n].fn(env, frame)
            parts.extend(value) if isinstance(value, list) else parts.append(value)
    state = sensor_noise.noisy_state(env, torch.cat(parts, -1))
    env.obs["state"].copy_(torch.nan_to_num(state, nan=0.0, posinf=0.0, neginf=0.0))
    for n in names:
        if TERMS[n].image:
            TERMS[n].fn(env, frame)
            sensor_noise.add_depth_noise(env, render_mask)
