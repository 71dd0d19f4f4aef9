"""Event terms: what happens to the insects an env resets (by mask, the same step).

A reset draws its random numbers once (`draw_reset`: counter-based uniforms keyed by each
sub-environment's seed and episode, hashing.py) and then runs the env's reset events in the
order of `TERMS`:
- randomise: the episode's body factors (mass, inertia, wing size), if the events name any
  (randomisation.py), before the spawn.
- spawn: each insect at a point uniform in one of the scene's spawn boxes (the task's start
  height above it), yaw uniform in +-0.25 rad where the task turns it (else facing +x), the
  wingbeat at a random phase; at rest with the hover trim's body pitch where solved (else the
  species' flight pitch), or, with spawn_speed_m_s, in level flight along the heading at the
  trim of that speed (its pitch, and its frequency within the species' range, on both sides),
  through the air (the wind event adds the air's velocity at the spawn);
  or with the yaw and velocity the task gives (`track`: its reference's at the start).
- targets: the task's targets over the episode (tasks.py) from the start point, and the
  episode's time limit (`max_steps`): the configured one (`limit_steps`), or the task's own
  (`track`: to its reference's end).
- wind: new random parameters of the world's wind field for the reset insects, and the air's
  velocity added to those spawned in level flight (world.py).
- reset: the episode's bookkeeping: the step counter (on the first reset a random part of
  the first half of the episode, to desynchronise the batch), the dynamics estimates, the
  arrival flag and the episode count.
- push: the episode's push, if the events name any (pushes.py), its start counted from the
  episode's first step (after the reset's clock), and the reference attitude.
- delay: the episode's muscle-response delay, if the action section draws one (action_delay.py).
The events before `reset` key their draws with the episode's number before `reset` increments it,
those after it (push, delay) with the incremented one, each in a stream of its own: every draw is a
function of (seed, episode) alone either way.
Adding a term: a function (env, ResetDraw) and a line in TERMS.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from taichi_insect.rl.env import action_delay, hashing, insect_world, pushes, randomisation, tasks, world
from taichi_insect.rl.env.trim_commands import in_range_hz, trim_command
from taichi_insect.rl.env.worlds import spread_spawns


@dataclass(frozen=True)
class SpawnState:
    """Per insect (N,) NumPy: the spawn body pitch (rad), speed (m/s) and wingbeat frequency (Hz)."""

    pitch: np.ndarray
    speed: np.ndarray
    frequency: np.ndarray


def spawn_state(species, speeds_m_s, trims, species_index, model, kinematics, physics) -> SpawnState:
    """SpawnState of the species (speeds_m_s: the spawn speed of each; trims: each one's hover
    trim_command), the trim at the spawn speed solved where it is not 0."""
    at_speed = [t if v == 0 else trim_command(s.path, model, kinematics, physics, v)
                for t, s, v in zip(trims, species, speeds_m_s)]
    pitch = np.array([s.body_pitch_rad if t[2] is None else t[2] for t, s in zip(at_speed, species)])
    freq = np.array([in_range_hz(t[0], s) if v > 0 else s.baseline_frequency_hz
                     for t, s, v in zip(at_speed, species, speeds_m_s)])
    return SpawnState(pitch[species_index], np.array(speeds_m_s)[species_index], freq[species_index])


@dataclass(frozen=True)
class ResetDraw:
    """One reset's draws: mask (N,) bool, idx (M,) its insects (tensor) and sel (M,) (NumPy), u
    (M, 10) uniforms (each column its own counter of the hash: 0-7 the spawn's, 8-9 the task's),
    start (M, 3) world m, yaw (M,) rad; clock_offset: desynchronise the clocks."""

    mask: torch.Tensor
    idx: torch.Tensor
    sel: np.ndarray
    u: np.ndarray
    start: np.ndarray
    yaw: np.ndarray
    clock_offset: bool
    goals: np.ndarray | None = None
    clock_u: np.ndarray | None = None
    """(M,) the uniform of each insect's first clock: its world's first insect's u[:, 0] where
    insects share worlds (one clock per world), else u[:, 0]."""
    target: tasks.TargetDraw | None = None
    """What the task's spawn motion, targets and episode limits read of this reset (target_draw)."""


def draw_reset(env, mask: torch.Tensor, clock_offset: bool) -> ResetDraw | None:
    """The draws of a reset of the insects where mask (None when there are none)."""
    idx = torch.nonzero(mask).flatten()
    if len(idx) == 0:
        return None
    u = hashing.uniform(env.seeds[idx], env.episode[idx], 10).cpu().numpy()
    scene = env.scene
    boxes = scene.spawns if len(scene.spawns) else np.stack([[scene.bounds_min, scene.bounds_max]])
    pick = np.minimum((u[:, 4] * len(boxes)).astype(int), len(boxes) - 1)
    lo, hi = boxes[pick, 0], boxes[pick, 1]
    start = lo + u[:, 5:8] * (hi - lo) + np.array([0.0, 0.0, env.task.start_height_m])
    yaw = (u[:, 3] - 0.5) * 0.5 if env.task.random_yaw else np.zeros(len(idx))
    sel, goals, clock_u = idx.cpu().numpy(), None, u[:, 0]
    if env.worlds is not None:  # a world's insects share its clock and keep apart (worlds.py)
        clock_u = u[np.searchsorted(sel, sel - sel % env.worlds.size), 0]
        arranged = env.task.arrange(env, sel, u)
        if arranged is not None:
            start, yaw, goals = arranged
        else:
            lift = np.array([0.0, 0.0, env.task.start_height_m])
            start = spread_spawns(env, idx, start, lo, hi, lift)
    d = ResetDraw(mask, idx, sel, u, start, yaw, clock_offset, goals, clock_u)
    return dataclasses.replace(d, target=target_draw(env, d))


def target_draw(env, d: ResetDraw) -> tasks.TargetDraw:
    """What the task's spawn motion, targets and episode limits read of the reset d."""
    times = np.arange(env.t_max + 1)[None] * env.period.cpu().numpy()[d.sel][:, None]
    names = env._species_names
    return tasks.TargetDraw(times, env.speeds[d.sel], d.u, env.scene, env.config, env.task_data,
                            tuple(names[i] for i in d.sel), d.goals, d.sel)


def spawn(env, d: ResetDraw):
    n, sel = env.num_envs, d.sel
    pos, yaw, phase, velocity = np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros((n, 3))
    pos[sel], phase[sel] = d.start, d.u[:, 2]
    motion = env.task.spawn_motion(d.target, d.yaw)
    if motion is None:
        v0 = env.spawn.speed[sel]
        yaw[sel] = d.yaw
        velocity[sel] = np.stack([v0 * np.cos(d.yaw), v0 * np.sin(d.yaw), np.zeros_like(v0)], 1)
    else:
        yaw[sel], velocity[sel] = motion
    env.sim.reset(mask=d.mask, position=pos, pitch=env.spawn.pitch, yaw=yaw, phase=phase, velocity=velocity,
                  frequency=np.repeat(env.spawn.frequency[:, None], 2, 1))


def targets(env, d: ResetDraw):
    """The task's targets over the episode, and the episode's own time limit where the task sets one."""
    draw = d.target
    tgt = env.task.targets(d.start, draw)
    env.targets[d.idx] = torch.as_tensor(tgt, dtype=env.targets.dtype, device=env.device)
    limit = env.limit_steps[d.idx].cpu().numpy()
    steps = env.task.episode_steps(draw, limit, env.period.cpu().numpy()[d.sel])
    env.max_steps[d.idx] = torch.as_tensor(limit if steps is None else steps, dtype=env.max_steps.dtype,
                                           device=env.device)
    refs = env.task.references(draw)
    if refs is not None:
        env.episode_reference[d.idx] = torch.as_tensor(refs, dtype=torch.float64, device=env.device)


def reset(env, d: ResetDraw):
    idx = d.idx
    if d.clock_offset and env.task.offsets_clock:
        first = d.clock_u * env.max_steps[idx].cpu().numpy() * 0.5
        env.steps[idx] = torch.as_tensor(first.astype(np.int64), device=env.device)
    else:
        env.steps[idx] = 0
    env.prev_vel[idx] = env.sim.velocity[idx].double()
    env.prev_omega[idx] = env.sim.angular_velocity[idx].double()
    env.accel[idx] = 0.0
    env.omega_dot[idx] = 0.0
    env.reached[idx] = False
    env.episode[idx] += 1


TERMS = {"randomise": randomisation.draw, "spawn": spawn, "targets": targets, "wind": world.redraw,
         "reset": reset, "push": pushes.draw, "delay": action_delay.draw}


def reset_mask(options: dict | None, num_envs: int, device, worlds=None) -> torch.Tensor:
    """(N,) bool: the insects a reset(options=...) resets, options["reset_mask"] (a bool tensor
    of shape (N,), covering whole worlds where insects share them) or all; else a ValueError."""
    if not (options and "reset_mask" in options):
        mask = torch.ones(num_envs, dtype=torch.bool, device=device)
    else:
        mask = torch.as_tensor(options["reset_mask"], device=device)
        if mask.dtype != torch.bool or tuple(mask.shape) != (num_envs,):
            raise ValueError(f"options['reset_mask'] must be a bool tensor of shape ({num_envs},); "
                             f"got {mask.dtype} {tuple(mask.shape)}")
    if worlds is not None and not worlds.whole_worlds(mask):
        raise ValueError(f"options['reset_mask'] must reset whole worlds of {worlds.size} insects "
                         f"(env setting simulation.insects_per_world)")
    return mask


def run_reset_events(env, mask: torch.Tensor, clock_offset: bool = False):
    """Reset the insects where mask (N,) bool (whole worlds where insects share them: those are
    back in the scene, worlds.py): one draw, then every reset event in order; the insects' grid
    then lists them where they are (insect_world.py)."""
    if env.worlds is not None:
        env.worlds.reset(mask)
    d = draw_reset(env, mask, clock_offset)
    if d is not None:
        for name, fn in TERMS.items():
            if name in env.config.events.reset:
                fn(env, d)
        insect_world.rebuild(env)
