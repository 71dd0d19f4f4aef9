"""Insect against insect: body contacts and the K nearest neighbours, through the insects' grid.

The grid (`taichi_insect.scenes.insect_grid`, cell arithmetic in `insect_cells`) lists every present
insect in each cell its bounding sphere (centre, radius (N,) m) overlaps, in one lattice per group;
insects of different groups never meet. Its arguments here: grid_f (6,) float, min corner and cell
sides (m); grid_n (4,) int32, nx, ny, nz, G; cell_start (G C + 1,) int32; cell_items int32; groups
(N,) int32; radius (N,) float m, which must bound each body's capsule (>= the largest semi-axis).
present (N,) int32: 1 for the insects in their world; an absent insect is neither tested nor found.

Body model: the obstacle collider's (`scene_collision`): the ellipsoid of semi-axes (a, b, c) along
body x, y, z is bounded by the capsule along body x of radius r = max(b, c) and segment half length
h = max(a - r, 0) about the centre of mass. Two capsules touch when the closest distance between
their segments is below r1 + r2; that distance is the least of the squared distance
|w + s u - t v|^2 over (s, t) in [0, 1]^2 (segments p1 + s u and p2 + t v, w = p1 - p2): a convex
quadratic, whose minimum is the interior stationary point when it lies in the square, else on an
edge, where it is a point-to-segment distance (a clamped projection). `segment_distance` takes the
least of the five candidates, so parallel and zero-length segments need no special case.

Neighbours: nearest by centre distance, within range_m, scanned in cubic shells of cells around
the insect's own cell, and stopped once no farther shell can hold a nearer insect: a centre listed
in a cell outside the box of shells 0..s lies beyond one of the box's faces less r_max (`shell_reach`;
a face at the lattice's border has no cells beyond it, where the insects outside the bounds are
listed in the border cells).
Ties in distance go to the smaller index, so the result does not depend on the scan order.
"""

import taichi as ti

from taichi_insect.kernels.insect_cells import insect_cell, insect_cell_index
from taichi_insect.kernels.raymarch import pose_of

BIG = 1e30
NO_ID = 2147483647
"""A free neighbour slot's id while the search runs (the output's is -1)."""
N_FEATURES = 7
"""Per neighbour: relative position (3, body frame, m), relative velocity (3, body axes, m/s), flag."""


@ti.func
def closest_on_segment(q, p, u, uu):
    """Parameter t in [0, 1] of the point of the segment p + t u nearest to q (uu = u.u; a
    zero-length segment gives 0)."""
    t = 0.0
    if uu > 0.0:
        t = ti.min(ti.max((q - p).dot(u) / uu, 0.0), 1.0)
    return t


@ti.func
def segment_distance(p1, u, p2, v):
    """Closest distance (m) between the segments p1 + s u and p2 + t v, s, t in [0, 1]."""
    uu, vv, uv = u.dot(u), v.dot(v), u.dot(v)
    w = p1 - p2
    best = BIG
    det = uu * vv - uv * uv
    if det > 1e-12 * uu * vv and det > 0.0:  # the stationary point of the quadratic
        s = (uv * v.dot(w) - vv * u.dot(w)) / det
        t = (uu * v.dot(w) - uv * u.dot(w)) / det
        if s >= 0.0 and s <= 1.0 and t >= 0.0 and t <= 1.0:
            best = (w + s * u - t * v).norm_sqr()
    for e in ti.static(range(4)):  # the square's edges: s = 0, s = 1, t = 0, t = 1
        if ti.static(e < 2):
            a = p1 + float(e) * u
            t = closest_on_segment(a, p2, v, vv)
            best = ti.min(best, (a - p2 - t * v).norm_sqr())
        else:
            b = p2 + float(e - 2) * v
            s = closest_on_segment(b, p1, u, uu)
            best = ti.min(best, (p1 + s * u - b).norm_sqr())
    return ti.sqrt(best)


@ti.func
def capsule_of(pose: ti.template(), semi_axes: ti.template(), n):
    """(segment start (m), segment vector (m), radius (m)) of body n's bounding capsule."""
    pos, rot = pose_of(pose, n)
    r = ti.max(semi_axes[n, 1], semi_axes[n, 2])
    half = ti.max(semi_axes[n, 0] - r, 0.0)
    axis = ti.Vector([rot[0, 0], rot[1, 0], rot[2, 0]])
    return pos - half * axis, 2.0 * half * axis, r


@ti.kernel
def insect_contacts(pose: ti.types.ndarray(), semi_axes: ti.types.ndarray(), grid_f: ti.types.ndarray(),
                    grid_n: ti.types.ndarray(), cell_start: ti.types.ndarray(),
                    cell_items: ti.types.ndarray(), groups: ti.types.ndarray(), radius: ti.types.ndarray(),
                    present: ti.types.ndarray(),
                    margin: float, contact: ti.types.ndarray(), partner: ti.types.ndarray(),
                    gap: ti.types.ndarray()):
    """Each present insect's nearest other body of its group.

    pose: (N, >= 7) world centre of mass (m) and body->world quaternion (w, x, y, z); semi_axes:
    (N, 3) body-frame ellipsoid semi-axes (m); margin: query distance (m, >= 0). Writes gap (N,)
    m: min over the others of (segment distance - r1 - r2), exact below `margin` and `margin`
    beyond it; partner (N,) int32: the insect of that gap (ties: the smaller index), -1 when none
    lies within margin; contact (N,) int32: 1 where gap < 0. Absent insects: 0, -1, margin.
    """
    for n in range(pose.shape[0]):
        best = margin
        best_id = -1
        if present[n] != 0:
            p1, u, r1 = capsule_of(pose, semi_axes, n)
            centre = ti.Vector([pose[n, 0], pose[n, 1], pose[n, 2]])
            ext = radius[n] + margin
            c0 = insect_cell(centre - ext, grid_f, grid_n)
            c1 = insect_cell(centre + ext, grid_f, grid_n)
            ny, nz = c1[1] - c0[1] + 1, c1[2] - c0[2] + 1
            for cell in range((c1[0] - c0[0] + 1) * ny * nz):
                c = c0 + ti.Vector([cell // (ny * nz), (cell // nz) % ny, cell % nz])
                lin = insect_cell_index(groups[n], c, grid_n)
                for k in range(cell_start[lin], cell_start[lin + 1]):
                    j = cell_items[k]
                    reach = radius[n] + radius[j]
                    sphere_gap = (ti.Vector([pose[j, 0], pose[j, 1], pose[j, 2]]) - centre).norm() - reach
                    # the spheres bound the capsules: a body whose sphere lies beyond `best` cannot
                    # come nearer (the slack covers the rounding of a sphere-shaped body)
                    if j != n and present[j] != 0 and sphere_gap <= best + 1e-5 * reach:
                        p2, v, r2 = capsule_of(pose, semi_axes, j)
                        g = segment_distance(p1, u, p2, v) - r1 - r2
                        if g < best or (g == best and best_id >= 0 and j < best_id):
                            best = g
                            best_id = j
        contact[n] = 1 if best < 0.0 else 0
        partner[n] = best_id
        gap[n] = best


@ti.func
def nearer(d, j, d_slot, j_slot):
    """Whether (d, j) ranks before a slot's (distance, id): nearer, or as near with a smaller id."""
    return d < d_slot or (d == d_slot and j < j_slot)


@ti.func
def insert_neighbour(n, j, d, dist: ti.template(), ids: ti.template()):
    """Put insect j at distance d into row n of the sorted (dist, ids) lists, if it ranks and is
    not there yet (an insect is listed in every cell its sphere overlaps)."""
    last = ids.shape[1] - 1
    if nearer(d, j, dist[n, last], ids[n, last]):
        seen = 0
        for k in range(last + 1):
            if ids[n, k] == j:
                seen = 1
        if seen == 0:
            k = last
            while k > 0 and nearer(d, j, dist[n, k - 1], ids[n, k - 1]):
                dist[n, k] = dist[n, k - 1]
                ids[n, k] = ids[n, k - 1]
                k -= 1
            dist[n, k] = d
            ids[n, k] = j


@ti.func
def scan_shell(n, p, own, s, range_m, grid_n: ti.template(), cell_start: ti.template(),
               cell_items: ti.template(), groups: ti.template(), present: ti.template(),
               pose: ti.template(), dist: ti.template(), ids: ti.template()):
    """Offer every present insect listed in the cells at Chebyshev distance s from cell `own`
    (those inside the lattice) to row n's neighbour lists."""
    lo = ti.Vector([0, 0, 0])
    hi = ti.Vector([0, 0, 0])
    for k in ti.static(range(3)):
        lo[k] = ti.max(own[k] - s, 0)
        hi[k] = ti.min(own[k] + s, grid_n[k] - 1)
    for ix in range(lo[0], hi[0] + 1):
        x_face = ti.abs(ix - own[0]) == s
        for iy in range(lo[1], hi[1] + 1):
            full = x_face or ti.abs(iy - own[1]) == s
            count = hi[2] - lo[2] + 1 if full else 2  # a face's row, else its two z ends
            for m in range(count):
                iz = lo[2] + m
                if not full:
                    iz = own[2] - s if m == 0 else own[2] + s
                if iz >= 0 and iz < grid_n[2]:
                    lin = insect_cell_index(groups[n], ti.Vector([ix, iy, iz]), grid_n)
                    for k in range(cell_start[lin], cell_start[lin + 1]):
                        j = cell_items[k]
                        if j != n and present[j] != 0:
                            d = (ti.Vector([pose[j, 0], pose[j, 1], pose[j, 2]]) - p).norm()
                            if d < range_m:
                                insert_neighbour(n, j, d, dist, ids)


@ti.func
def shell_reach(p, own, s, max_radius, grid_f: ti.template(), grid_n: ti.template()):
    """A lower bound (m) on the distance from p to the centre of any insect listed in a cell outside
    the box of cells within Chebyshev distance s of cell `own` (BIG when the box holds the lattice)."""
    reach = BIG
    for k in ti.static(range(3)):
        if own[k] - s > 0:
            reach = ti.min(reach, p[k] - (grid_f[k] + (own[k] - s) * grid_f[3 + k]))
        if own[k] + s < grid_n[k] - 1:
            reach = ti.min(reach, grid_f[k] + (own[k] + s + 1) * grid_f[3 + k] - p[k])
    return reach - max_radius - 1e-3 * ti.min(grid_f[3], ti.min(grid_f[4], grid_f[5]))


@ti.kernel
def insect_neighbours(pose: ti.types.ndarray(), vel_col: ti.i32, grid_f: ti.types.ndarray(),
                      grid_n: ti.types.ndarray(), cell_start: ti.types.ndarray(),
                      cell_items: ti.types.ndarray(), groups: ti.types.ndarray(), radius: ti.types.ndarray(),
                      present: ti.types.ndarray(), range_m: float, max_radius: float,
                      features: ti.types.ndarray(), dist: ti.types.ndarray(), ids: ti.types.ndarray()):
    """Each present insect's K nearest other present insects of its group within range_m (m).

    pose: (N, >= vel_col + 3) world centre of mass (m), body->world quaternion (w, x, y, z) in
    columns 3:7 and world velocity (m/s) in columns vel_col:vel_col + 3; max_radius: the grid's
    largest radius (m); radius is not read (the grid's arguments keep their order). Writes, nearest
    first: ids (N, K) int32 (-1: no neighbour), dist (N, K) m (centre distance; range_m where
    none), features (N, K, 7): R^T (p_j - p_i) (m, body frame),
    R^T (v_j - v_i) (m/s, the world relative velocity in body axes), 1; a slot without a
    neighbour reads (range_m, 0, 0, 0, 0, 0, 0). Absent insects get no neighbours.
    """
    top = ti.max(grid_n[0], ti.max(grid_n[1], grid_n[2]))
    last = ids.shape[1] - 1
    for n in range(pose.shape[0]):
        for k in range(ids.shape[1]):
            dist[n, k] = BIG
            ids[n, k] = NO_ID
        pos, rot = pose_of(pose, n)
        if present[n] != 0:
            own = insect_cell(pos, grid_f, grid_n)
            s = 0
            while s <= top:
                scan_shell(n, pos, own, s, range_m, grid_n, cell_start, cell_items, groups, present, pose,
                           dist, ids)
                reach = shell_reach(pos, own, s, max_radius, grid_f, grid_n)
                if reach >= range_m or (ids[n, last] != NO_ID and dist[n, last] <= reach):
                    break
                s += 1
        v = ti.Vector([pose[n, vel_col], pose[n, vel_col + 1], pose[n, vel_col + 2]])
        for k in range(ids.shape[1]):
            j = ids[n, k]
            rel_p = ti.Vector([range_m, 0.0, 0.0])
            rel_v = ti.Vector([0.0, 0.0, 0.0])
            flag = 0.0
            if j != NO_ID:
                rel_p = rot.transpose() @ (ti.Vector([pose[j, 0], pose[j, 1], pose[j, 2]]) - pos)
                rel_v = rot.transpose() @ (ti.Vector([pose[j, vel_col], pose[j, vel_col + 1],
                                                      pose[j, vel_col + 2]]) - v)
                flag = 1.0
            else:
                ids[n, k] = -1
                dist[n, k] = range_m
            for c in ti.static(range(3)):
                features[n, k, c] = rel_p[c]
                features[n, k, 3 + c] = rel_v[c]
            features[n, k, 6] = flag
