"""Pushes: a torque pulse per episode, and whether (and how fast) the insect recovers from it.

The event (`draw`, a reset event after `reset`, which sets the episode's first step): with
`EventConfig.push_peak_deg` naming axes (roll, pitch, yaw, each with its largest peak in deg), each
episode pushes one axis drawn uniformly among them, with a peak drawn uniformly in
[push_min_fraction x largest, largest] and a random sign, at a time drawn uniformly in
`push_start_s` after the episode's first step (an episode whose desynchronised first clock leaves
too little time is not pushed). The pulse (push_calibration.py) lasts one baseline wingbeat (one
control interval when that is longer, at the same angular impulse) and its torque is the one that,
with the wingbeat held and no control, would turn the insect by that peak: the open-loop response
calibrated once per species (push_calibration.calibrate).

Recovery (`track`, after each step's physics): the attitude error from the attitude just before
the pulse (roll and pitch pushes: the relative rotation angle; yaw pushes: the heading difference)
against the axis's bound (push_calibration.RECOVERY_BOUND_DEG: 10 deg, 2 deg for yaw). The
recovery time is from the pulse's start to the end of the last control step the error was outside
the bound (so resolved to one control interval); recovered = the episode ran on within the bound
for at least the real fly's recovery time after that, and did not fail. The records (`record`,
before the autoreset) go to info["push"] and the episode tracker.

With pushes on, the env owns the simulator's external torque (sim.external[:, 3:]): every step it
writes the pulse's torque, or zero.

Per-insect tensors (N,) on the env's device: axis (int64, -1 no push), start (int64 control
step), torque (float64 N m, signed), peak_target_deg, last_out (int64 step, -1 never out),
peak_deg (the largest error seen), and attitude_ref (N, 4) the reference attitude (body->world
quaternion w x y z): the spawn's, replaced by the one before the pulse.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from taichi_insect.rl.env import hashing
from taichi_insect.rl.env import push_calibration as pc
from taichi_insect.rl.env.body_frame import euler_angles
from taichi_insect.rl.env.trim_commands import trim_command

PUSH_STREAM = 3
"""The counter-based stream of the push's draws (hashing.uniform), apart from the reset's."""
BUFFERS = ("push_axis", "push_start", "push_torque", "push_peak_target_deg", "push_last_out", "push_peak_deg",
           "attitude_ref")


class PushSetup:
    """What an env keeps for its pushes: the axes pushed and their largest peaks, the calibration,
    pulse length (steps) and torque factor per species, and per insect the steps of the real
    recovery time and the bound (rad) per axis."""

    def __init__(self, env):
        cfg = env.config.events
        self.axes = tuple(a for a in pc.AXES if a in cfg.push_peak_deg)
        self.largest = np.array([cfg.push_peak_deg[a] for a in self.axes], float)
        self.min_fraction = cfg.push_min_fraction
        self.start_s = tuple(cfg.push_start_s)
        beats = [env.config.simulation.control_wingbeats.get(k, 2.0) for k in env.config.species]
        self.pulse = [pc.pulse_steps(b) for b in beats]
        sim = env.config.simulation
        self.calibrations = [pc.calibrate(str(s.path), env.config.physics, sim.model, sim.kinematics)
                             for s in env.sim.species] if self.axes else []
        # the species' own wingbeat: its hover trim's frequency (Hz), per insect
        trims = np.array([trim_command(str(s.path), sim.model, sim.kinematics, env.config.physics)[0]
                          for s in env.sim.species])
        self.trim_hz = torch.as_tensor(trims[env.species_index], dtype=torch.float64, device=env.device)

    @property
    def on(self) -> bool:
        return bool(self.axes)


def allocate(env):
    """The push buffers of an env (none pushed)."""
    n, dev = env.num_envs, env.device
    env.push_axis = torch.full((n,), -1, dtype=torch.int64, device=dev)
    env.push_start = torch.full((n,), -1, dtype=torch.int64, device=dev)
    env.push_torque = torch.zeros(n, dtype=torch.float64, device=dev)
    env.push_peak_target_deg = torch.zeros(n, dtype=torch.float64, device=dev)
    env.push_last_out = torch.full((n,), -1, dtype=torch.int64, device=dev)
    env.push_peak_deg = torch.zeros(n, dtype=torch.float64, device=dev)
    env.attitude_ref = torch.zeros(n, 4, dtype=torch.float64, device=dev)
    env.attitude_ref[:, 0] = 1.0


def draw(env, d):
    """The reset event: each reset insect's push of this episode (or none), its reference attitude
    the spawn's."""
    idx = d.idx
    env.attitude_ref[idx] = env.sim.quaternion.double()[idx]
    env.push_last_out[idx] = -1
    env.push_peak_deg[idx] = 0.0
    setup = env.pushes
    if not setup.on:
        env.push_axis[idx] = -1
        env.push_start[idx] = -1
        return
    u = hashing.uniform(env.seeds[idx], env.episode[idx], 4, stream=PUSH_STREAM).cpu().numpy()
    k = np.minimum((u[:, 0] * len(setup.axes)).astype(int), len(setup.axes) - 1)
    peak = setup.largest[k] * (setup.min_fraction + (1.0 - setup.min_fraction) * u[:, 1])
    sign = np.where(u[:, 2] < 0.5, -1.0, 1.0)
    t0, t1 = setup.start_s
    period = env.period.cpu().numpy()[d.sel]
    start = np.round((t0 + (t1 - t0) * u[:, 3]) / period).astype(np.int64) + env.steps[idx].cpu().numpy()
    torque = np.zeros(len(idx))
    sp_index = env.species_index[d.sel]
    for s, cal in enumerate(setup.calibrations):
        for j, axis in enumerate(setup.axes):
            rows = (sp_index == s) & (k == j)
            if rows.any():
                torque[rows] = cal.torque_for_peak(axis, peak[rows]) * setup.pulse[s][1]
    dev = env.device
    axis = np.array([pc.AXES.index(setup.axes[j]) for j in k])
    # an episode whose (desynchronised) clock leaves no time for the pulse and the hold is not pushed
    pulse = np.array([setup.pulse[s][0] for s in sp_index])
    trim_hz = setup.trim_hz.cpu().numpy()[d.sel]
    hold = np.ceil(np.array([pc.real_recovery_wingbeats(pc.AXES[a]) for a in axis]) / trim_hz / period)
    fits = start + pulse + hold <= env.max_steps[idx].cpu().numpy()
    env.push_axis[idx] = torch.as_tensor(np.where(fits, axis, -1), device=dev)
    env.push_start[idx] = torch.as_tensor(start, device=dev)
    env.push_torque[idx] = torch.as_tensor(sign * torque, dtype=torch.float64, device=dev)
    env.push_peak_target_deg[idx] = torch.as_tensor(peak, dtype=torch.float64, device=dev)


def _pulse_length(env) -> torch.Tensor:
    steps = torch.tensor([p[0] for p in env.pushes.pulse], device=env.device)
    return steps[torch.as_tensor(env.species_index, device=env.device)]


def apply(env):
    """Before a step's physics: the torque of the pulses under way (sim.external's torque, body
    frame), zero elsewhere; the reference attitude taken at a pulse's first step."""
    if not env.pushes.on:
        return
    s = env.steps
    starting = (env.push_axis >= 0) & (s == env.push_start)
    q = env.sim.quaternion.double()
    env.attitude_ref[starting] = q[starting]
    active = (env.push_axis >= 0) & (s >= env.push_start) & (s < env.push_start + _pulse_length(env))
    torque = torch.zeros(env.num_envs, 3, dtype=torch.float64, device=env.device)
    if bool(active.any()):
        for a, axis in enumerate(pc.AXES):
            rows = active & (env.push_axis == a)
            if bool(rows.any()):
                unit = pc.torque_axis_body(axis, q[rows].cpu().numpy())
                torque[rows] = torch.as_tensor(unit, device=env.device) * env.push_torque[rows][:, None]
    env.sim.external[:, 3:] = torque.to(env.sim.dtype)


def attitude_error_rad(env) -> torch.Tensor:
    """(N,) rad: each insect's error from its reference attitude on its push's measure (heading for
    yaw pushes, the rotation angle otherwise; push_calibration.attitude_error_rad's measures), on
    the env's device."""
    d = euler_angles(env.sim.quaternion.double())[:, 2] - euler_angles(env.attitude_ref)[:, 2]
    heading = torch.remainder(d + math.pi, 2 * math.pi).sub(math.pi).abs()
    return torch.where(env.push_axis == pc.AXES.index("yaw"), heading, rotation_error_rad(env))


def _bound_rad(env) -> torch.Tensor:
    """(N,) rad: each insect's recovery bound on its push's axis (roll's without a push)."""
    bounds = torch.tensor([math.radians(pc.RECOVERY_BOUND_DEG[a]) for a in pc.AXES], dtype=torch.float64,
                          device=env.device)
    return bounds[env.push_axis.clamp(min=0)]


def bound_ratio(env) -> torch.Tensor:
    """(N,): each insect's error on its push's measure (attitude_error_rad) over that axis's
    recovery bound (push_calibration.RECOVERY_BOUND_DEG; roll's 10 deg without a push)."""
    return attitude_error_rad(env) / _bound_rad(env)


def rotation_error_rad(env) -> torch.Tensor:
    """(N,) rad: each insect's rotation angle from its reference attitude (all axes)."""
    q, ref = env.sim.quaternion.double(), env.attitude_ref
    return 2.0 * torch.arccos((q * ref).sum(-1).abs().clamp(max=1.0))


def rotation_vector_body(env) -> torch.Tensor:
    """(N, 3) rad: the rotation from the reference attitude to the current one as a rotation
    vector in the reference's body axes (the `attitude_error` observation)."""
    q, ref = env.sim.quaternion.double(), env.attitude_ref
    w = (ref * q).sum(-1)  # conj(ref) * q: scalar part, then vector part
    v = ref[:, :1] * q[:, 1:] - q[:, :1] * ref[:, 1:] - torch.cross(ref[:, 1:], q[:, 1:], dim=-1)
    sign = torch.where(w < 0, -1.0, 1.0).to(q.dtype)[:, None]
    w, v = w.abs(), v * sign
    norm = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(norm, w[:, None])
    return torch.where(norm > 1e-12, v * angle / norm.clamp(min=1e-12), 2.0 * v)


def track(env, error_rad: torch.Tensor):
    """After a step's physics (env.steps already counts it): the last step out of the bound and the
    largest error seen since the pulse began."""
    if not env.pushes.on:
        return
    begun = (env.push_axis >= 0) & (env.steps > env.push_start)
    out = begun & (error_rad > _bound_rad(env))
    env.push_last_out = torch.where(out, env.steps - 1, env.push_last_out)
    env.push_peak_deg = torch.where(begun, torch.maximum(env.push_peak_deg, torch.rad2deg(error_rad)),
                                    env.push_peak_deg)


def record(env, failed: torch.Tensor) -> dict:
    """The push of every insect's episode so far (clones; read for the episodes ending now):
    axis (N,) int64 (-1 none, else pc.AXES's index), peak_target_deg, peak_deg (N,), pushed (N,)
    bool (the pulse is over), recovered (N,) bool, recovery_s and recovery_wingbeats (N,) float64
    (NaN where not recovered), from the pulse's start, the wingbeats the species' own (its hover
    trim's frequency); real_wingbeats (N,) the real fly's time on the axis in the same unit."""
    period = env.period.double()
    trim_hz = env.pushes.trim_hz
    pushed = (env.push_axis >= 0) & (env.steps >= env.push_start + _pulse_length(env))
    back_at = torch.maximum(env.push_last_out + 1, env.push_start)  # the step it was back within the bound
    real_wingbeats = torch.tensor([pc.real_recovery_wingbeats(a) for a in pc.AXES], dtype=torch.float64,
                                  device=env.device)[env.push_axis.clamp(min=0)]
    hold_steps = torch.ceil(real_wingbeats / trim_hz / period)  # stayed back as long as the real fly takes
    recovered = pushed & ~failed & ((env.steps - back_at).double() >= hold_steps)
    taken_s = (back_at - env.push_start).double() * period
    nan = torch.full_like(period, float("nan"))
    return {"axis": env.push_axis.clone(), "peak_target_deg": env.push_peak_target_deg.clone(),
            "peak_deg": env.push_peak_deg.clone(), "pushed": pushed, "recovered": recovered,
            "recovery_s": torch.where(recovered, taken_s, nan),
            "recovery_wingbeats": torch.where(recovered, taken_s * trim_hz, nan),
            "real_wingbeats": torch.where(env.push_axis >= 0, real_wingbeats, nan)}
