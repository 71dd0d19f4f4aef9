"""Third-person view: one launch over pixels, shaded ground, sky, obstacles and insects.

Obstacles are sphere-traced (`raymarch.trace`) and lit by one directional light with a
hard shadow ray and ambient light; the ground is a checkerboard (0.5 m squares); far
surfaces fade toward the sky colour. Insects are intersected analytically: the body as
its ellipsoid, each wing as a flat plate of its planform in the wing's x-y plane
(chord from x_te to x_le at span y, tabulated at K stations from root to tip), drawn
half transparent. `scale` enlarges every insect about its centre of mass (1 = true size).

Camera: cam (12,) = eye xyz (world m), then the unit right, up and forward axes;
tan_half = tan(vertical fov / 2); pixel (i, j) looks along forward + sx right + sy up
with sx = ((j + 0.5) / W * 2 - 1) tan_half W / H and sy = (1 - (i + 0.5) / H * 2) tan_half.
"""

import taichi as ti

from taichi_insect.kernels.insect_trace import ray_unit_sphere
from taichi_insect.kernels.raymarch import pose_of, scene_normal, trace
from taichi_insect.kernels.sdf_layout import (
    BIG,
    GROUND,
    MISS,
    PIX_BODY,
    PIX_GROUND,
    PIX_OBSTACLE,
    PIX_SKY,
    PIX_WING,
)

SKY_TOP = ti.math.vec3(0.36, 0.55, 0.85)
SKY_HORIZON = ti.math.vec3(0.80, 0.87, 0.95)


@ti.func
def obstacle_colour(kind, oid):
    """Base colour (RGB in [0, 1]) of an obstacle by kind, varied a little by its id."""
    c = ti.math.vec3(0.55, 0.55, 0.58)
    if kind == 5:
        c = ti.math.vec3(0.25, 0.55, 0.22)
    elif kind == 6:
        c = ti.math.vec3(0.85, 0.35, 0.55)
    elif kind == 1:
        c = ti.math.vec3(0.70, 0.52, 0.35)
    h = ti.cast((oid * 7919) % 1000, float) / 1000.0
    return c * (0.85 + 0.3 * h)


@ti.func
def sky(u):
    s = ti.max(u[2], 0.0) ** 0.6
    return SKY_HORIZON * (1.0 - s) + SKY_TOP * s


@ti.func
def ray_ellipsoid(o, u, axes):
    """Smallest t > 0 where o + t u meets the ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 (BIG if none,
    or if o is inside it): the depth camera's body intersection (`insect_trace.ray_unit_sphere`)."""
    t1, t2 = ray_unit_sphere(o / axes, u / axes)
    t = BIG
    if t1 < t2 and t1 > 0.0:
        t = t1
    return t


@ti.kernel
def render_view(cam: ti.types.ndarray(), tan_half: float, kinds: ti.types.ndarray(),
                params: ti.types.ndarray(), m_count: ti.i32, cell_start: ti.types.ndarray(),
                cell_items: ti.types.ndarray(), grid_f: ti.types.ndarray(), grid_n: ti.types.ndarray(),
                use_grid: ti.i32, ground_z: float, pose: ti.types.ndarray(), semi_axes: ti.types.ndarray(),
                hinge: ti.types.ndarray(), wing_rot: ti.types.ndarray(), wing_span: ti.types.ndarray(),
                wing_edges: ti.types.ndarray(), scale: float, light: ti.types.ndarray(), t_max: float,
                tol: float, max_steps: ti.i32, tile_start: ti.types.ndarray(), tile_items: ti.types.ndarray(),
                tile: ti.i32, image: ti.types.ndarray(), zbuf: ti.types.ndarray(),
                pix_class: ti.types.ndarray(), pix_index: ti.types.ndarray()):
    """Shaded image of the scene and N insects.

    pose: (N, >= 7) world centre of mass (m) and quaternion (w, x, y, z); semi_axes: (N, 3)
    body m; hinge: (N, W, 3) body m; wing_rot: (N, W, 3, 3) body->wing, rows the wing axes
    in body coordinates; wing_span: (N, W, 2) root and tip span (m), tip <= root for no
    wing; wing_edges: (N, W, K, 2) x_le, x_te (m); light: (3,) unit vector toward the
    light. Writes image (H, W, 3) uint8 BGR, zbuf (H, W) float32 distance along the
    ray (m, BIG for sky), pix_class (H, W) int32 (PIX_* codes), pix_index (H, W) int32
    (obstacle index or insect index, -1 otherwise). tile_start (T + 1,), tile_items (K,): per
    screen tile of `tile` x `tile` pixels (row-major), the insects that may cover it
    (render/render.py insect_tile_lists); each pixel tests only its tile's insects.
    """
    eye = ti.Vector([cam[0], cam[1], cam[2]])
    right = ti.Vector([cam[3], cam[4], cam[5]])
    up = ti.Vector([cam[6], cam[7], cam[8]])
    fwd = ti.Vector([cam[9], cam[10], cam[11]])
    sun = ti.Vector([light[0], light[1], light[2]])
    n_wings = hinge.shape[1]
    n_edges = wing_edges.shape[2]
    for i, j in ti.ndrange(image.shape[0], image.shape[1]):
        h = image.shape[0]
        w = image.shape[1]
        sx = ((j + 0.5) / w * 2.0 - 1.0) * tan_half * w / h
        sy = (1.0 - (i + 0.5) / h * 2.0) * tan_half
        u = (fwd + sx * right + sy * up).normalized()
        t_hit, oid = trace(eye, u, 0.0, t_max, kinds, params, m_count, cell_start, cell_items, grid_f,
                           grid_n, use_grid, ground_z, max_steps, tol)
        cls = PIX_SKY
        index = -1
        if oid >= 0:
            cls = PIX_OBSTACLE
            index = oid
        elif oid == GROUND:
            cls = PIX_GROUND
        t_body = BIG
        body_n = -1
        t_wing = BIG
        wing_n = -1
        n_tx = (image.shape[1] + tile - 1) // tile
        tile_id = (i // tile) * n_tx + j // tile
        for item in range(tile_start[tile_id], tile_start[tile_id + 1]):
            n = tile_items[item]
            pos, rot = pose_of(pose, n)
            axes = scale * ti.Vector([semi_axes[n, 0], semi_axes[n, 1], semi_axes[n, 2]])
            ob = rot.transpose() @ (eye - pos)
            ub = rot.transpose() @ u
            reach = axes.max()
            for k in range(n_wings):
                hk = ti.Vector([hinge[n, k, 0], hinge[n, k, 1], hinge[n, k, 2]])
                reach = ti.max(reach, scale * (hk.norm() + wing_span[n, k, 1]))
            closest = ob + ti.max(-ob.dot(ub), 0.0) * ub
            if closest.norm() <= reach:
                tb = ray_ellipsoid(ob, ub, axes)
                if tb < t_body:
                    t_body = tb
                    body_n = n
                for k in range(n_wings):
                    root = wing_span[n, k, 0]
                    tip = wing_span[n, k, 1]
                    if tip > root:
                        m = ti.Matrix.zero(float, 3, 3)
                        for a, b in ti.static(ti.ndrange(3, 3)):
                            m[a, b] = wing_rot[n, k, a, b]
                        hk = ti.Vector([hinge[n, k, 0], hinge[n, k, 1], hinge[n, k, 2]])
                        ow = m @ (ob - scale * hk)
                        uw = m @ ub
                        if ti.abs(uw[2]) > 1e-12:
                            tw = -ow[2] / uw[2]
                            q = (ow + tw * uw) / scale
                            if tw > 0.0 and tw < t_wing and q[1] >= root and q[1] <= tip:
                                f = (q[1] - root) / (tip - root) * (n_edges - 1)
                                e0 = ti.min(ti.cast(ti.floor(f), ti.i32), n_edges - 2)
                                a = f - e0
                                x_le = (1 - a) * wing_edges[n, k, e0, 0] + a * wing_edges[n, k, e0 + 1, 0]
                                x_te = (1 - a) * wing_edges[n, k, e0, 1] + a * wing_edges[n, k, e0 + 1, 1]
                                if q[0] <= x_le and q[0] >= x_te:
                                    t_wing = tw
                                    wing_n = n
        t_opaque = t_hit
        if oid == MISS:
            t_opaque = BIG
        if t_body < t_opaque:
            t_opaque = t_body
            cls = PIX_BODY
            index = body_n
        colour = sky(u)
        if cls != PIX_SKY:
            p = eye + t_opaque * u
            normal = ti.Vector([0.0, 0.0, 1.0])
            base = ti.math.vec3(0.5, 0.5, 0.5)
            if cls == PIX_GROUND:
                checker = (ti.cast(ti.floor(p[0] * 2.0), ti.i32) + ti.cast(ti.floor(p[1] * 2.0), ti.i32)) % 2
                base = ti.math.vec3(0.52, 0.60, 0.40)
                if checker == 0:
                    base = ti.math.vec3(0.42, 0.50, 0.33)
            elif cls == PIX_OBSTACLE:
                normal = scene_normal(p, oid, kinds, params)
                base = obstacle_colour(kinds[oid], oid)
            else:
                pos, rot = pose_of(pose, body_n)
                axes = scale * ti.Vector([semi_axes[body_n, 0], semi_axes[body_n, 1], semi_axes[body_n, 2]])
                normal = (rot @ ((rot.transpose() @ (p - pos)) / (axes * axes))).normalized()
                base = ti.math.vec3(0.45, 0.30, 0.10) + 0.25 * ti.math.vec3(
                    ti.cast(body_n % 3 == 0, float), ti.cast(body_n % 3 == 1, float), 0.0)
            lit = ti.max(normal.dot(sun), 0.0)
            if lit > 0.0 and cls != PIX_BODY:
                ts, sid = trace(p + normal * 20.0 * tol, sun, 0.0, 30.0, kinds, params, m_count, cell_start,
                                cell_items, grid_f, grid_n, use_grid, ground_z, max_steps // 2, tol)
                if sid != MISS and ts < 30.0:
                    lit = 0.0
            colour = base * (0.35 + 0.65 * lit)
            if cls != PIX_BODY:
                fog = 1.0 - ti.exp(-t_opaque / (0.6 * t_max))
                colour = colour * (1.0 - fog) + sky(u) * fog
        zbuf[i, j] = ti.cast(ti.min(t_opaque, BIG), ti.f32)
        if t_wing < t_opaque:
            colour = 0.55 * colour + 0.45 * ti.math.vec3(0.85, 0.90, 0.95)
            cls = PIX_WING
            index = wing_n
            zbuf[i, j] = ti.cast(t_wing, ti.f32)
        pix_class[i, j] = cls
        pix_index[i, j] = index
        for c in ti.static(range(3)):
            image[i, j, 2 - c] = ti.cast(ti.min(ti.max(colour[c], 0.0), 1.0) * 255.0 + 0.5, ti.u8)
