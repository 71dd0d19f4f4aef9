"""The fluid loads of the coupled step (kernels/coupled.py) that sum over a wing's blade elements
from its tabulated added-mass moments (layout.AM0..), and the flow terms of flight dynamics v3 on
the body and the stroke disk (physics/flow_terms.py, whose float64 twins they match): the
added-mass blocks of the mass matrix, the turning fluid impulse's load, the body's drag and the
induced flow's rate.
"""

import taichi as ti

from taichi_insect.kernels import frames
from taichi_insect.kernels import layout as L

PI = 3.141592653589793
MIN_LAG_WINGBEATS = 0.5  # physics/flow_terms.py MIN_LAG_WINGBEATS


@ti.func
def added_mass_blocks(k, axis, s0, p1, p2):
    """Blocks (11, 12, 22) of the sum over a wing's elements of k c^2 dr g g^T with
    g = (axis, p x axis), p = hinge + x t + r s, from the wing's tabulated added-mass moments:
    s0 = sum c^2 dr, p1 = sum c^2 dr p, p2 = sum c^2 dr p p^T (block 21 is 12 transposed)."""
    ax = frames.skew(axis)
    return (k * s0 * axis.outer_product(axis), k * axis.outer_product(p1.cross(axis)),
            k * (ax @ p2 @ ax.transpose()))


@ti.func
def impulse_added_mass(kc, pair: ti.template(), sid, p, vn, hinge, t_ax, s_ax, n_dot, w_w):
    """Flight dynamics v3's part of a wing's added-mass load that v2 drops: each element's fluid
    impulse k c^2 dr v_n n turns with the wing, so minus its rate of change adds
    -k c^2 dr v_n dn/dt to v2's -k c^2 dr (dv_n/dt) n (physics/flow_terms.py). With v_n affine
    in the element's place (vn: value at the hinge, d/dx, d/dr) its sums over the elements come
    from the wing's added-mass moments (layout.AM0..). kc = C_am (pi/4) rho; n_dot: dn/dt
    (body coordinates); w_w: the wing's rate relative to the body. Returns 3x3: row 0 the
    force, row 1 its moment about O (body coordinates), row 2 [0, 0] its power against the
    wing's motion relative to the body (W)."""
    s0, sx, sr = pair[sid, p, L.AM0], pair[sid, p, L.AMX], pair[sid, p, L.AMR]
    sxx, srr, sxr = pair[sid, p, L.AMXX], pair[sid, p, L.AMRR], pair[sid, p, L.AMXR]
    s_v = s0 * vn[0] + sx * vn[1] + sr * vn[2]    # sum c^2 dr v_n
    x_v = sx * vn[0] + sxx * vn[1] + sxr * vn[2]  # sum c^2 dr v_n x
    r_v = sr * vn[0] + sxr * vn[1] + srr * vn[2]  # sum c^2 dr v_n r
    lever = x_v * t_ax + r_v * s_ax
    f = -kc * s_v * n_dot
    tq = hinge.cross(f) - kc * lever.cross(n_dot)
    power = kc * n_dot.dot(w_w.cross(lever))
    return ti.Matrix.rows([f, tq, ti.Vector([power, 0.0, 0.0])])


@ti.func
def body_drag(cds, rho, u_free):
    """The body's drag (body coordinates, N) in the undisturbed air u_free (its velocity
    relative to the body): -1/2 rho |u| (C_D S_x u_x, C_D S_y u_y, C_D S_z u_z) with u the
    body's velocity through the air, acting at the centre of mass (physics/flow_terms.py)."""
    u = -u_free
    return -0.5 * rho * u.norm() * (cds * u)


@ti.func
def inflow_rate(f_wings, ind, u_free, w_body, phi, radius, rho, freq, f_base):
    """d/dt of the induced velocity at the stroke disk (body coordinates, m/s^2): momentum
    theory with the disk's apparent mass, m_app dw/dt = -F - 2 rho A |u + w| w, the lag never
    shorter than half a wingbeat at the frequency freq (Hz; at least half the baseline f_base),
    less the body's rotation (w is a fluid velocity, not fixed to the body); physics/flow_terms.py."""
    area = ti.min(phi, PI) * radius * radius
    r_eq = ti.sqrt(area / PI)
    speed = (u_free + ind).norm()
    floor = 4.0 * rho * area * speed * MIN_LAG_WINGBEATS / ti.max(freq, 0.5 * f_base)
    m_app = ti.max((8.0 / 3.0) * rho * r_eq * r_eq * r_eq, floor)
    rate = ti.Vector([0.0, 0.0, 0.0])
    if m_app > 0.0:
        rate = (-f_wings - 2.0 * rho * area * speed * ind) / m_app - w_body.cross(ind)
    return rate
