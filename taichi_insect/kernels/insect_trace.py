"""Rays against the insects' body ellipsoids: the analytic hit, and the walk through the insects' grid.

Shared by the depth camera (other insects in each insect's image) and the third-person renderer
(the bodies it draws). A body is the ellipsoid of semi-axes (a, b, c) (body frame, m) about the
centre of mass, oriented by the body->world quaternion of its pose row (px, py, pz, qw, qx, qy, qz).

The walk (`nearest_insect`) visits the cells of one group of the insects' grid
(`taichi_insect.scenes.insect_grid`, cell arithmetic in `insect_cells`) in the order the ray
crosses them (3-D DDA), over the ray's stretch inside the box of the group's listed bodies, up to
the nearest body hit found so far. It walks the
clamped lattice the grid is built on: a point outside the grid's box belongs to the border cell it
clamps to, as an insect outside it is listed there, so the border cells reach to infinity and a
body poking out of the box is still found. Only the planes between cells change the cell; the walk
ends once the next cell starts beyond the best hit, or no plane is left ahead.
"""

import taichi as ti

from taichi_insect.kernels.insect_cells import insect_cell, insect_cell_index
from taichi_insect.kernels.raymarch import box_interval, quat_matrix
from taichi_insect.kernels.sdf_layout import BIG


@ti.func
def ray_unit_sphere(o, u):
    """(t_in, t_out) where o + t u (any non-zero u) is inside the unit sphere; t_in > t_out if never.

    Solved about the point of closest approach (no cancellation between the quadratic's terms
    when the origin is far from the sphere)."""
    a = u.dot(u)
    tc = -o.dot(u) / a
    q = o + tc * u
    h = 1.0 - q.dot(q)
    t_in = BIG
    t_out = -BIG
    if h >= 0.0:
        s = ti.sqrt(h / a)
        t_in = tc - s
        t_out = tc + s
    return t_in, t_out


@ti.func
def ray_body(o, u, m, t_lo, t_hi, pose: ti.template(), semi_axes: ti.template()):
    """First t in [t_lo, t_hi] where the ray o + t u (world m, u unit) is inside insect m's body
    ellipsoid (t_lo itself when the ray starts inside it); BIG if none. A bounding-sphere test
    (the largest semi-axis) rejects most insects before the rotation."""
    p = ti.Vector([pose[m, 0], pose[m, 1], pose[m, 2]])
    axes = ti.Vector([semi_axes[m, 0], semi_axes[m, 1], semi_axes[m, 2]])
    d = p - o
    tc = d.dot(u)
    r = axes.max()
    t = BIG
    if tc + r >= t_lo and tc - r <= t_hi and d.cross(u).norm_sqr() <= r * r:
        rot = quat_matrix(ti.Vector([pose[m, 3], pose[m, 4], pose[m, 5], pose[m, 6]]))
        t_in, t_out = ray_unit_sphere((rot.transpose() @ (-d)) / axes, (rot.transpose() @ u) / axes)
        t_in = ti.max(t_in, t_lo)
        if t_in <= t_out and t_in <= t_hi:
            t = t_in
    return t


@ti.func
def nearest_insect(o, u, n, t_lo, t_hi, pose: ti.template(), semi_axes: ti.template(),
                   grid_f: ti.template(), grid_n: ti.template(), cell_start: ti.template(),
                   cell_items: ti.template(), groups: ti.template(), group_box: ti.template()):
    """(t, m): the nearest body hit in [t_lo, t_hi] of the ray o + t u (world m, u unit) among the
    insects listed in the cells of insect n's group, n itself excepted; (t_hi, -1) if none.

    pose (N, >= 7) and semi_axes (N, 3) as in `ray_body`; grid_f, grid_n, cell_start, cell_items,
    groups: the insects' grid (`InsectGrid.args()` order); group_box (G, 6): min xyz, max xyz
    (world m) of the listed insects' bodies per group: the walk covers only the ray's stretch
    inside its group's box."""
    best_t = t_hi
    best_m = -1
    g = groups[n]
    t_in, t_out = box_interval(o, u, ti.Vector([group_box[g, 0], group_box[g, 1], group_box[g, 2]]),
                               ti.Vector([group_box[g, 3], group_box[g, 4], group_box[g, 5]]))
    t_start = ti.max(t_lo, t_in)
    t_stop = ti.min(t_hi, t_out)
    if t_start <= t_stop:
        best_t, best_m = walk_cells(o, u, n, g, t_lo, t_start, t_stop, t_hi, pose, semi_axes, grid_f, grid_n,
                                    cell_start, cell_items)
    return best_t, best_m


@ti.func
def walk_cells(o, u, n, g, t_lo, t_start, t_stop, t_hi, pose: ti.template(), semi_axes: ti.template(),
               grid_f: ti.template(), grid_n: ti.template(), cell_start: ti.template(),
               cell_items: ti.template()):
    """The walk of `nearest_insect` through group g's cells from t_start to t_stop (bodies hit in
    [t_lo, t_hi]; (t_hi, -1) if none)."""
    best_t = t_hi
    best_m = -1
    c = insect_cell(o + t_start * u, grid_f, grid_n)
    stride = ti.Vector([grid_n[1] * grid_n[2], grid_n[2], 1])
    lin = insect_cell_index(g, c, grid_n)
    inv = ti.Vector([0.0, 0.0, 0.0])
    step = ti.Vector([0, 0, 0])
    left = ti.Vector([0, 0, 0])                  # planes between cells still ahead, per axis
    t_next = ti.Vector([BIG, BIG, BIG])          # t of the next of them, per axis
    for k in ti.static(range(3)):
        if u[k] > 1e-12:
            step[k] = 1
            left[k] = grid_n[k] - 1 - c[k]
        elif u[k] < -1e-12:
            step[k] = -1
            left[k] = c[k]
        if left[k] > 0:
            inv[k] = 1.0 / u[k]
            t_next[k] = (grid_f[k] + (c[k] + ti.max(step[k], 0)) * grid_f[3 + k] - o[k]) * inv[k]
    while True:
        for item in range(cell_start[lin], cell_start[lin + 1]):
            m = cell_items[item]
            if m != n:
                t = ray_body(o, u, m, t_lo, best_t, pose, semi_axes)
                if t < best_t:
                    best_t = t
                    best_m = m
        axis = 0
        if t_next[1] < t_next[axis]:
            axis = 1
        if t_next[2] < t_next[axis]:
            axis = 2
        if t_next[axis] >= ti.min(best_t, t_stop):   # the next cell starts past the best hit, or none is left
            break
        for k in ti.static(range(3)):
            if k == axis:
                c[k] += step[k]
                lin += step[k] * stride[k]
                left[k] -= 1
                t_next[k] = BIG
                if left[k] > 0:
                    t_next[k] = (grid_f[k] + (c[k] + ti.max(step[k], 0)) * grid_f[3 + k] - o[k]) * inv[k]
    return best_t, best_m
