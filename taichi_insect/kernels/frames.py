"""Rotation helpers as Taichi functions (twin of taichi_insect/physics/frames.py).

Passive WABBIT rotation matrices, quaternions (w, x, y, z) rotating body -> world.
"""

import taichi as ti

PI = 3.141592653589793


@ti.func
def rot_x(a):
    c, s = ti.cos(a), ti.sin(a)
    return ti.Matrix([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


@ti.func
def rot_y(a):
    c, s = ti.cos(a), ti.sin(a)
    return ti.Matrix([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


@ti.func
def rot_z(a):
    c, s = ti.cos(a), ti.sin(a)
    return ti.Matrix([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@ti.func
def stroke_plane_matrix(eta0, side):
    m = rot_y(eta0)
    if side == 1:
        m = rot_x(PI) @ m
    return m


@ti.func
def wing_frame(ang, rate, acc, eta0, side, plane):
    """Body->wing matrix and the wing's angular velocity/acceleration relative to the body.

    ang, rate, acc: vec3 (stroke, deviation, rotation); plane: vec3 (value, rate, acceleration)
    of the stroke plane's inclination added to eta0, a rotation about the body's y axis that
    comes first in the chain (physics/frames.wing_angular_motion). Returns (M, omega_b,
    omega_dot_b) packed as a 3x3 matrix and two vec3 in a 5x3 matrix: rows 0-2 = M, row 3 =
    omega, row 4 = omega_dot (body coordinates).
    """
    sp = 1.0 - 2.0 * side
    p = stroke_plane_matrix(eta0 + plane[0], side)
    rs = rot_x(sp * ang[0])
    rd = rot_z(ang[1])
    m = rot_y(sp * ang[2]) @ rd @ rs @ p
    pt = p.transpose()
    e1 = ti.Vector([pt[0, 0], pt[1, 0], pt[2, 0]])
    pr = pt @ rs.transpose()
    e2 = ti.Vector([pr[0, 2], pr[1, 2], pr[2, 2]])
    prd = pr @ rd.transpose()
    e3 = ti.Vector([prd[0, 1], prd[1, 1], prd[2, 1]])
    w1 = sp * rate[0] * e1
    w2 = rate[1] * e2
    w3 = sp * rate[2] * e3
    w0 = ti.Vector([0.0, plane[1], 0.0])
    omega = w0 + w1 + w2 + w3
    omega_dot = sp * acc[0] * e1 + acc[1] * e2 + sp * acc[2] * e3 + w1.cross(w2) + (w1 + w2).cross(w3) \
        + ti.Vector([0.0, plane[2], 0.0]) + w0.cross(w1 + w2 + w3)
    out = ti.Matrix.zero(float, 5, 3)
    for r in ti.static(range(3)):
        for c in ti.static(range(3)):
            out[r, c] = m[r, c]
    for c in ti.static(range(3)):
        out[3, c] = omega[c]
        out[4, c] = omega_dot[c]
    return out


@ti.func
def quat_to_matrix(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.Matrix([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@ti.func
def quat_multiply(a, b):
    return ti.Vector([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                      a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                      a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                      a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])


@ti.func
def skew(p):
    """[p]x, the 3x3 matrix of p x (.)."""
    return ti.Matrix([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


@ti.func
def quat_rate(q, w):
    """dq/dt of a body->world quaternion for body angular velocity w: vec4."""
    return 0.5 * quat_multiply(q, ti.Vector([0.0, w[0], w[1], w[2]]))


@ti.func
def normalised(q):
    """q over its norm (a unit quaternion)."""
    return q / q.norm()
