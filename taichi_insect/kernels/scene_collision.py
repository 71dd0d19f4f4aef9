"""Insect bodies against the scene: contact flag, penetration depth and clearance per insect.

The body is the ellipsoid of semi-axes (a, b, c) along body x, y, z, centred on the
centre of mass. Against the ground plane it is tested exactly (the ellipsoid's lowest
point is h = sqrt((a R_zx)^2 + (b R_zy)^2 + (c R_zz)^2) below its centre). Against
obstacles it is bounded by the capsule along body x of radius r = max(b, c) and segment
half length max(a - r, 0), which contains the ellipsoid when r <= a: the capsule's gap to
an obstacle is min over the segment of (obstacle SDF - r), found by sampling the segment
and refining the best sample by ternary search (exact for convex obstacles).
"""

import taichi as ti

from taichi_insect.kernels.raymarch import grid_cell, pose_of
from taichi_insect.kernels.sdf import sdf_obstacle
from taichi_insect.kernels.sdf_layout import BIG, GROUND, MISS

SAMPLES = 5
REFINE = 16


@ti.func
def segment_gap(c, axis, half, r, kinds: ti.template(), params: ti.template(), m):
    """Minimum over the segment c + s half axis, s in [-1, 1], of SDF_m - r (m).

    SAMPLES even samples, then REFINE ternary-search steps around the best one; a
    single call site of `sdf_obstacle` keeps the kernel small.
    """
    best = BIG
    best_s = 0.0
    lo = -1.0
    hi = 1.0
    g1 = 0.0
    spacing = 2.0 / (SAMPLES - 1)
    for it in range(SAMPLES + 2 * REFINE):
        j = it - SAMPLES
        s = -1.0 + spacing * it
        if j == 0:
            lo = ti.max(best_s - spacing, -1.0)
            hi = ti.min(best_s + spacing, 1.0)
        if j >= 0:
            s = lo + (hi - lo) / 3.0
            if j % 2 == 1:
                s = hi - (hi - lo) / 3.0
        g = sdf_obstacle(c + s * half * axis, kinds, params, m)
        if g < best:
            best = g
            best_s = s
        if j >= 0:
            if j % 2 == 0:
                g1 = g
            elif g1 < g:
                hi = s
            else:
                lo = lo + (hi - lo) / 3.0
    return best - r


@ti.kernel
def collide_bodies(pose: ti.types.ndarray(), semi_axes: ti.types.ndarray(), kinds: ti.types.ndarray(),
                   params: ti.types.ndarray(), m_count: ti.i32, cell_start: ti.types.ndarray(),
                   cell_items: ti.types.ndarray(), grid_f: ti.types.ndarray(), grid_n: ti.types.ndarray(),
                   use_grid: ti.i32, ground_z: float, margin: float, contact: ti.types.ndarray(),
                   penetration: ti.types.ndarray(), clearance: ti.types.ndarray(),
                   nearest_id: ti.types.ndarray()):
    """Contact of N bodies with the ground and the obstacles.

    pose: (N, >= 7) world centre of mass (m) and quaternion (w, x, y, z); semi_axes: (N, 3)
    body-frame ellipsoid semi-axes (m); margin: clearance query distance (m). Writes
    contact (N,) int32 (1 when penetrating: clearance < 0), penetration (N,) m >= 0,
    clearance (N,) m: signed gap to the nearest surface, exact below `margin` and
    reported as `margin` beyond it; nearest_id (N,) int32: obstacle index, GROUND, or MISS.
    """
    for n in range(pose.shape[0]):
        pos, rot = pose_of(pose, n)
        a, b, c = semi_axes[n, 0], semi_axes[n, 1], semi_axes[n, 2]
        r = ti.max(b, c)
        half = ti.max(a - r, 0.0)
        axis = ti.Vector([rot[0, 0], rot[1, 0], rot[2, 0]])
        low = ti.sqrt((a * rot[2, 0]) ** 2 + (b * rot[2, 1]) ** 2 + (c * rot[2, 2]) ** 2)
        best = ti.min(pos[2] - low - ground_z, margin)
        best_id = MISS
        if best < margin:
            best_id = GROUND
        c0 = ti.Vector([0, 0, 0])
        c1 = ti.Vector([0, 0, 0])
        if use_grid != 0:
            ext = ti.abs(axis) * half + r + margin
            lo = ti.Vector([grid_f[0], grid_f[1], grid_f[2]])
            hi = lo + ti.Vector([grid_f[3] * grid_n[0], grid_f[4] * grid_n[1], grid_f[5] * grid_n[2]])
            c0 = grid_cell(pos - ext, grid_f, grid_n)
            c1 = grid_cell(pos + ext, grid_f, grid_n)
            for k in ti.static(range(3)):
                if pos[k] + ext[k] < lo[k] or pos[k] - ext[k] > hi[k]:
                    c1[0] = c0[0] - 1    # no cell: the body is outside the grid
        ny = c1[1] - c0[1] + 1
        nz = c1[2] - c0[2] + 1
        cells = ti.max(c1[0] - c0[0] + 1, 0) * ny * nz
        if use_grid == 0:
            cells = 1
        for cell in range(cells):
            start = 0
            end = m_count
            if use_grid != 0:
                ix = c0[0] + cell // (ny * nz)
                iy = c0[1] + (cell // nz) % ny
                iz = c0[2] + cell % nz
                lin = (ix * grid_n[1] + iy) * grid_n[2] + iz
                start = cell_start[lin]
                end = cell_start[lin + 1]
            for k in range(start, end):
                m = k
                if use_grid != 0:
                    m = cell_items[k]
                g = segment_gap(pos, axis, half, r, kinds, params, m)
                if g < best:
                    best = g
                    best_id = m
        contact[n] = 1 if best < 0.0 else 0
        penetration[n] = ti.max(-best, 0.0)
        clearance[n] = best
        nearest_id[n] = best_id
