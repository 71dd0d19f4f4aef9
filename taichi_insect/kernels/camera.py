"""The insect's depth camera: one launch over (insect, pixel), and the per-instance summary.

Camera frame: mounted at `mount` (body frame, m, e.g. the head at +x half a body
length) and aligned with the body: it looks along body +x, image rows run from body
+z (top row) to -z, columns from body +y (left column) to -y. Pinhole, square image,
tan_half = tan(field of view / 2) for both axes. Depth is the distance along each ray
(not the planar z-depth) divided by the range t_max, in [0, 1]; 1 means nothing within
range. The instance-id image holds the obstacle index hit, GROUND, MISS, or for a hit on
another insect's body the code INSECT_ID0 - m of insect m (`sdf_layout.insect_id`).

Other insects: with use_insects != 0 each ray, once it has sphere-traced the scene, walks the
insects' grid (`insect_trace.nearest_insect`) up to the scene's hit only, for the nearest body
ellipsoid of the other present insects of the camera insect's group: the nearer of the two wins.
(The scene first: in a cluttered world most rays stop early on a surface or the ground, which
bounds the walk; hits on bodies are rare, and would bound the trace far less.) Bodies only (no
wings). With use_insects = 0 the insect code is compiled out, the insect arguments are not read
(any arrays of their dtypes) and the image is the scene's alone, as before.
"""

import taichi as ti

from taichi_insect.kernels.insect_trace import nearest_insect
from taichi_insect.kernels.raymarch import pose_of, trace
from taichi_insect.kernels.sdf_layout import INSECT_ID0


@ti.kernel
def render_depth(pose: ti.types.ndarray(), mount: ti.types.ndarray(), kinds: ti.types.ndarray(),
                 params: ti.types.ndarray(), m_count: ti.i32, cell_start: ti.types.ndarray(),
                 cell_items: ti.types.ndarray(), grid_f: ti.types.ndarray(), grid_n: ti.types.ndarray(),
                 use_grid: ti.i32, ground_z: float, tan_half: float, t_min: float, t_max: float,
                 tol: float, max_steps: ti.i32, active: ti.types.ndarray(), semi_axes: ti.types.ndarray(),
                 ins_f: ti.types.ndarray(), ins_n: ti.types.ndarray(), ins_start: ti.types.ndarray(),
                 ins_items: ti.types.ndarray(), ins_groups: ti.types.ndarray(), ins_box: ti.types.ndarray(),
                 use_insects: ti.template(),
                 depth: ti.types.ndarray(), ids: ti.types.ndarray()):
    """Depth and instance-id images of N insects (only those with active[n] != 0; the others'
    images are left as they are).

    pose: (N, >= 7) world centre of mass (m) and body->world quaternion (w, x, y, z);
    mount: (N, 3) camera position in the body frame (m); scene arguments as in
    `taichi_insect.kernels.raymarch`; t_min, t_max: near and far range (m); tol: hit
    tolerance (m). Insects, compiled in only with the compile-time flag use_insects = 1 (each
    variant is built the first time it is launched): semi_axes (N, 3) body m; ins_f
    (6,) float, ins_n (4,) int32, ins_start (G C + 1,) int32, ins_items (K,) int32, ins_groups
    (N,) int32: the insects' grid rebuilt at pose's positions (`InsectGrid.args()`; its radius
    is not needed here); ins_box (G, 6) float: per group, min xyz and max xyz (world m) of its
    listed insects' bounding spheres (a far point for a group with none). Writes depth: (N, 1, H, W)
    float32 in [0, 1] and ids: (N, H, W) int32.
    """
    for n, i, j in ti.ndrange(depth.shape[0], depth.shape[2], depth.shape[3]):
        if active[n] != 0:
            pos, rot = pose_of(pose, n)
            o = pos + rot @ ti.Vector([mount[n, 0], mount[n, 1], mount[n, 2]])
            h = depth.shape[2]
            w = depth.shape[3]
            sx = ((j + 0.5) / w * 2.0 - 1.0) * tan_half
            sy = (1.0 - (i + 0.5) / h * 2.0) * tan_half
            u = rot @ ti.Vector([1.0, -sx, sy])
            u = u / u.norm()
            t, oid = trace(o, u, t_min, t_max, kinds, params, m_count, cell_start, cell_items, grid_f,
                           grid_n, use_grid, ground_z, max_steps, tol)
            if ti.static(use_insects):
                t_body, hit_m = nearest_insect(o, u, n, t_min, ti.min(t, t_max), pose, semi_axes, ins_f,
                                               ins_n, ins_start, ins_items, ins_groups, ins_box)
                if hit_m >= 0 and t_body < t:
                    t = t_body
                    oid = INSECT_ID0 - hit_m
            depth[n, 0, i, j] = ti.cast(ti.min(t, t_max) / t_max, ti.f32)
            ids[n, i, j] = oid


@ti.kernel
def nearest_instances(depth: ti.types.ndarray(), ids: ti.types.ndarray(), near_ids: ti.types.ndarray(),
                      near_depth: ti.types.ndarray()):
    """Per insect, the O obstacle instances seen nearest and their minimum depths (obstacles only:
    ground, misses and other insects' bodies, the codes below 0, are no instances here).

    depth: (N, 1, H, W) normalised depth; ids: (N, H, W) int32. Writes near_ids: (N, O)
    int32 (obstacle indices, MISS padding) and near_depth: (N, O) float32 (normalised
    minimum depth of each, ascending; 1 padding). Exact top-O by streaming insertion:
    an instance dropped from the list can come back with a smaller depth.
    """
    for n in range(depth.shape[0]):
        o_count = near_ids.shape[1]
        for k in range(o_count):
            near_ids[n, k] = -1
            near_depth[n, k] = ti.cast(1.0, ti.f32)
        for i, j in ti.ndrange(depth.shape[2], depth.shape[3]):
            oid = ids[n, i, j]
            if oid >= 0:
                d = depth[n, 0, i, j]
                pos = -1
                for k in range(o_count):
                    if near_ids[n, k] == oid:
                        pos = k
                if pos < 0 and (near_ids[n, o_count - 1] < 0 or d < near_depth[n, o_count - 1]):
                    pos = o_count - 1
                    near_ids[n, pos] = oid
                    near_depth[n, pos] = ti.cast(1.0 + d, ti.f32)
                if pos >= 0 and d < near_depth[n, pos]:
                    near_depth[n, pos] = d
                    while pos > 0:
                        if near_depth[n, pos] >= near_depth[n, pos - 1]:
                            break
                        tid = near_ids[n, pos - 1]
                        td = near_depth[n, pos - 1]
                        near_ids[n, pos - 1] = near_ids[n, pos]
                        near_depth[n, pos - 1] = near_depth[n, pos]
                        near_ids[n, pos] = tid
                        near_depth[n, pos] = td
                        pos -= 1
