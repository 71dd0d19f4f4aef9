"""Blade-element aerodynamics of one wing element (Lu et al. Eqs 3-7) as Taichi functions.

For an element of chord c and width dr whose half-chord point moves through the air at
v (relative velocity, body coordinates), with wing axes t (chordwise, toward the leading
edge), s (span) and n (normal):
- v_n = v.n, v_t = v.t, V = |v projected on the chord-normal plane|, alpha = atan(|v_n|/|v_t|).
- Quasi-steady lift and drag (Eqs 3-4: C_l = C_Pa sin a cos a, C_d = C_Pa sin^2 a + C_D0),
  drag opposing the motion, lift perpendicular to it in the chord-normal plane on the
  side opposing v_n. Summed, this is exactly a normal force (C_Pa + C_D0) q sin(a)
  against v_n plus a chordwise force C_D0 q cos(a) against v_t, q = 1/2 rho c V^2 dr:
      F_qs = -1/2 rho c dr V [ (C_Pa + C_D0) v_n n + C_D0 v_t t ].
- Added mass (Eq 6, Sedov flat plate): F_am = -C_am (pi/4) rho c^2 dr a_n n with a_n the
  SIGNED rate of change of the normal velocity (the printed |.| drops the sign); C_am = 1
  is the potential-flow value, a species may carry a fitted one (see fit-aero).
- Rotational circulation (Eq 7; Sane & Dickinson 2002): circulation C_r w_s c^2 from the
  wing's angular velocity w_s about its span axis, its force rho V Gamma acting along the
  wing normal: F_rot = -C_r rho c^2 dr w_s V n, with V the same chord-normal-plane speed
  that multiplies v_n in the quasi-steady normal force (Sane & Dickinson 2002 take the
  translational speed and the wing normal; QSM-insects, adaptive-cfd/QSM-insects
  qsm_class.py, uses rho C_rot |u| w_y e_z alike). Pitching the leading edge up (w_s < 0
  in the right-handed wing frame) adds to the force along +n, pitching down subtracts,
  whichever edge leads. The former form, the normal projection of a Kutta-Joukowski force
  perpendicular to v (V cos(alpha) = v_t), vanishes when the wing flips while moving
  broadside at the stroke reversals, exactly where the CFD shows the largest rotational
  forces (bumblebee CFD, held-out wingbeat: `full` 0.41 with v_t, 0.35 with V). The term
  is continuous in v, and mirror-symmetric wings give exactly mirrored forces.

All of these forces lie in the chord-normal plane, so the kernels compute them as two
components (f.n, f.t) from v.n and v.t (`element_force_nt`); the float64 reference
(physics/reference.py) keeps the terms per unit coefficient, in three dimensions, for fitting.

Model `qsm` (model id 3, taichi_insect/physics/qsm.py: the terms, their sources and bounds) is a
richer force linear in 15 coefficients; `element_force_nt` (the coupled step's) and
`element_force` (the rigid step's, in body coordinates) evaluate either model for one element.
Fitting uses the float64 NumPy twin `qsm.element_terms`.
"""

import taichi as ti

from taichi_insect.kernels import frames
from taichi_insect.kernels import layout as L

QS, QS_AM, FULL, QSM = 0, 1, 2, 3
MODELS = {"qs": QS, "qs_am": QS_AM, "full": FULL, "qsm": QSM}
PI = 3.141592653589793


@ti.func
def paper_force_nt(model, v_n, v_t, a_n, w_span, chord, dr, rho, c_pa, c_d0, c_r, c_am):
    """Element force of a paper variant (qs, qs_am: + c_am x added mass, full: + rotational
    circulation) as its components along the wing normal and chord: vec2 (f.n, f.t), N.
    Every term lies in the chord-normal plane (module doc)."""
    speed = ti.sqrt(v_n * v_n + v_t * v_t)
    q = -0.5 * rho * chord * dr * speed
    f_n = (c_pa + c_d0) * q * v_n
    f_t = c_d0 * q * v_t
    if model >= QS_AM:
        f_n += c_am * (-0.25 * PI * rho * chord * chord * dr * a_n)
    if model >= FULL:
        f_n += c_r * (-rho * chord * chord * dr * w_span * speed)
    return ti.Vector([f_n, f_t])


@ti.func
def qs_velocity_jacobian_nt(v_n, v_t, c_pa, c_d0, chord, dr, rho):
    """d F_qs / d v of one element in the chord-normal plane: 2x2, rows and columns (n, t),
    N s/m. F_qs = -k V M v with k = rho c dr / 2, M = diag(C_Pa + C_D0, C_D0) and V the
    speed in that plane, so dF/dv = -k [ (M v) v^T / V + V M ]; the 3x3 Jacobian is
    B J B^T with B = [n t] (F depends on v only through v.n and v.t)."""
    speed = ti.sqrt(v_n * v_n + v_t * v_t)
    out = ti.Matrix.zero(float, 2, 2)
    if speed > 0.0:
        k = 0.5 * rho * chord * dr
        a_n = c_pa + c_d0
        m_v = ti.Vector([a_n * v_n, c_d0 * v_t])
        p_v = ti.Vector([v_n, v_t])
        out = -k * (m_v.outer_product(p_v) / speed + speed * ti.Matrix([[a_n, 0.0], [0.0, c_d0]]))
    return out


@ti.func
def qs_velocity_jacobian(v, t, n, c_pa, c_d0, chord, dr, rho):
    """d F_qs / d v of one element (3x3, N s/m, body coordinates): B J B^T of
    `qs_velocity_jacobian_nt`, B = [n t]."""
    j = qs_velocity_jacobian_nt(v.dot(n), v.dot(t), c_pa, c_d0, chord, dr, rho)
    b = ti.Matrix.cols([n, t])
    return b @ j @ b.transpose()


@ti.func
def qs_torque_jacobian(v, pos, t, n, c_pa, c_d0, chord, dr, rho):
    """d(pos x F_qs)/d(omega_body) of one element (3x3, N m s): v depends on the body rate
    through omega x pos = -[pos]x omega, so this is -[pos]x (dF/dv) [pos]x."""
    px = frames.skew(pos)
    return -px @ qs_velocity_jacobian(v, t, n, c_pa, c_d0, chord, dr, rho) @ px


@ti.func
def qsm_coefficients(body: ti.template(), sid):
    """The species' 15 qsm coefficients (layout.QSM0..) as a vector."""
    return ti.Vector([body[sid, L.QSM0 + j] for j in ti.static(range(L.N_QSM))])


@ti.func
def qsm_force_nt(v_n, v_t, a_n, vn_dot, wd_span, a_t, w_span, chord, x_mid, x_le, dr, rho, q, v_soft):
    """Element force of the qsm model (taichi_insect/physics/qsm.py) with coefficients q, as
    its components along the wing normal and chord: vec2 (f.n, f.t), N.

    v_n, v_t: the element's velocity relative to the air along n and t; a_n: rate of change
    of v.n (a.n + v.dn/dt); vn_dot: its part v.dn/dt; wd_span: the wing's angular
    acceleration about its span axis relative to the body; a_t: rate of change of v.t;
    w_span: angular velocity about the span axis; x_mid, x_le: half chord and leading edge
    from the span axis (m); v_soft: the softening speed of the speed-change terms (m/s).
    In (n, t) components the flow direction is along = (v_n, v_t), across = (v_t, -v_n).
    """
    speed = ti.sqrt(v_n * v_n + v_t * v_t)
    f = ti.Vector([0.0, 0.0])
    m_a = -0.25 * PI * rho * chord * chord * dr
    if speed > 0.0:
        u = v_n * v_n / (speed * speed)
        b0, b1, b2 = (1.0 - u) * (1.0 - u), 2.0 * u * (1.0 - u), u * u
        k = -0.5 * rho * chord * dr
        along = ti.Vector([v_n, v_t])
        across = ti.Vector([v_t, -v_n])
        lift = (k * 2.0 * v_n * v_t / speed) * across
        drag = (k * speed) * along
        f = (q[0] * b0 + q[1] * b1 + q[2] * b2) * lift + (q[3] * b0 + q[4] * b1 + q[5] * b2) * drag
        # the change of speed's acceleration reaction along and across the flow
        soft = speed * speed + v_soft * v_soft
        rate = m_a * (v_n * a_n + v_t * a_t) / (soft * soft)
        f += (q[13] * rate * v_n * v_n) * along + (q[14] * rate * v_n * v_t) * across
    x_te = x_le - chord
    drag_moment = (x_le * x_le * ti.abs(x_le) - x_te * x_te * ti.abs(x_te)) / 3.0
    a_pacc = -x_mid * wd_span
    a_prate = w_span * v_t
    a_normal = q[8] * (a_n - vn_dot - a_pacc) + q[9] * (vn_dot - a_prate) + q[10] * a_pacc + q[11] * a_prate
    f[0] += -q[6] * rho * chord * chord * dr * w_span * speed \
        + q[7] * 0.5 * rho * dr * drag_moment * w_span * ti.abs(w_span) + m_a * a_normal
    f[1] += q[12] * m_a * a_t
    return f


@ti.func
def element_force_nt(rich: ti.template(), model, v_n, v_t, a_n, vn_dot, wd_span, a_t, w_span, chord,
                     x_mid, x_le, dr, rho, c_pa, c_d0, c_r, c_am, q, v_soft):
    """Element force as vec2 (f.n, f.t), N: qsm when `rich` (a compile-time flag: the kernels
    are built once for the paper's variants, selected at run time by `model`, and once for
    qsm, so the paper's step pays nothing for qsm), else the paper's variant `model`."""
    f = ti.Vector([0.0, 0.0])
    if ti.static(rich):
        f = qsm_force_nt(v_n, v_t, a_n, vn_dot, wd_span, a_t, w_span, chord, x_mid, x_le, dr, rho, q,
                         v_soft)
    else:
        f = paper_force_nt(model, v_n, v_t, a_n, w_span, chord, dr, rho, c_pa, c_d0, c_r, c_am)
    return f


@ti.func
def element_force(rich: ti.template(), model, v, a_n, vn_dot, wd_span, a_t, w_span, t, n, chord,
                  x_mid, x_le, dr, rho, c_pa, c_d0, c_r, c_am, q, v_soft):
    """Element force (vec3, N, body coordinates) of `element_force_nt` for a velocity v
    relative to the air (vec3) and wing axes t, n."""
    f = element_force_nt(rich, model, v.dot(n), v.dot(t), a_n, vn_dot, wd_span, a_t, w_span, chord, x_mid,
                         x_le, dr, rho, c_pa, c_d0, c_r, c_am, q, v_soft)
    return f[0] * n + f[1] * t


@ti.func
def damping_coefficients(rich: ti.template(), c_pa, c_d0, q):
    """(C_Pa, C_D0) of the paper-form Jacobian that builds the implicit damping: the paper's
    own, or for qsm the paper form with the same 0 and 90 deg drag (C_D0 = D0, C_Pa = D2 -
    D0). The implicit and Rosenbrock-W steps need only an approximate Jacobian (their order
    does not depend on it)."""
    a, b = c_pa, c_d0
    if ti.static(rich):
        a, b = ti.max(q[5] - q[3], 0.0), q[3]
    return ti.Vector([a, b])
