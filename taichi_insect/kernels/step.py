"""The simulator step: one launch advances every insect by one control interval.

Recipe per insect (parallel over insects, serial substeps inside):
  wing kinematics (Eqs 1-2) -> wing frames -> blade-element forces (Eqs 3-8)
  -> rigid-body integration (Eqs 10-11) -> wingbeat phase advance.
Every insect reads the species table at its species id and writes only its own rows,
so results do not depend on thread order or on the other insects.

Integration per substep dt (species' 1 / (f_b * substeps_per_wingbeat)):
- forces evaluated once at the start of the substep (explicit), except that the
  quasi-steady torque's dependence on the body's angular velocity is taken implicitly
  (linearised, see `implicit_damping_torque`);
- translation: x += v dt + a dt^2 / 2, v += a dt (exact for constant acceleration);
- rotation: classical RK4 of (q, omega) under the constant aerodynamic torque, with
  Euler's equations I dw/dt = tau - w x (I w) in body axes, q renormalised.
Body accelerations are not fed back into the added-mass term (the body is much heavier
than the air the wings carry); the wind is each insect's air velocity at its centre of mass at
the interval's start (layout.AIR_U), uniform over the body and held over the interval.
"""

import taichi as ti

from taichi_insect.kernels import aero, frames, state_io, wingbeat
from taichi_insect.kernels import layout as L

GRAVITY = 9.80665


@ti.func
def euler_rhs(x, torque, inertia):
    """d/dt of x = (quaternion w,x,y,z; body angular velocity): vec7 (Euler, Eq 10)."""
    q = ti.Vector([x[0], x[1], x[2], x[3]])
    w = ti.Vector([x[4], x[5], x[6]])
    dq = frames.quat_rate(q, w)
    iw = inertia * w
    dw = (torque - w.cross(iw)) / inertia
    return ti.Vector([dq[0], dq[1], dq[2], dq[3], dw[0], dw[1], dw[2]])


@ti.func
def rotate_rk4(x, torque, inertia, dt):
    """One classical RK4 step of (q, omega) under constant torque; q renormalised: vec7."""
    k1 = euler_rhs(x, torque, inertia)
    k2 = euler_rhs(x + 0.5 * dt * k1, torque, inertia)
    k3 = euler_rhs(x + 0.5 * dt * k2, torque, inertia)
    k4 = euler_rhs(x + dt * k3, torque, inertia)
    xn = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    norm = ti.sqrt(xn[0] * xn[0] + xn[1] * xn[1] + xn[2] * xn[2] + xn[3] * xn[3])
    for j in ti.static(range(4)):
        xn[j] /= norm
    return xn


@ti.func
def implicit_damping_torque(x, torque, t_ext, jac, inertia, dt):
    """Aerodynamic torque with its rotational damping taken implicitly (linearised).

    Solves (I - dt J) dw = dt (tau + tau_ext - w x I w) with J = d tau / d w, and returns
    tau + J dw: the torque the step would see at its end. With J = 0 this is tau itself,
    so torque-free motion keeps RK4's accuracy; with strong damping (light bodies with
    large wings, like the Morpho) the step stays stable at any dt.
    """
    w = ti.Vector([x[4], x[5], x[6]])
    lhs = ti.Matrix([[inertia[0], 0.0, 0.0], [0.0, inertia[1], 0.0], [0.0, 0.0, inertia[2]]]) - dt * jac
    rhs = dt * (torque + t_ext - w.cross(inertia * w))
    return torque + jac @ (lhs.inverse() @ rhs)


@ti.func
def wing_loads(body: ti.template(), pair: ti.template(), coeff: ti.template(), elem: ti.template(),
               sid, p, side, prof, off, phase, omega_b, u_air_b,
               variant, model, elements, rich: ti.template()):
    """Loads of one wing (body frame, about the centre of mass): 5x3 matrix.

    Row 0: force (N); row 1: torque (N m); rows 2-4: d torque / d omega_body (N m s) of
    the quasi-steady terms, used to treat aerodynamic rotational damping implicitly.
    """
    scaled = ti.Vector([body[sid, L.SCALED0], body[sid, L.SCALED0 + 1], body[sid, L.SCALED0 + 2]])
    ang = wingbeat.wing_angles(coeff, sid, p, scaled, body[sid, L.AMP_B], prof, off, phase, variant)
    a = ti.Vector([ang[0, 0], ang[0, 1], ang[0, 2]])
    r = ti.Vector([ang[1, 0], ang[1, 1], ang[1, 2]])
    c = ti.Vector([ang[2, 0], ang[2, 1], ang[2, 2]])
    plane = ti.Vector([off[0, 1], off[1, 1], off[2, 1]])
    wf = frames.wing_frame(a, r, c, pair[sid, p, L.ETA0], side, plane)
    t_ax = ti.Vector([wf[0, 0], wf[0, 1], wf[0, 2]])
    s_ax = ti.Vector([wf[1, 0], wf[1, 1], wf[1, 2]])
    n_ax = ti.Vector([wf[2, 0], wf[2, 1], wf[2, 2]])
    w_w = ti.Vector([wf[3, 0], wf[3, 1], wf[3, 2]])
    wd_w = ti.Vector([wf[4, 0], wf[4, 1], wf[4, 2]])
    mirror = 1.0 - 2.0 * side
    hinge = ti.Vector([pair[sid, p, L.HX], mirror * pair[sid, p, L.HY], pair[sid, p, L.HZ]])
    w_span = (w_w + omega_b).dot(s_ax)
    n_dot = w_w.cross(n_ax)
    rho = body[sid, L.RHO]
    t_dot = w_w.cross(t_ax)
    wd_span = wd_w.dot(s_ax)
    c_pa, c_d0, c_r, c_am = body[sid, L.C_PA], body[sid, L.C_D0], body[sid, L.C_R], body[sid, L.C_AM]
    q = aero.qsm_coefficients(body, sid)
    damp = aero.damping_coefficients(rich, c_pa, c_d0, q)
    force = ti.Vector([0.0, 0.0, 0.0])
    torque = ti.Vector([0.0, 0.0, 0.0])
    jac = ti.Matrix.zero(float, 3, 3)
    for k in range(elements):
        x_mid = elem[sid, p, k, L.EXMID]
        chord = elem[sid, p, k, L.ECHORD]
        dr = elem[sid, p, k, L.EDR]
        lever = x_mid * t_ax + elem[sid, p, k, L.ER] * s_ax
        pos = hinge + lever
        v = -u_air_b + omega_b.cross(pos) + w_w.cross(lever)
        acc_rel = wd_w.cross(lever) + w_w.cross(w_w.cross(lever))
        vn_dot = v.dot(n_dot)
        a_n = acc_rel.dot(n_ax) + vn_dot
        a_t = acc_rel.dot(t_ax) + v.dot(t_dot)
        f = aero.element_force(rich, model, v, a_n, vn_dot, wd_span, a_t, w_span, t_ax, n_ax, chord, x_mid,
                               elem[sid, p, k, L.EXLE], dr, rho, c_pa, c_d0, c_r, c_am, q,
                               body[sid, L.QSM_V_SOFT])
        force += f
        torque += pos.cross(f)
        jac += aero.qs_torque_jacobian(v, pos, t_ax, n_ax, damp[0], damp[1], chord, dr, rho)
    out = ti.Matrix.zero(float, 5, 3)
    for j in ti.static(range(3)):
        out[0, j] = force[j]
        out[1, j] = torque[j]
        for r in ti.static(range(3)):
            out[2 + r, j] = jac[r, j]
    return out


@ti.kernel
def step_insects(state: ti.types.ndarray(), wb: ti.types.ndarray(), diag: ti.types.ndarray(),
                 species_id: ti.types.ndarray(), free: ti.types.ndarray(),
                 body: ti.types.ndarray(), pair: ti.types.ndarray(), coeff: ti.types.ndarray(),
                 elem: ti.types.ndarray(), air: ti.types.ndarray(), external: ti.types.ndarray(),
                 variant: ti.i32, model: ti.i32, gravity: ti.f64, rich: ti.template(),
                 stride: ti.i32):
    """Advance all insects by one control interval (species' STEPS substeps).

    state: (N, 13) position (world m), quaternion (w,x,y,z) body->world, velocity (world
    m/s), angular velocity (body rad/s). wb: (N, 2, 10) wingbeat state per side (left,
    right). diag: (N, 18) see layout. species_id: (N,) int32. free: (N,) int32, 0 holds
    the body tethered (forces still computed). air: (N, 15) world (layout.AIR_*; this step
    reads the velocity columns only, m/s). Species table: see
    layout. external: (N, 6) extra force (world, N) and torque (body, N m) held constant
    (perturbations, tests). variant: 0 fourier, 1 cosine kinematics. model: 0 qs,
    1 qs_am, 2 full, 3 qsm; rich: model == 3, the compile-time flag of kernels/aero.py.
    stride: slots per insect of the outer loop (backend.BackendConfig.loop_stride; 1 on the GPU).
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
        mass = body[sid, L.MASS]
        inertia = ti.Vector([body[sid, L.IXX], body[sid, L.IYY], body[sid, L.IZZ]])
        tau, gamma, latches = body[sid, L.TAU], body[sid, L.GAMMA], body[sid, L.LATCHES]
        pos = state_io.vec3(state, i, L.PX)
        vel = state_io.vec3(state, i, L.VX)
        # rotational state x = (q_w, q_x, q_y, q_z, w_x, w_y, w_z)
        q0 = state_io.quat(state, i)
        w0 = state_io.vec3(state, i, L.WX)
        x = ti.Vector([q0[0], q0[1], q0[2], q0[3], w0[0], w0[1], w0[2]])
        sides = state_io.load_sides(wb, i)
        wind_w = state_io.vec3(air, i, L.AIR_U)
        g = ti.Vector([0.0, 0.0, -gravity])
        f_ext = state_io.vec3(external, i, 0)
        t_ext = state_io.vec3(external, i, 3)
        mean_f = ti.Vector([0.0, 0.0, 0.0])
        mean_t = ti.Vector([0.0, 0.0, 0.0])
        acc = ti.Vector([0.0, 0.0, 0.0])
        wdot = ti.Vector([0.0, 0.0, 0.0])
        f_world = ti.Vector([0.0, 0.0, 0.0])
        torque = ti.Vector([0.0, 0.0, 0.0])
        for _ in range(steps):
            rot = frames.quat_to_matrix(ti.Vector([x[0], x[1], x[2], x[3]]))
            w = ti.Vector([x[4], x[5], x[6]])
            u_air_b = rot.transpose() @ (wind_w - vel)
            f_body = ti.Vector([0.0, 0.0, 0.0])
            torque = ti.Vector([0.0, 0.0, 0.0])
            jac = ti.Matrix.zero(float, 3, 3)
            for sd in ti.static(range(2)):
                side_state = wingbeat.pose_state(ti.Vector([sides[sd, j] for j in
                                                            ti.static(range(wingbeat.N_WB_STATE))]))
                prof = wingbeat.command_profile(side_state, tau, gamma, latches, variant)
                off = wingbeat.bias_profile(side_state, tau, gamma, latches, variant)
                for p in range(n_pairs):
                    elements = ti.cast(pair[sid, p, L.N_ELEMS], ti.i32)
                    loads = wing_loads(body, pair, coeff, elem, sid, p, sd, prof, off,
                                       side_state[wingbeat.PHASE], w, u_air_b, variant, model,
                                       elements, rich)
                    f_body += ti.Vector([loads[0, 0], loads[0, 1], loads[0, 2]])
                    torque += ti.Vector([loads[1, 0], loads[1, 1], loads[1, 2]])
                    for r in ti.static(range(3)):
                        for j in ti.static(range(3)):
                            jac[r, j] += loads[2 + r, j]
            f_world = rot @ f_body
            mean_f += f_world
            mean_t += torque
            if free[i] != 0:
                acc = (f_world + f_ext) / mass + g
                pos += vel * dt + 0.5 * acc * dt * dt
                vel += acc * dt
                t_eff = implicit_damping_torque(x, torque, t_ext, jac, inertia, dt)
                dx = euler_rhs(x, t_eff + t_ext, inertia)
                wdot = ti.Vector([dx[4], dx[5], dx[6]])
                x = rotate_rk4(x, t_eff + t_ext, inertia, dt)
            for sd in ti.static(range(2)):
                side_state = ti.Vector([sides[sd, j] for j in ti.static(range(wingbeat.N_WB_STATE))])
                side_state = wingbeat.advance_side(side_state, dt_phase, tau, gamma, latches, variant)
                for j in ti.static(range(wingbeat.N_WB_STATE)):
                    sides[sd, j] = side_state[j]
        state_io.store_body(state, i, pos, ti.Vector([x[0], x[1], x[2], x[3]]), vel,
                            ti.Vector([x[4], x[5], x[6]]))
        state_io.store_diag(diag, i, acc, wdot, f_world, torque, mean_f, mean_t, steps)
        state_io.store_sides(wb, i, sides)
