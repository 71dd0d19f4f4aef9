"""Blade-element loads of PRESCRIBED wing poses and rates (kept apart from the wingbeat generator).

For each sample, the wing's body->wing matrix, angular velocity and acceleration relative
to the body (body coordinates) and the air velocity seen by the tethered body give every
element's relative velocity v, signed normal acceleration a_n and span angular velocity
from `reference.element_motion` (shared with the simulator's reference); the force terms per
unit coefficient come from `reference.element_force_terms` (Eqs 3-7). Because the total force is linear
in (C_Pa, C_D0, C_r) with the added-mass term fixed, and the qsm model's force linear in
its 15 coefficients, the per-unit-coefficient element terms, summed over the span, form a
basis that fitting computes once.

With `impulse` (flight dynamics v3, physics/flow_terms.py) each added-mass column also carries
the turning part of the element's fluid impulse, -m_a v_n dn/dt per unit coefficient, as the
v3 coupled step applies it (kernels/fluid_loads.py `impulse_added_mass`): with the paper's C_am on
the "added_mass" column and with qsm's C_am_acc (layout.QSM_AM_ACC) on that one, so a fitted
coefficient means in the fit what it means in v3 flight.
"""

from __future__ import annotations

import numpy as np

from taichi_insect.physics import frames, qsm
from taichi_insect.physics.planform import BladeElements
from taichi_insect.physics.reference import element_force_terms, element_motion

PAPER_TERMS = ("C_Pa", "C_D0", "added_mass", "C_r")
TERMS = PAPER_TERMS + tuple(f"qsm.{name}" for name in qsm.NAMES)
"""Basis order: the paper's terms (coefficient of C_Pa, of C_D0, added mass (coefficient 1),
coefficient of C_r), then the 15 qsm terms (taichi_insect/physics/qsm.py) per unit coefficient."""
QSM0 = len(PAPER_TERMS)
PAPER_ADDED_MASS = PAPER_TERMS.index("added_mass")
IMPULSE_COLUMNS = (PAPER_ADDED_MASS, QSM0 + qsm.ADDED_MASS_ACC)
"""The basis columns whose coefficient also scales v3's impulse part (kernels/coupled.py)."""


def impulse_turning_force(v, n_ax, n_dot, chord, dr, rho):
    """(..., 3) v3's turning part of each element's added-mass force per unit coefficient,
    -(pi/4) rho c^2 dr v_n dn/dt (physics/flow_terms.py; Lamb 1932 sec. 119-124).

    v: (..., 3) half-chord velocity relative to the air; n_ax, n_dot: (..., 3) the wing's normal
    and its rate of change (the wing's total angular velocity x n); chord, dr: (..., 1); rho:
    air density. Units as given (SI: N per unit coefficient).
    """
    v_n = (v * n_ax).sum(-1, keepdims=True)
    return -0.25 * np.pi * rho * chord**2 * dr * v_n * n_dot


def wing_basis(wing_matrix, omega, omega_dot, hinge, u_air_b, elements: BladeElements, rho, omega_body=None,
               v_soft=0.0, impulse=False):
    """Force and moment basis of one wing for prescribed poses, body frame.

    wing_matrix: (n, 3, 3) body->wing (rows = wing axes t, s, n in body coordinates).
    omega, omega_dot: (n, 3) wing angular velocity / acceleration relative to the body,
        body coordinates. hinge: (3,) body frame. u_air_b: (n, 3) air velocity relative to
        the body centre, body coordinates. omega_body: (n, 3) body angular velocity (None:
        tethered, zero). v_soft: qsm's softening speed (`qsm.softening_speed`). impulse: add v3's
        turning impulse part to the added-mass columns (`IMPULSE_COLUMNS`).
    Returns (force, moment), each (n, len(TERMS), 3) in body coordinates, moment about the
    body origin, in the order of `TERMS`.
    """
    n = len(wing_matrix)
    omega_body = np.zeros((n, 3)) if omega_body is None else omega_body
    t_ax, n_ax = wing_matrix[:, 0], wing_matrix[:, 2]
    pos, v, a_n, w_span, vn_dot, wd_span, a_t = element_motion(
        wing_matrix, omega, omega_dot, hinge, omega_body, u_air_b, elements.x_mid[None], elements.r[None],
        qsm_sources=True)
    chord, dr = elements.chord[None, :, None], elements.dr[None, :, None]
    paper = element_force_terms(v, a_n, w_span[:, None, None], t_ax[:, None], n_ax[:, None], chord, dr,
                                rho)
    rich = qsm.element_terms(v, a_n, vn_dot, wd_span, a_t, w_span[:, None, None], t_ax[:, None],
                             n_ax[:, None], chord, elements.x_mid[None, :, None],
                             elements.x_le[None, :, None], dr, rho, v_soft)
    terms = np.concatenate([paper, rich], -2)
    if impulse:
        n_dot = np.cross(omega + omega_body, n_ax)
        turn = impulse_turning_force(v, n_ax[:, None], n_dot[:, None], chord, dr, rho)
        terms[:, :, IMPULSE_COLUMNS] += turn[:, :, None]
    force = terms.sum(1)
    moment = np.cross(pos[:, :, None], terms).sum(1)
    return force, moment


def wing_pose(angles, rates, accs, eta, side):
    """Body->wing matrix and angular motion (body coordinates) from recorded angles.

    angles, rates, accs: (n, 3) stroke, deviation, rotation; eta: (n,) stroke plane (rad).
    """
    m = frames.wing_matrix(angles[:, 0], angles[:, 1], angles[:, 2], eta, side)
    omega, omega_dot = frames.wing_angular_motion(angles, rates, accs, eta, side)
    return m, omega, omega_dot


def case_basis(case, impulse=False, inflow=None):
    """Force and moment bases of every wing of a ForceCase, GLOBAL frame.

    impulse: v3's impulse part on the added-mass columns (`wing_basis`); inflow: (n, 3) induced
    velocity added to the air every element sees (body coordinates, case units; None: none;
    aero_fit/inflow.py gives the one the measured force implies).
    Returns (force, moment), each (n_wings, n, len(TERMS), 3); moments about the body centre.
    """
    u_air_b = np.einsum("nij,j->ni", case.body_matrix, case.wind)
    if inflow is not None:
        u_air_b = u_air_b + inflow
    v_soft = qsm.softening_speed(mean_tip_speed(case))
    fs, ms = [], []
    for w in case.wings:
        m, om, omd = wing_pose(w.angles, w.rates, w.accs, case.eta, w.side)
        f, mo = wing_basis(m, om, omd, w.hinge, u_air_b, case.elements, case.rho, v_soft=v_soft,
                           impulse=impulse)
        fs.append(np.einsum("nji,nkj->nki", case.body_matrix, f))
        ms.append(np.einsum("nji,nkj->nki", case.body_matrix, mo))
    return np.stack(fs), np.stack(ms)


def tip_path(case, side_index: int, tip_point=None):
    """(n, 3) wing tip position in the body frame (tip = outermost element's half chord)."""
    w = case.wings[side_index]
    m, _, _ = wing_pose(w.angles, w.rates, w.accs, case.eta, w.side)
    p = tip_point if tip_point is not None else np.array([case.elements.x_mid[-1], case.elements.r[-1], 0.0])
    return w.hinge + np.einsum("nji,j->ni", m, p)


def angle_of_attack(case, side_index: int = 0, span_fraction: float = 0.7):
    """(n,) angle of attack (rad, 0..pi/2) of one wing's blade element nearest `span_fraction`
    of the span: atan(|v.n| / |v.t|) of its half chord's velocity relative to the air."""
    w = case.wings[side_index]
    m, om, omd = wing_pose(w.angles, w.rates, w.accs, case.eta, w.side)
    u_air_b = np.einsum("nij,j->ni", case.body_matrix, case.wind)
    el = case.elements
    k = int(np.argmin(np.abs(el.r - (el.r[0] + span_fraction * (el.r[-1] - el.r[0])))))
    _, v, _, _ = element_motion(m, om, omd, w.hinge, np.zeros_like(om), u_air_b, el.x_mid[None, k:k + 1],
                                el.r[None, k:k + 1])
    v_n = (v[:, 0] * m[:, 2]).sum(-1)
    v_t = (v[:, 0] * m[:, 0]).sum(-1)
    return np.arctan2(np.abs(v_n), np.abs(v_t))


def mean_tip_speed(case) -> float:
    """The wing tip's mean flapping speed over the fit window, mean |d stroke / dt| times the
    tip's span (the 2 A f R of a stroke of peak-to-peak amplitude A at frequency f)."""
    mask = case.window("train")
    return float(np.abs(case.wings[0].rates[mask, 0]).mean() * case.elements.r[-1])
