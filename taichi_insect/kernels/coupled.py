"""Flight dynamics v2: the body and its flapping wings as one multibody system.

`step_insects_coupled` advances every insect by one control interval in one launch (same
arguments as `step.step_insects`, the first milestone's rigid-body step). Per insect, in
body coordinates about the body's own centre of mass O (the state's position):

Unknowns: the inertial acceleration of O, a (body coordinates), and the body's angular
acceleration, dw/dt. The wings' motion relative to the body is prescribed (Eqs 1-2), so
the system has six degrees of freedom and its equations are linear in (a, dw/dt):

    M (a, dw/dt) = F,

with M (6x6, symmetric) the sum of
- the body: mass m_b, ellipsoid inertia I_b (Eq 11);
- each wing (mass m_w, centre of mass at r from O, inertia J about its centre):
  [[m_w 1, -m_w [r]x], [m_w [r]x, J - m_w [r]x [r]x]] (Newton-Euler of the whole system
  about O: sum over bodies of r x m a + J dOmega/dt + Omega x J Omega = external moment);
- each blade element's added mass k = C_am (pi/4) rho c^2 dr (Eq 6, Sedov flat plate):
  k g g^T with g = (n, p x n), because the element's normal acceleration, the rate of change
  of its normal velocity relative to the air, is n.a + (p x n).dw/dt + (terms known from
  the state): the added-mass force takes the body's own acceleration into account and
  joins the mass matrix (implicit, no lag, no iteration). A wing's elements share n, so its
  sum of k g g^T follows from six moments of c^2 dr over its elements (layout.AM0..),
  tabulated once; the float64 reference sums element by element;
and F the aerodynamic forces (Eqs 3-8) with the known part of the added mass, gravity on
the body and the wings, the external load, the body's gyroscopic term -w x I_b w and the
wings' inertial reaction (the Coriolis, centripetal and relative accelerations of their
centres of mass, the wings' J dOmega/dt and Omega x J Omega at the body's dw/dt = 0).

Integration: ROS2, the two-stage linearly implicit Rosenbrock(-W) method of Verwer, Spee,
Blom & Hundsdorfer 1999 (SIAM J Sci Comput 20:1456), gamma = 1 + 1/sqrt(2):
    W k1 = f(t, y),  W k2 = f(t + dt, y + dt k1) - 2 k1,  y' = y + dt (3 k1 + k2) / 2,
second order for any W, so forces and torques are re-evaluated inside the substep. W is
1 - gamma dt J with J the Jacobian of the accelerations with respect to (v, w) through the
quasi-steady forces (the stiff aerodynamic damping of large light wings), so the damping
stays stable at any dt (L-stable with the exact J). In body coordinates
W^-1 f = (M - gamma dt D)^-1 M f, D = dF_qs / d(v, w) (6x6). The position and the
quaternion see no W (Heun's rule); the quaternion is normalised after each stage.

Cost (same results, fewer operations): every blade element's velocity and accelerations
are affine in its place (x, r) on the wing and every element force lies in the wing's
chord-normal plane, so the element loop does scalar work in (n, t) components and sums the
force's first moments and the damping Jacobian's 2x2 moments (weights 1, x, r, xx, xr, rr);
each wing's force, torque, power and D blocks are assembled from those sums. The wing poses
and the mass matrix at a substep's second stage are those at the next substep's first (they
depend on the wings' prescribed motion alone), so they are kept, and W is factored once
per substep for both stages.

The air (layout.AIR_*): each insect's wind velocity u0, its gradient G and its local rate
du/dt, sampled at the centre of mass x0 at the interval's start (taichi_insect/wind/), are
carried to first order over the wings and the interval: at a stage at time t after the start,
with the centre of mass at x, the air at a point p of the body (body coordinates) moves at
R^T (u0 + G (x - x0) + (du/dt) t) + R^T G R p in body coordinates (a tethered insect, whose
position stays, taken as carried through the air at its velocity). Every element's velocity stays
affine in its place on the wing (the sums below hold unchanged), and the added mass sees the rate
of the element's velocity relative to the air: its acceleration less the air's rate of change along
the element's path, du/dt + G v_el (a thin plate displaces no volume, so no pressure-gradient force
on it; the body's own is neglected as its drag is modelled apart).
A uniform, steady wind has G = 0 and du/dt = 0: the first milestone's uniform wind, per insect.

Diagnostics: `diag` holds the aerodynamic force and torque at each substep's start (the
added-mass part due to the body's own acceleration is in the mass matrix, not in them),
the effective acceleration of the last substep, and the powers of kernels/layout.py.
"""

import taichi as ti

from taichi_insect.kernels import aero, frames, state_io, wingbeat
from taichi_insect.kernels import layout as L
from taichi_insect.kernels.block_solve import factor_blocks, solve_factored
from taichi_insect.kernels.fluid_loads import (
    PI,
    added_mass_blocks,
    body_drag,
    impulse_added_mass,
    inflow_rate,
)

ROS2_GAMMA = 1.7071067811865475  # 1 + 1/sqrt(2)
MAX_PAIRS = 2  # wing pairs per species: physics/species.py MAX_WING_PAIRS (a test holds them equal)


@ti.func
def wing_pose(body: ti.template(), pair: ti.template(), coeff: ti.template(), sid, p, side, prof, off,
              phase, variant):
    """Body->wing matrix (rows 0-2), angular velocity (row 3) and acceleration (row 4) of the
    wing relative to the body, body coordinates: 5x3 (see frames.wing_frame)."""
    scaled = ti.Vector([body[sid, L.SCALED0], body[sid, L.SCALED0 + 1], body[sid, L.SCALED0 + 2]])
    ang = wingbeat.wing_angles(coeff, sid, p, scaled, body[sid, L.AMP_B], prof, off, phase, variant)
    a = ti.Vector([ang[0, 0], ang[0, 1], ang[0, 2]])
    r = ti.Vector([ang[1, 0], ang[1, 1], ang[1, 2]])
    c = ti.Vector([ang[2, 0], ang[2, 1], ang[2, 2]])
    plane = ti.Vector([off[0, 1], off[1, 1], off[2, 1]])
    return frames.wing_frame(a, r, c, pair[sid, p, L.ETA0], side, plane)


@ti.func
def wing_inertia_tensor(pair: ti.template(), sid, p):
    """Inertia of one wing about its centre of mass, wing frame (3x3, kg m^2)."""
    jxx, jyy, jzz = pair[sid, p, L.WJXX], pair[sid, p, L.WJYY], pair[sid, p, L.WJZZ]
    jxy, jxz, jyz = pair[sid, p, L.WJXY], pair[sid, p, L.WJXZ], pair[sid, p, L.WJYZ]
    return ti.Matrix([[jxx, jxy, jxz], [jxy, jyy, jyz], [jxz, jyz, jzz]])


@ti.kernel
def step_insects_coupled(state: ti.types.ndarray(), wb: ti.types.ndarray(), diag: ti.types.ndarray(),
                         species_id: ti.types.ndarray(), free: ti.types.ndarray(),
                         body: ti.types.ndarray(), pair: ti.types.ndarray(), coeff: ti.types.ndarray(),
                         elem: ti.types.ndarray(), air: ti.types.ndarray(), external: ti.types.ndarray(),
                         inflow: ti.types.ndarray(), variant: ti.i32, model: ti.i32, gravity: ti.f64,
                         rich: ti.template(), stride: ti.i32, terms: ti.i32, rescale: ti.template()):
    """Advance all insects by one control interval with the coupled dynamics (module doc).

    Arrays as in `step.step_insects`: state (N, 13), wb (N, 2, 10), diag (N, 21),
    species_id (N,), free (N,) (0 holds the body still: forces and powers still computed),
    the species table (kernels/layout.py), air (N, 15) each insect's wind, its gradient and
    its rate at the interval's start (world; layout.AIR_*; module doc), external (N, 6) force (world,
    N) and torque (body, N m), inflow (N, 3) the induced velocity of the air at the stroke disk
    (body coordinates, m/s; read and advanced when `terms` has FLOW_INDUCED). variant 0 fourier /
    1 cosine; model 0 qs, 1 qs_am, 2 full, 3 qsm; rich: model == 3, the compile-time flag of
    kernels/aero.py. stride: slots per insect of the outer loop (backend.BackendConfig.loop_stride;
    1 on the GPU). terms: flight dynamics v3's flow terms, layout.FLOW_* bits (0: v2). rescale:
    invert the Schur complements rescaled (factor_blocks; Simulator.advance's rerun).
    """
    for slot in range(state.shape[0] * stride):  # one insect per stride slots (backend.CPU_MIN_BLOCK)
        if slot % stride != 0:
            continue
        i = slot // stride
        sid = species_id[i]
        dt = body[sid, L.DT]
        dt_phase = state_io.phase_time_step(body, sid)
        steps = ti.cast(body[sid, L.STEPS], ti.i32)
        n_pairs = ti.cast(body[sid, L.N_PAIRS], ti.i32)
        m_b = body[sid, L.MASS_BODY]
        i_b = ti.Matrix([[body[sid, L.IBXX], body[sid, L.IBXY], body[sid, L.IBXZ]],
                         [body[sid, L.IBXY], body[sid, L.IBYY], body[sid, L.IBYZ]],
                         [body[sid, L.IBXZ], body[sid, L.IBYZ], body[sid, L.IBZZ]]])
        tau, gamma, latches = body[sid, L.TAU], body[sid, L.GAMMA], body[sid, L.LATCHES]
        rho = body[sid, L.RHO]
        impulse = (terms & L.FLOW_IMPULSE) != 0 and model >= aero.QS_AM
        body_cds = ti.Vector([0.0, 0.0, 0.0])
        if (terms & L.FLOW_BODY_DRAG) != 0:
            body_cds = ti.Vector([body[sid, L.BODY_CDS_X], body[sid, L.BODY_CDS_Y], body[sid, L.BODY_CDS_Z]])
        induced = (terms & L.FLOW_INDUCED) != 0 and body[sid, L.INFLOW_ON] > 0.5
        disk_r = body[sid, L.DISK_RADIUS]
        ind = state_io.vec3(inflow, i, 0)
        disk_phi = 0.0  # the stroke amplitude of the disk (rad) and its wingbeat frequency (Hz),
        disk_f = 0.0  # kept with the poses
        c_pa, c_d0, c_r, c_am = body[sid, L.C_PA], body[sid, L.C_D0], body[sid, L.C_R], body[sid, L.C_AM]
        qsm_c = aero.qsm_coefficients(body, sid)
        v_soft = body[sid, L.QSM_V_SOFT]
        damp = aero.damping_coefficients(rich, c_pa, c_d0, qsm_c)
        # the added-mass coefficients of the body's own acceleration, normal and tangential
        am_normal = c_am
        am_tangential = 0.0
        if ti.static(rich):
            am_normal = qsm_c[L.QSM_AM_ACC]
            am_tangential = qsm_c[L.QSM_AM_TAN]
        pos = state_io.vec3(state, i, L.PX)
        vel = state_io.vec3(state, i, L.VX)
        q = state_io.quat(state, i)
        w = state_io.vec3(state, i, L.WX)
        sides = state_io.load_sides(wb, i)
        pos0 = pos  # where the air was sampled
        air_u0 = state_io.vec3(air, i, L.AIR_U)
        air_g = state_io.air_gradient(air, i)
        air_rate = state_io.vec3(air, i, L.AIR_RATE)
        g_w = ti.Vector([0.0, 0.0, -ti.cast(gravity, float)])  # in the backend's precision
        f_ext = state_io.vec3(external, i, 0)
        t_ext = state_io.vec3(external, i, 3)
        eye = ti.Matrix.identity(float, 3)
        gdt = ROS2_GAMMA * dt
        mean_f = ti.Vector([0.0, 0.0, 0.0])
        mean_t = ti.Vector([0.0, 0.0, 0.0])
        mean_p = ti.Vector([0.0, 0.0, 0.0])
        acc = ti.Vector([0.0, 0.0, 0.0])
        wdot = ti.Vector([0.0, 0.0, 0.0])
        f_world = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        # the wings' poses at a substep's end (its second stage) are those at the next one's start:
        # kept here, row 2 * side + pair, the 5x3 pose flattened row by row
        poses = ti.Matrix.zero(float, 2 * MAX_PAIRS, 15)
        # and so is the mass matrix, which depends on the wings' poses alone (body coordinates)
        mc_11 = eye
        mc_12 = eye
        mc_21 = eye
        mc_22 = eye
        for substep in range(steps):
            sides_next = sides
            for sd in ti.static(range(2)):
                side_state = ti.Vector([sides[sd, j] for j in ti.static(range(wingbeat.N_WB_STATE))])
                side_state = wingbeat.advance_side(side_state, dt_phase, tau, gamma, latches, variant)
                for j in ti.static(range(wingbeat.N_WB_STATE)):
                    sides_next[sd, j] = side_state[j]
            # stage values and what stage 1 hands to stage 2
            vel_s = vel
            q_s = q
            w_s = w
            rot1 = ti.Matrix.identity(float, 3)
            m1_11 = eye
            m1_12 = eye
            m1_21 = eye
            m1_22 = eye
            w_11 = eye
            w_12 = eye
            w_21 = eye
            w_22 = eye
            w_inv11 = eye
            w_inv_s = eye
            k1_v = ti.Vector([0.0, 0.0, 0.0])
            k1_w = ti.Vector([0.0, 0.0, 0.0])
            k1_q = ti.Vector([0.0, 0.0, 0.0, 0.0])
            k2_v = ti.Vector([0.0, 0.0, 0.0])
            k2_w = ti.Vector([0.0, 0.0, 0.0])
            k2_q = ti.Vector([0.0, 0.0, 0.0, 0.0])
            ind_s = ind
            k1_ind = ti.Vector([0.0, 0.0, 0.0])
            k2_ind = ti.Vector([0.0, 0.0, 0.0])
            for stage in range(2):
                if stage == 1:
                    vel_s = vel + dt * k1_v
                    q_s = frames.normalised(q + dt * k1_q)
                    w_s = w + dt * k1_w
                    ind_s = ind + dt * k1_ind
                rot = frames.quat_to_matrix(q_s)
                # the air at the stage's time and centre of mass (the position's Euler predictor at
                # stage 2; a tethered insect, whose position stays, is carried through the air at its
                # velocity), its gradient in body coordinates and its rate along the body's path
                pos_s = pos + (dt * stage) * vel
                if free[i] == 0:
                    pos_s = pos0 + ((substep + stage) * dt) * vel
                wind_w = air_u0 + air_g @ (pos_s - pos0) + ((substep + stage) * dt) * air_rate
                g_air = rot.transpose() @ air_g @ rot
                air_acc = rot.transpose() @ (air_rate + air_g @ vel_s)
                u_free = rot.transpose() @ (wind_w - vel_s)  # the undisturbed air, body coordinates
                u_air_b = u_free
                if induced:
                    u_air_b = u_free + ind_s
                g_b = rot.transpose() @ g_w
                m11 = m_b * eye
                m12 = ti.Matrix.zero(float, 3, 3)
                m21 = ti.Matrix.zero(float, 3, 3)
                m22 = i_b
                d11 = ti.Matrix.zero(float, 3, 3)
                d12 = ti.Matrix.zero(float, 3, 3)
                d21 = ti.Matrix.zero(float, 3, 3)
                d22 = ti.Matrix.zero(float, 3, 3)
                f_gen = m_b * g_b + rot.transpose() @ f_ext
                t_gen = t_ext - w_s.cross(i_b @ w_s)
                f_aero = ti.Vector([0.0, 0.0, 0.0])
                t_aero = ti.Vector([0.0, 0.0, 0.0])
                p_aero = 0.0
                p_inertial = 0.0
                p_total = 0.0
                fresh = stage == 1 or substep == 0  # else poses and M are the last substep's second stage's
                if fresh:
                    disk_phi = 0.0
                    disk_f = 0.0
                for sd in range(2):  # a loop, not unrolled: one copy of the wing code
                    side64 = ti.Vector.zero(ti.f64, wingbeat.N_WB_STATE)
                    for j in ti.static(range(wingbeat.N_WB_STATE)):
                        side64[j] = sides[sd, j] if stage == 0 else sides_next[sd, j]
                    side_state = wingbeat.pose_state(side64)
                    prof = ti.Vector.zero(float, 5)
                    off = ti.Matrix.zero(float, 3, 3)
                    if fresh:
                        prof = wingbeat.command_profile(side_state, tau, gamma, latches, variant)
                        off = wingbeat.bias_profile(side_state, tau, gamma, latches, variant)
                        disk_phi += 0.5 * prof[0]
                        disk_f += 0.5 * prof[3]
                    mirror = 1.0 - 2.0 * sd
                    for p in range(n_pairs):
                        row = 2 * sd + p
                        wf = ti.Matrix.zero(float, 5, 3)
                        if fresh:
                            wf = wing_pose(body, pair, coeff, sid, p, sd, prof, off,
                                           side_state[wingbeat.PHASE], variant)
                            for a in ti.static(range(5)):
                                for b in ti.static(range(3)):
                                    poses[row, 3 * a + b] = wf[a, b]
                        else:
                            for a in ti.static(range(5)):
                                for b in ti.static(range(3)):
                                    wf[a, b] = poses[row, 3 * a + b]
                        t_ax = ti.Vector([wf[0, 0], wf[0, 1], wf[0, 2]])
                        s_ax = ti.Vector([wf[1, 0], wf[1, 1], wf[1, 2]])
                        n_ax = ti.Vector([wf[2, 0], wf[2, 1], wf[2, 2]])
                        w_w = ti.Vector([wf[3, 0], wf[3, 1], wf[3, 2]])
                        wd_w = ti.Vector([wf[4, 0], wf[4, 1], wf[4, 2]])
                        hinge = ti.Vector([pair[sid, p, L.HX], mirror * pair[sid, p, L.HY],
                                           pair[sid, p, L.HZ]])
                        # the wing as a rigid body in prescribed motion relative to the body
                        m_w = pair[sid, p, L.WMASS]
                        omega = w_s + w_w  # the wing's angular velocity (body coordinates)
                        wing_power = 0.0
                        if m_w > 0.0:
                            lc = pair[sid, p, L.WCX] * t_ax + pair[sid, p, L.WCY] * s_ax \
                                + pair[sid, p, L.WCZ] * n_ax
                            r_w = hinge + lc
                            to_body = ti.Matrix.cols([t_ax, s_ax, n_ax])
                            j_b = to_body @ wing_inertia_tensor(pair, sid, p) @ to_body.transpose()
                            w_lc = w_w.cross(lc)
                            a_known = w_s.cross(w_s.cross(r_w)) + 2.0 * w_s.cross(w_lc) \
                                + wd_w.cross(lc) + w_w.cross(w_lc)
                            omega_dot0 = wd_w + w_s.cross(w_w)
                            sk = frames.skew(r_w)
                            if fresh:
                                m11 += m_w * eye
                                m12 -= m_w * sk
                                m21 += m_w * sk
                                m22 += j_b - m_w * (sk @ sk)
                            load = m_w * (g_b - a_known)
                            f_gen += load
                            t_gen += r_w.cross(load) - j_b @ omega_dot0 - omega.cross(j_b @ omega)
                            j_h = j_b + m_w * (lc.dot(lc) * eye - lc.outer_product(lc))
                            wing_power = w_w.dot(j_h @ wd_w + w_w.cross(j_h @ w_w))
                            p_inertial += wing_power
                        # Every element's kinematics is affine in its place (x_mid, r) on the
                        # wing: lever = x t + r s, v = v0 + Omega x lever, and so are its normal
                        # and chordwise accelerations; each is (value at the hinge, d/dx, d/dr).
                        w_span = omega.dot(s_ax)
                        wd_span = wd_w.dot(s_ax)
                        n_dot = omega.cross(n_ax)
                        t_dot = omega.cross(t_ax)
                        # relative to the air, which moves over the wing at the centre of mass's air + g_air p
                        v0 = -u_air_b + w_s.cross(hinge) - g_air @ hinge
                        v_x = omega.cross(t_ax) - g_air @ t_ax
                        v_r = omega.cross(s_ax) - g_air @ s_ax
                        a0 = w_s.cross(w_s.cross(hinge)) - air_acc - g_air @ w_s.cross(hinge)
                        a_x = w_s.cross(w_s.cross(t_ax)) + 2.0 * w_s.cross(w_w.cross(t_ax)) \
                            + wd_w.cross(t_ax) + w_w.cross(w_w.cross(t_ax)) - g_air @ omega.cross(t_ax)
                        a_r = w_s.cross(w_s.cross(s_ax)) + 2.0 * w_s.cross(w_w.cross(s_ax)) \
                            + wd_w.cross(s_ax) + w_w.cross(w_w.cross(s_ax)) - g_air @ omega.cross(s_ax)
                        vn = ti.Vector([v0.dot(n_ax), v_x.dot(n_ax), v_r.dot(n_ax)])
                        vt = ti.Vector([v0.dot(t_ax), v_x.dot(t_ax), v_r.dot(t_ax)])
                        vnd = ti.Vector([v0.dot(n_dot), v_x.dot(n_dot), v_r.dot(n_dot)])
                        an = ti.Vector([a0.dot(n_ax), a_x.dot(n_ax), a_r.dot(n_ax)]) + vnd
                        at = ti.Vector([a0.dot(t_ax), a_x.dot(t_ax), a_r.dot(t_ax)]) \
                            + ti.Vector([v0.dot(t_dot), v_x.dot(t_dot), v_r.dot(t_dot)])
                        # sums over the elements: force (n, t), its first moments in x and r,
                        # and the damping Jacobian's moments (2x2 in (n, t)): 1, x, r, xx, xr, rr
                        f_nt = ti.Vector([0.0, 0.0])
                        m_x = ti.Vector([0.0, 0.0])
                        m_r = ti.Vector([0.0, 0.0])
                        j0 = ti.Matrix.zero(float, 2, 2)
                        jx = ti.Matrix.zero(float, 2, 2)
                        jr = ti.Matrix.zero(float, 2, 2)
                        jxx = ti.Matrix.zero(float, 2, 2)
                        jxr = ti.Matrix.zero(float, 2, 2)
                        jrr = ti.Matrix.zero(float, 2, 2)
                        elements = ti.cast(pair[sid, p, L.N_ELEMS], ti.i32)
                        for k in range(elements):
                            chord = elem[sid, p, k, L.ECHORD]
                            dr = elem[sid, p, k, L.EDR]
                            x_mid = elem[sid, p, k, L.EXMID]
                            r_el = elem[sid, p, k, L.ER]
                            v_n = vn[0] + x_mid * vn[1] + r_el * vn[2]
                            v_t = vt[0] + x_mid * vt[1] + r_el * vt[2]
                            vn_dot = vnd[0] + x_mid * vnd[1] + r_el * vnd[2]
                            a_n = an[0] + x_mid * an[1] + r_el * an[2]
                            a_t = at[0] + x_mid * at[1] + r_el * at[2]
                            f = aero.element_force_nt(rich, model, v_n, v_t, a_n, vn_dot, wd_span, a_t,
                                                      w_span, chord, x_mid, elem[sid, p, k, L.EXLE], dr, rho,
                                                      c_pa, c_d0, c_r, c_am, qsm_c, v_soft)
                            f_nt += f
                            m_x += x_mid * f
                            m_r += r_el * f
                            if stage == 0:  # W is formed at the first stage only
                                jv = aero.qs_velocity_jacobian_nt(v_n, v_t, damp[0], damp[1], chord, dr, rho)
                                j0 += jv
                                jx += x_mid * jv
                                jr += r_el * jv
                                jxx += (x_mid * x_mid) * jv
                                jxr += (x_mid * r_el) * jv
                                jrr += (r_el * r_el) * jv
                        # back to body coordinates: f = f_n n + f_t t at p = hinge + x t + r s
                        f = f_nt[0] * n_ax + f_nt[1] * t_ax
                        tq = hinge.cross(f) + m_x[0] * t_ax.cross(n_ax) + m_r[0] * s_ax.cross(n_ax) \
                            + m_r[1] * s_ax.cross(t_ax)
                        if impulse:
                            imp = impulse_added_mass(am_normal * 0.25 * PI * rho, pair, sid, p, vn, hinge,
                                                     t_ax, s_ax, n_dot, w_w)
                            f += ti.Vector([imp[0, 0], imp[0, 1], imp[0, 2]])
                            tq += ti.Vector([imp[1, 0], imp[1, 1], imp[1, 2]])
                            wing_power += imp[2, 0]
                            p_aero += imp[2, 0]
                        f_gen += f
                        t_gen += tq
                        f_aero += f
                        t_aero += tq
                        # the power against the wing's motion relative to the body, -sum f.(w_w x lever)
                        wt = w_w.cross(t_ax)
                        ws = w_w.cross(s_ax)
                        p_el = -(m_x[0] * wt.dot(n_ax) + m_x[1] * wt.dot(t_ax) + m_r[0] * ws.dot(n_ax)
                                 + m_r[1] * ws.dot(t_ax))
                        wing_power += p_el
                        p_aero += p_el
                        if stage == 0:
                            # D = sum of the element blocks [[J, -J [p]x], [[p]x J, -[p]x J [p]x]]
                            # with J = B j B^T, B = [n t], [p]x B = c_h + x c_t + r c_s
                            b = ti.Matrix.cols([n_ax, t_ax])
                            c_h = ti.Matrix.cols([hinge.cross(n_ax), hinge.cross(t_ax)])
                            c_t = ti.Matrix.cols([t_ax.cross(n_ax), ti.Vector([0.0, 0.0, 0.0])])
                            c_s = ti.Matrix.cols([s_ax.cross(n_ax), s_ax.cross(t_ax)])
                            left = c_h @ j0 + c_t @ jx + c_s @ jr  # sum [p]x B j
                            d11 += b @ j0 @ b.transpose()
                            d21 += left @ b.transpose()
                            d12 += b @ (j0 @ c_h.transpose() + jx @ c_t.transpose() + jr @ c_s.transpose())
                            d22 += left @ c_h.transpose() \
                                + (c_h @ jx + c_t @ jxx + c_s @ jxr) @ c_t.transpose() \
                                + (c_h @ jr + c_t @ jxr + c_s @ jrr) @ c_s.transpose()
                        if model >= aero.QS_AM and fresh:
                            # sum over the elements of k g g^T, g = (n, p x n), p = hinge + x t + r s,
                            # from the wing's added-mass moments (layout.AM0..)
                            kc = am_normal * 0.25 * PI * rho
                            s0, sx, sr = pair[sid, p, L.AM0], pair[sid, p, L.AMX], pair[sid, p, L.AMR]
                            p1 = s0 * hinge + sx * t_ax + sr * s_ax
                            p2 = s0 * hinge.outer_product(hinge) \
                                + sx * (hinge.outer_product(t_ax) + t_ax.outer_product(hinge)) \
                                + sr * (hinge.outer_product(s_ax) + s_ax.outer_product(hinge)) \
                                + pair[sid, p, L.AMXX] * t_ax.outer_product(t_ax) \
                                + pair[sid, p, L.AMRR] * s_ax.outer_product(s_ax) \
                                + pair[sid, p, L.AMXR] * (t_ax.outer_product(s_ax) + s_ax.outer_product(t_ax))
                            a11, a12, a22 = added_mass_blocks(kc, n_ax, s0, p1, p2)
                            m11 += a11
                            m12 += a12
                            m21 += a12.transpose()
                            m22 += a22
                            if ti.static(rich):  # qsm: the same with g = (t, p x t), C_am_tan
                                t11, t12, t22 = added_mass_blocks(am_tangential * 0.25 * PI * rho, t_ax, s0,
                                                                  p1, p2)
                                m11 += t11
                                m12 += t12
                                m21 += t12.transpose()
                                m22 += t22
                        p_total += wing_power
                f_wings = f_aero
                drag = body_drag(body_cds, rho, u_free)
                f_gen += drag
                f_aero += drag
                if induced:
                    k_ind = inflow_rate(f_wings, ind_s, u_free, w_s, disk_phi, disk_r, rho, disk_f,
                                        body[sid, L.F_BASE])
                    if stage == 0:
                        k1_ind = k_ind
                    else:
                        k2_ind = k_ind
                if fresh:
                    mc_11 = m11
                    mc_12 = m12
                    mc_21 = m21
                    mc_22 = m22
                else:
                    m11 = mc_11
                    m12 = mc_12
                    m21 = mc_21
                    m22 = mc_22
                if stage == 0:
                    rot1 = rot
                    m1_11 = m11
                    m1_12 = m12
                    m1_21 = m21
                    m1_22 = m22
                    w_11 = m11 - gdt * d11
                    w_12 = m12 - gdt * d12
                    w_21 = m21 - gdt * d21
                    w_22 = m22 - gdt * d22
                    w_inv11, w_inv_s = factor_blocks(w_11, w_12, w_21, w_22, rescale)
                    k1 = solve_factored(w_inv11, w_inv_s, w_12, w_21, f_gen, t_gen)
                    k1_v = rot @ ti.Vector([k1[0], k1[1], k1[2]])
                    k1_w = ti.Vector([k1[3], k1[4], k1[5]])
                    k1_q = frames.quat_rate(q, w)
                    f_world = rot @ f_aero
                    torque = t_aero
                    mean_f += f_world
                    mean_t += t_aero
                    mean_p += ti.Vector([p_aero, p_inertial, ti.max(p_total, 0.0)])
                else:
                    m_inv11, m_inv_s = factor_blocks(m11, m12, m21, m22, rescale)
                    a2 = solve_factored(m_inv11, m_inv_s, m12, m21, f_gen, t_gen)
                    z_v = rot1.transpose() @ (rot @ ti.Vector([a2[0], a2[1], a2[2]]) - 2.0 * k1_v)
                    z_w = ti.Vector([a2[3], a2[4], a2[5]]) - 2.0 * k1_w
                    k2 = solve_factored(w_inv11, w_inv_s, w_12, w_21, m1_11 @ z_v + m1_12 @ z_w,
                                        m1_21 @ z_v + m1_22 @ z_w)
                    k2_v = rot1 @ ti.Vector([k2[0], k2[1], k2[2]])
                    k2_w = ti.Vector([k2[3], k2[4], k2[5]])
                    k2_q = frames.quat_rate(q_s, w_s) - 2.0 * k1_q
            if free[i] != 0:
                vel_new = vel + dt * (1.5 * k1_v + 0.5 * k2_v)
                w_new = w + dt * (1.5 * k1_w + 0.5 * k2_w)
                pos += 0.5 * dt * (vel + vel_s)  # Heun: the position sees no W
                q = frames.normalised(q + dt * (1.5 * k1_q + 0.5 * k2_q))
                acc = (vel_new - vel) / dt
                wdot = (w_new - w) / dt
                vel = vel_new
                w = w_new
            sides = sides_next
            if induced:  # Heun, like the body's velocity; advanced tethered or free
                ind += 0.5 * dt * (k1_ind + k2_ind)
        state_io.store_body(state, i, pos, q, vel, w)
        for j in ti.static(range(3)):
            inflow[i, j] = ind[j]
        state_io.store_diag(diag, i, acc, wdot, f_world, torque, mean_f, mean_t, steps)
        for j in ti.static(range(3)):
            diag[i, L.P_AERO + j] = mean_p[j] / ti.max(steps, 1)
        state_io.store_sides(wb, i, sides)
