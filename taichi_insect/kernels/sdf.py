"""Signed distance functions of the obstacle kinds, as Taichi functions, and their union.

Every helper returns the signed distance (m) from the world point `p` (vec3, m) to one
shape: negative inside, positive outside, exact outside for the primitives (sphere,
box, capped cylinders, capsule). Compound shapes (tree, flower) are the union (`op_union`,
the minimum) of their parts, exact outside and a lower bound of the depth inside. The
column layout of the obstacle table that `sdf_obstacle` reads is in `sdf_layout`.
"""

import taichi as ti

from taichi_insect.kernels.sdf_layout import (
    BIG,
    BOX,
    BRANCH_ELEVATION,
    BRANCH_HEIGHT,
    CAPSULE,
    CYLINDER,
    FLOWER,
    MAX_BRANCHES,
    MAX_PETALS,
    OCYLINDER,
    PETAL_ELEVATION,
    SPHERE,
    TREE,
)

TWO_PI = 6.283185307179586


@ti.func
def op_union(a, b):
    """Union of two solids: the minimum of their distances."""
    return ti.min(a, b)


@ti.func
def sdf_sphere(p, c, r):
    return (p - c).norm() - r


@ti.func
def sdf_box(p, c, h, yaw):
    """Box of half sizes h (vec3) centred at c, turned by yaw (rad) about world z."""
    d = p - c
    cy, sy = ti.cos(yaw), ti.sin(yaw)
    q = ti.Vector([cy * d[0] + sy * d[1], -sy * d[0] + cy * d[1], d[2]])
    e = ti.abs(q) - h
    outside = ti.max(e, 0.0).norm()
    inside = ti.min(ti.max(e[0], ti.max(e[1], e[2])), 0.0)
    return outside + inside


@ti.func
def sdf_slab_disc(radial, axial, r, half):
    """Capped cylinder in its own 2D coordinates: distance from the axis `radial` >= 0,
    signed axial offset from the mid-plane `axial`, radius r, half length `half`."""
    ex = radial - r
    ez = ti.abs(axial) - half
    outside = ti.sqrt(ti.max(ex, 0.0) ** 2 + ti.max(ez, 0.0) ** 2)
    return outside + ti.min(ti.max(ex, ez), 0.0)


@ti.func
def sdf_cylinder_vertical(p, base, r, height):
    """Vertical capped cylinder standing on `base` (bottom-cap centre), radius r, height."""
    radial = ti.sqrt((p[0] - base[0]) ** 2 + (p[1] - base[1]) ** 2)
    return sdf_slab_disc(radial, p[2] - base[2] - 0.5 * height, r, 0.5 * height)


@ti.func
def sdf_cylinder(p, a, b, r):
    """Capped cylinder of radius r whose axis runs from a to b (any orientation)."""
    axis = b - a
    length = ti.max(axis.norm(), 1e-30)
    u = axis / length
    d = p - a
    along = d.dot(u)
    radial = (d - along * u).norm()
    return sdf_slab_disc(radial, along - 0.5 * length, r, 0.5 * length)


@ti.func
def sdf_capsule(p, a, b, r):
    """Capsule: all points within r of the segment a-b."""
    ab = b - a
    s = ti.min(ti.max((p - a).dot(ab) / ti.max(ab.dot(ab), 1e-30), 0.0), 1.0)
    return (p - a - s * ab).norm() - r


@ti.func
def sdf_tree(p, base, trunk_h, trunk_r, canopy_r, n_branch, branch_len, branch_r, yaw):
    """Tree: trunk cylinder, canopy sphere on the trunk top, up to MAX_BRANCHES capsules."""
    d = sdf_cylinder_vertical(p, base, trunk_r, trunk_h)
    d = op_union(d, sdf_sphere(p, base + ti.Vector([0.0, 0.0, trunk_h]), canopy_r))
    root = base + ti.Vector([0.0, 0.0, BRANCH_HEIGHT * trunk_h])
    ce, se = ti.cos(BRANCH_ELEVATION), ti.sin(BRANCH_ELEVATION)
    for k in range(ti.min(n_branch, MAX_BRANCHES)):
        th = yaw + TWO_PI * k / n_branch
        tip = root + branch_len * ti.Vector([ti.cos(th) * ce, ti.sin(th) * ce, se])
        d = op_union(d, sdf_capsule(p, root, tip, branch_r))
    return d


@ti.func
def sdf_flower(p, base, stem_h, stem_r, head_r, n_petal, petal_len, petal_r, yaw):
    """Flower: stem cylinder, head sphere on its top, up to MAX_PETALS petal capsules."""
    d = sdf_cylinder_vertical(p, base, stem_r, stem_h)
    head = base + ti.Vector([0.0, 0.0, stem_h])
    d = op_union(d, sdf_sphere(p, head, head_r))
    ce, se = ti.cos(PETAL_ELEVATION), ti.sin(PETAL_ELEVATION)
    for k in range(ti.min(n_petal, MAX_PETALS)):
        th = yaw + TWO_PI * k / n_petal
        tip = head + petal_len * ti.Vector([ti.cos(th) * ce, ti.sin(th) * ce, se])
        d = op_union(d, sdf_capsule(p, head, tip, petal_r))
    return d


@ti.func
def _vec(params: ti.template(), m, c):
    return ti.Vector([params[m, c], params[m, c + 1], params[m, c + 2]])


@ti.func
def sdf_obstacle(p, kinds: ti.template(), params: ti.template(), m):
    """Signed distance (m) from p to obstacle m of the table (kinds (M,), params (M, 10))."""
    kind = kinds[m]
    d = BIG
    a = _vec(params, m, 0)
    if kind == SPHERE:
        d = sdf_sphere(p, a, params[m, 3])
    elif kind == BOX:
        d = sdf_box(p, a, _vec(params, m, 3), params[m, 6])
    elif kind == CYLINDER:
        d = sdf_cylinder_vertical(p, a, params[m, 3], params[m, 4])
    elif kind == OCYLINDER:
        d = sdf_cylinder(p, a, _vec(params, m, 3), params[m, 6])
    elif kind == CAPSULE:
        d = sdf_capsule(p, a, _vec(params, m, 3), params[m, 6])
    elif kind == TREE:
        d = sdf_tree(p, a, params[m, 3], params[m, 4], params[m, 5], ti.cast(params[m, 6], ti.i32),
                     params[m, 7], params[m, 8], params[m, 9])
    elif kind == FLOWER:
        d = sdf_flower(p, a, params[m, 3], params[m, 4], params[m, 5], ti.cast(params[m, 6], ti.i32),
                       params[m, 7], params[m, 8], params[m, 9])
    return d


@ti.kernel
def sdf_table(kinds: ti.types.ndarray(), params: ti.types.ndarray(), ground_z: float,
              points: ti.types.ndarray(), out: ti.types.ndarray()):
    """Distances of Q points to every obstacle and to the whole scene (tests, tools).

    kinds: (M,) int32; params: (M, N_PARAMS) world m/rad; points: (Q, 3) world m;
    out: (Q, M + 2): columns 0..M-1 obstacle m, column M the ground plane z = ground_z,
    column M + 1 the scene (union of obstacles and ground). Metres, signed.
    """
    for q in range(points.shape[0]):
        p = ti.Vector([points[q, 0], points[q, 1], points[q, 2]])
        m_count = kinds.shape[0]
        scene = p[2] - ground_z
        out[q, m_count] = scene
        for m in range(m_count):
            d = sdf_obstacle(p, kinds, params, m)
            out[q, m] = d
            scene = op_union(scene, d)
        out[q, m_count + 1] = scene
