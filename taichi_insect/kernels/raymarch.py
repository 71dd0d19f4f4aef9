"""Sphere tracing of rays through the obstacle scene, with or without the uniform grid.

Shared by the depth camera, the collision query and the third-person renderer. The
scene is the obstacle table (kinds (M,) int32, params (M, N_PARAMS)), the ground plane
z = ground_z, and the grid (`taichi_insect.scenes.grid`): grid_f (6,) = min corner xyz
and cell sides xyz (m), grid_n (3,) int32 cell counts, cell_start (C + 1,) int32,
cell_items (K,) int32. `use_grid` = 0 evaluates all M obstacles at every step (the
brute-force reference), 1 only those of the current cell.

The ground is intersected analytically. A grid step is min(distance to the cell's
obstacles, distance to the cell exit along the ray + eps): obstacles not listed in a
cell lie outside it, so no surface is skipped; eps = tol / 2 carries the ray into the
next cell.
"""

import taichi as ti

from taichi_insect.kernels.sdf import sdf_obstacle
from taichi_insect.kernels.sdf_layout import BIG, GROUND, MISS


@ti.func
def quat_matrix(q):
    """Rotation matrix of the quaternion q = (w, x, y, z) (normalised here): v_world = R v_body."""
    q = q / q.norm()
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.Matrix([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@ti.func
def pose_of(pose: ti.template(), n):
    """(position vec3 m, body->world matrix) of row n of a pose array (N, >= 7):
    columns px, py, pz (world m, centre of mass), qw, qx, qy, qz."""
    p = ti.Vector([pose[n, 0], pose[n, 1], pose[n, 2]])
    q = ti.Vector([pose[n, 3], pose[n, 4], pose[n, 5], pose[n, 6]])
    return p, quat_matrix(q)


@ti.func
def box_interval(o, u, lo, hi):
    """Parameter interval (t_in, t_out) of the ray o + t u inside the box [lo, hi]."""
    t_in = -BIG
    t_out = BIG
    for k in ti.static(range(3)):
        if ti.abs(u[k]) < 1e-12:
            if o[k] < lo[k] or o[k] > hi[k]:
                t_in = BIG
        else:
            a = (lo[k] - o[k]) / u[k]
            b = (hi[k] - o[k]) / u[k]
            t_in = ti.max(t_in, ti.min(a, b))
            t_out = ti.min(t_out, ti.max(a, b))
    return t_in, t_out


@ti.func
def grid_cell(p, grid_f: ti.template(), grid_n: ti.template()):
    """Integer cell coordinates (clamped to the grid) of the world point p."""
    c = ti.Vector([0, 0, 0])
    for k in ti.static(range(3)):
        c[k] = ti.min(ti.max(ti.cast(ti.floor((p[k] - grid_f[k]) / grid_f[3 + k]), ti.i32), 0),
                      grid_n[k] - 1)
    return c


@ti.func
def candidates(p, kinds: ti.template(), params: ti.template(), m_count, cell_start: ti.template(),
               cell_items: ti.template(), grid_f: ti.template(), grid_n: ti.template(), use_grid):
    """(distance m, obstacle id) of the nearest candidate obstacle at p (BIG, MISS if none).

    Candidates: all m_count obstacles (use_grid = 0), else those listed in p's cell.
    One call site of `sdf_obstacle`, which keeps the compiled kernels small.
    """
    start = 0
    end = m_count
    if use_grid != 0:
        c = grid_cell(p, grid_f, grid_n)
        lin = (c[0] * grid_n[1] + c[1]) * grid_n[2] + c[2]
        start = cell_start[lin]
        end = cell_start[lin + 1]
    d = BIG
    oid = MISS
    for k in range(start, end):
        m = k
        if use_grid != 0:
            m = cell_items[k]
        dm = sdf_obstacle(p, kinds, params, m)
        if dm < d:
            d = dm
            oid = m
    return d, oid


@ti.func
def trace(o, u, t_min, t_max, kinds: ti.template(), params: ti.template(), m_count,
          cell_start: ti.template(), cell_items: ti.template(), grid_f: ti.template(),
          grid_n: ti.template(), use_grid, ground_z, max_steps, tol):
    """First surface along the ray o + t u (u unit, world m) for t in [t_min, t_max].

    Returns (t m, id): id an obstacle index, GROUND, or MISS with t = t_max. A ray that
    runs out of `max_steps` before converging (grazing a surface) ends where it is, with
    the nearest obstacle it last saw.
    """
    t_end = t_max
    end_id = MISS
    if o[2] <= ground_z:
        t_end = t_min
        end_id = GROUND
    elif u[2] < 0.0:
        tg = (ground_z - o[2]) / u[2]
        if tg < t_end:
            t_end = tg
            end_id = GROUND
    lo = ti.Vector([grid_f[0], grid_f[1], grid_f[2]])
    hi = lo + ti.Vector([grid_f[3] * grid_n[0], grid_f[4] * grid_n[1], grid_f[5] * grid_n[2]])
    t_in, t_out = box_interval(o, u, lo, hi)
    eps = 0.5 * tol
    t = t_min
    hit_t = t_end
    hit_id = end_id
    steps = 0
    last_id = MISS
    while steps < max_steps:
        if t >= t_end:
            break
        p = o + t * u
        d = BIG
        oid = MISS
        t_next = t_end
        inside = use_grid == 0
        if use_grid != 0:
            if t < t_in:
                t_next = ti.min(t_in, t_end)
            elif t <= t_out:
                inside = True
                c = grid_cell(p, grid_f, grid_n)
                t_exit = BIG
                for k in ti.static(range(3)):
                    if u[k] > 1e-12:
                        t_exit = ti.min(t_exit, (lo[k] + (c[k] + 1) * grid_f[3 + k] - o[k]) / u[k])
                    elif u[k] < -1e-12:
                        t_exit = ti.min(t_exit, (lo[k] + c[k] * grid_f[3 + k] - o[k]) / u[k])
                t_next = ti.min(t_exit, t_end)
        if inside:
            d, oid = candidates(p, kinds, params, m_count, cell_start, cell_items, grid_f, grid_n, use_grid)
        if d < tol:
            hit_t = t
            hit_id = oid
            break
        last_id = oid
        t += ti.max(ti.min(d, t_next - t + eps), eps)
        steps += 1
    if steps >= max_steps and t < t_end:
        hit_t = ti.min(t, t_end)
        hit_id = last_id
    return hit_t, hit_id


@ti.func
def scene_normal(p, oid, kinds: ti.template(), params: ti.template()):
    """Unit outward normal at p of obstacle oid (central differences, h = 1e-4 m)."""
    g = ti.Vector([0.0, 0.0, 0.0])
    for k in range(6):
        axis = k // 2
        sign = 1.0 - 2.0 * (k % 2)
        e = sign * ti.Vector([ti.cast(axis == 0, float), ti.cast(axis == 1, float),
                              ti.cast(axis == 2, float)])
        g += sdf_obstacle(p + 1e-4 * e, kinds, params, oid) * e
    return g / ti.max(g.norm(), 1e-30)
