"""The control-effectiveness matrix of the `extended` actions around the hover trim, measured from
the model: how the wingbeat-averaged force and torque on a held body change with each action.

The body is held still (tethered) at the trim attitude in still air, the wings flap at the trim
commands, and each of the six actions (A_l, A_r, f_l, f_r, o_l, o_r; rl/env/actions.py), or the
`steering` term's ten (the six, then the stroke-plane and feathering biases p_l, p_r, r_l, r_r), is
moved by +-h in turn, one held insect per perturbation, all in one batch. The means are taken over a window
of BEATS wingbeats at the trim frequency f0 (the trim module's one-beat simulator, its period
stretched to the window). A frequency step of f0 / BEATS makes the perturbed side flap BEATS +- 1
whole wingbeats in that window, so every side's mean is a whole-cycle mean. Central differences
then give the derivative of the body-frame wrench (Fx, Fy, Fz in N, Mx, My, Mz in N m, the torque
about the centre of mass with the wings' weight, as physics/trim.py's held wingbeat) per unit
action: the control derivatives. The same batch measures the stability derivatives the cascade
compensates: the held body carried through still air at a body-frame velocity (u, v, w) +-H_V, or
turning at body rates (p, q, r) +-H_W (its attitude held). This is the quasi-static derivative
analysis of the averaged flight-dynamics literature (Sun & Xiong 2005, J Exp Biol 208:447; reviewed
in Sun 2014, Rev Mod Phys 86:615), done here with the simulator instead of CFD. Measured once per
species, physics and trim (cached).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from taichi_insect.kernels import layout as L
from taichi_insect.physics import kinematics, trim
from taichi_insect.physics.frames import quat_from_euler, quat_to_matrix
from taichi_insect.physics.simulator import GRAVITY
from taichi_insect.physics.species import load_species
from taichi_insect.rl.env.body_frame import rotate_into_body

BEATS = 16
"""Wingbeats in the averaging window (and the frequency step, f0 / BEATS)."""
STEP_ACTION = 0.2
"""The amplitude and offset actions' finite-difference step, in action units."""
H_V, H_W = 0.05, 5.0
"""The body velocity's (m/s) and body rates' (rad/s) finite-difference steps."""
WRENCH = ("Fx_N", "Fy_N", "Fz_N", "Mx_N_m", "My_N_m", "Mz_N_m")
ACTIONS = ("A_l", "A_r", "f_l", "f_r", "o_l", "o_r")
STEERING_ACTIONS = ACTIONS + ("p_l", "p_r", "r_l", "r_r")
"""The `steering` term's actions, the extended six then the stroke-plane and feathering biases."""
TERMS = {"extended": ACTIONS, "steering": STEERING_ACTIONS}
"""The action terms whose effectiveness is measured, and their actions."""


@dataclass(frozen=True)
class Effectiveness:
    """The measured linear map around the trim, body frame (x forward, y left, z up), float64."""

    trim_action: np.ndarray
    """(A,) the trim as actions in [-1, 1] (ACTIONS order, or STEERING_ACTIONS': A = 6 or 10)."""
    wrench: np.ndarray
    """(6,) the wingbeat-mean wrench at the trim (WRENCH order: N, N m): about the weight along the
    thrust axis, about no torque."""
    matrix: np.ndarray
    """(6, A) d wrench / d action (rows WRENCH, columns the actions; N and N m per unit action)."""
    steps: np.ndarray
    """(A,) the central-difference step of each action (action units)."""
    velocity: np.ndarray
    """(6, 3) d wrench / d (u, v, w), the body's velocity through the air (body frame; N s/m, N s)."""
    rate: np.ndarray
    """(6, 3) d wrench / d (p, q, r), the body rates (N s/rad, N m s/rad)."""
    weight_N: float
    mass_kg: float
    inertia_kg_m2: np.ndarray
    """(3,) the body's principal moments of inertia about its x, y, z axes."""

    @property
    def thrust_axis(self) -> np.ndarray:
        """(3,) the unit vector (body frame) of the trim's mean aerodynamic force."""
        f = self.wrench[:3]
        return f / np.linalg.norm(f)


def measure(species_path: str, model: str, kinematics_variant: str, dynamics: str, terms: tuple,
            trim_action: tuple, pitch_rad: float, ranges: tuple, beats: int = BEATS) -> Effectiveness:
    """The effectiveness of a species' actions (cached on all arguments). trim_action: its six
    (extended) or ten (steering) trim actions; pitch_rad: the trim's body pitch (nose up); ranges:
    (amplitude low rad, its span rad, frequency low Hz, its span Hz, stroke-offset range rad[,
    stroke-plane range rad, feathering range rad]), CommandRanges' numbers (the last two with ten
    actions)."""
    return _measure(str(species_path), model, kinematics_variant, dynamics, tuple(terms),
                    tuple(float(a) for a in trim_action), float(pitch_rad),
                    tuple(float(r) for r in ranges), int(beats))


@functools.lru_cache(maxsize=None)
def _measure(species_path, model, kinematics_variant, dynamics, terms, trim_action, pitch_rad,
             ranges, beats) -> Effectiveness:
    f_lo, f_span = ranges[2], ranges[3]
    a0 = np.array(trim_action)
    n = len(a0)
    if n not in (len(ACTIONS), len(STEERING_ACTIONS)) or len(ranges) != (5 if n == len(ACTIONS) else 7):
        raise ValueError(f"the effectiveness needs 6 actions and 5 ranges or 10 and 7; got {n} and "
                         f"{len(ranges)}")
    f0 = f_lo + (a0[2] + 1) * 0.5 * f_span  # the trim is symmetric: f_l = f_r
    h_f = 2 * f0 / beats / f_span
    h = np.array([STEP_ACTION, STEP_ACTION, h_f, h_f] + [STEP_ACTION] * (n - 4) + [H_V] * 3 + [H_W] * 3)
    x = np.zeros((1 + 2 * len(h), len(h)))  # row 0 the trim, then + and - each variable's step
    for j in range(len(h)):
        x[1 + 2 * j, j], x[2 + 2 * j, j] = h[j], -h[j]
    w, sim = _held_wrench(species_path, model, kinematics_variant, dynamics, terms, a0 + x[:, :n],
                          x[:, n:n + 3], x[:, n + 3:], pitch_rad, ranges, f0, beats)
    d = np.stack([(w[1 + 2 * j] - w[2 + 2 * j]) / (2 * h[j]) for j in range(len(h))], 1)
    sp, body = sim.species[0], sim.table.body[0]
    out = Effectiveness(a0, w[0], d[:, :n], h[:n], d[:, n:n + 3], d[:, n + 3:], float(sp.mass_kg * GRAVITY),
                        float(sp.mass_kg), np.asarray(body[[L.IXX, L.IYY, L.IZZ]], float).copy())
    for name in ("trim_action", "wrench", "matrix", "steps", "velocity", "rate", "inertia_kg_m2"):
        getattr(out, name).setflags(write=False)
    return out


def _held_wrench(species_path, model, kinematics_variant, dynamics, terms, acts, velocity_b, rates_b,
                 pitch_rad, ranges, f0, beats):
    """((M, 6) body-frame wingbeat-mean wrench of M held bodies at pitch_rad flying actions acts
    (M, 6) or (M, 10) (measure's ranges), carried at body velocities (M, 3) m/s and turning at
    body rates (M, 3) rad/s, over `beats` wingbeats at f0 Hz (after as many to settle a wake), the
    simulator that flew them)."""
    amp_lo, amp_span, f_lo, f_span, off_range = ranges[:5]
    m = len(acts)
    substeps = load_species(species_path).substeps_per_wingbeat
    sim = trim.one_beat_simulator(species_path, m, f0 / beats, beats * substeps, model, kinematics_variant,
                                  dynamics, terms=terms)
    rot = quat_to_matrix(quat_from_euler(0.0, pitch_rad, 0.0))
    sim.reset(pitch=np.full(m, pitch_rad), phase=np.zeros(m), tethered=np.ones(m, bool),
              velocity=velocity_b @ rot.T,
              amplitude=torch.as_tensor(amp_lo + (acts[:, 0:2] + 1) * 0.5 * amp_span),
              frequency=torch.as_tensor(f_lo + (acts[:, 2:4] + 1) * 0.5 * f_span))
    sim.state[:, L.WX:L.WZ + 1] = torch.as_tensor(rates_b, dtype=sim.dtype, device=sim.device)
    biases = [(kinematics.LATCHED[2], acts[:, 4:6] * off_range)]
    if acts.shape[1] == len(STEERING_ACTIONS):
        biases += [(kinematics.LATCHED[3], acts[:, 6:8] * ranges[5]),
                   (kinematics.LATCHED[4], acts[:, 8:10] * ranges[6])]
    for columns, value in biases:  # the angle biases held from the start, no transition
        for col in columns:
            sim.wingbeat[:, :, col] = torch.as_tensor(value, dtype=torch.float64, device=sim.device)
    weight_moment = trim.wing_weight_moment(sim)
    for _ in range(2):  # the first window lets a wake (physics v3's induced flow) settle
        sim.advance()
    force_b = rotate_into_body(sim.quaternion.double(), sim.mean_force.double()).cpu().numpy()
    return np.concatenate([force_b, sim.mean_torque.double().cpu().numpy() + weight_moment], 1), sim


def of_env(env, species: int = 0) -> Effectiveness:
    """The effectiveness of species `species` of an InsectVectorEnv (its physics, its trim action
    and ranges: the wings' trim, also in a residual env, whose policy's neutral action is 0); the env
    must use the `extended` or the `steering` action term (TERMS)."""
    if env.action_term.name not in TERMS:
        raise ValueError(f"the effectiveness is measured for the {' or '.join(map(repr, TERMS))} actions; "
                         f"this env uses {env.action_term.name!r}")
    rows = np.flatnonzero(np.asarray(env.species_index) == species)
    i = int(rows[0])
    r, cfg = env.ranges, env.config
    sp = env.sim.species[species]
    pitch = env.spawn.pitch[i] if hasattr(env, "spawn") else sp.body_pitch_rad
    ranges = (float(r.amp_lo[i, 0]), float(r.amp_span[i, 0]), float(r.f_lo[i, 0]), float(r.f_span[i, 0]),
              float(r.offset_range))
    if env.action_term.name == "steering":
        ranges += (float(r.plane_range), float(r.feather_range))
    return measure(sp.path, cfg.simulation.model, cfg.simulation.kinematics, cfg.dynamics, cfg.flow_terms,
                   tuple(env.wing_trim_action[i].tolist()), float(pitch), ranges)
