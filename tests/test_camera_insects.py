"""The depth camera sees the other insects' bodies: against a float64 NumPy brute force over every
insect, a closed form on the optical axis, the renderer's bodies, and the scene-only image when no
other insect can be seen."""

import numpy as np
import pytest
import scene_refs as ref
import torch

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes import make_scene
from taichi_insect.scenes.camera import DepthCamera
from taichi_insect.scenes.insect_grid import InsectGrid

RANGE = 4.0
TOL = 1e-6
F32 = RANGE * 2.0**-23
"""The rounding of the float32 depth image (m): what a float64 exact hit may differ by."""
LO, HI = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 3.0])


def ray_ellipsoids(o, rays, centres, rots, axes, t_min, t_max):
    """Float64 brute force: for rays o + t u (o (3,) world m, rays (R, 3) unit), the first t in
    [t_min, t_max] inside any of the K ellipsoids (centres (K, 3) m, body->world rots (K, 3, 3),
    semi-axes (K, 3) m; t_min when the ray starts inside one) and which: ((R,) m or inf, (R,) k or -1)."""
    if len(centres) == 0:
        return np.full(len(rays), np.inf), np.full(len(rays), -1)
    ob = np.einsum("kji,kj->ki", rots, o - centres) / axes                 # (K, 3) body / axes
    ub = np.einsum("kji,rj->kri", rots, rays) / axes[:, None, :]          # (K, R, 3)
    a = (ub * ub).sum(-1)
    b = np.einsum("kri,ki->kr", ub, ob)
    c = (ob * ob).sum(-1)[:, None] - 1.0
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in = np.maximum((-b - root) / a, t_min)
    hit = (disc >= 0) & (t_in <= (-b + root) / a) & (t_in <= t_max)
    t = np.where(hit, t_in, np.inf)
    k = np.argmin(t, axis=0)
    best = t[k, np.arange(len(rays))]
    return best, np.where(np.isfinite(best), k, -1)


def swarm(seed, n=160, groups=3):
    """Insects in and around the grid's box: a dense cluster about insect 0, some absent, some
    partly or wholly outside the box (poses (n, 7), semi-axes (n, 3), groups (n,), present (n,))."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(LO - [0.5, 0.5, -0.2], HI + [0.5, 0.5, 0.3], (n, 3))
    pos[: n // 4] = rng.normal([0.0, 0.0, 1.5], 0.2, (n // 4, 3))          # the cluster about insect 0
    pos[0] = [0.0, 0.0, 1.5]
    pos[n // 4: n // 4 + 6] = [[3.05, 0.3, 1.0], [-3.04, -0.2, 1.4], [0.4, 3.02, 2.0], [-0.3, -3.03, 1.2],
                               [1.0, 0.5, 3.03], [3.3, 3.3, 1.0]]            # across the box's faces
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    axes = np.column_stack([rng.uniform(0.04, 0.12, n), rng.uniform(0.015, 0.05, (n, 2))])
    g = rng.integers(0, groups, n)
    g[: n // 4] = np.where(rng.uniform(size=n // 4) < 0.7, 0, g[: n // 4])
    present = rng.uniform(size=n) > 0.15
    present[0] = True
    return np.column_stack([pos, quat]), axes, g, present


def scene_with_obstacles():
    return make_scene([{"kind": "sphere", "center_m": [1.2, 0.3, 1.5], "radius_m": 0.35},
                       {"kind": "box", "center_m": [-1.0, 1.2, 1.0], "half_size_m": [0.3, 0.5, 1.0]},
                       {"kind": "cylinder", "base_m": [0.3, -1.4, 0.0], "radius_m": 0.2, "height_m": 2.5}],
                      LO, HI, ground_height=0.0)


def render_both(scene, pose, axes, grid, res=24, near_m=0.0):
    """(scene-only depth, ids), (with insects depth, ids), the camera: float64 NumPy copies."""
    n = len(pose)
    cam = DepthCamera(scene, n, resolution=res, range_m=RANGE, hit_tolerance_m=TOL, near_m=near_m,
                      mount_m=np.column_stack([axes[:, 0], np.zeros((n, 2))]), body_semi_axes_m=axes,
                      max_steps=4000)
    state = torch.as_tensor(pose, dtype=torch.float64)
    alone = cam.render_pose(state).numpy().astype(float)[:, 0] * RANGE, cam.ids.numpy().copy()
    seen = cam.render_pose(state, insects=grid).numpy().astype(float)[:, 0] * RANGE, cam.ids.numpy().copy()
    return alone, seen, cam


def reference(cam, pose, axes, visible):
    """Per camera insect n, the brute-force body hits over the insects visible[n] (bool (N,))."""
    n, res = len(pose), cam.resolution
    rays_body = cam.ray_directions_body().reshape(-1, 3)
    rots = np.stack([ref.quat_matrix(q) for q in pose[:, 3:7]])
    t = np.full((n, res * res), np.inf)
    who = np.full((n, res * res), -1)
    for c in range(n):
        o = pose[c, :3] + rots[c] @ cam.mount[c].numpy()
        k = np.flatnonzero(visible[c])
        tc, kc = ray_ellipsoids(o, rays_body @ rots[c].T, pose[k, :3], rots[k], axes[k], cam.near_m, RANGE)
        t[c], who[c] = tc, np.where(kc >= 0, k[np.maximum(kc, 0)], -1)
    return t.reshape(n, res, res), who.reshape(n, res, res)


@pytest.mark.parametrize("seed,cell_m,near_m", [(1, None, 0.0), (2, 0.25, 0.0), (3, 0.25, 0.1)])
def test_every_pixel_is_the_nearer_of_the_scene_and_the_visible_bodies(ti64, seed, cell_m, near_m):
    scene = scene_with_obstacles()
    pose, axes, g, present = swarm(seed)
    n = len(pose)
    grid = InsectGrid(LO, HI, axes.max(1), n, groups=g, cell_m=cell_m, dtype=torch.float64)
    grid.rebuild(torch.as_tensor(pose[:, :3]), torch.as_tensor(present))
    (d0, i0), (d1, i1), cam = render_both(scene, pose, axes, grid, near_m=near_m)
    visible = (g[:, None] == g[None, :]) & present[None, :] & ~np.eye(n, dtype=bool)
    t_body, who = reference(cam, pose, axes, visible)
    body = t_body < d0 - 10 * TOL                     # a body nearer than the scene
    scene_first = d0 < t_body - 10 * TOL
    assert (body | scene_first).mean() > 0.999
    np.testing.assert_allclose(d1[body], t_body[body], rtol=0, atol=F32)
    np.testing.assert_array_equal(i1[body], L.insect_id(who[body]))
    np.testing.assert_allclose(d1[scene_first], d0[scene_first], rtol=0, atol=4 * TOL)
    np.testing.assert_array_equal(i1[scene_first], i0[scene_first])
    # the case is a real one: many bodies seen, from inside the cluster, and across the box's faces
    assert body.mean() > 0.015 and body[: n // 4].mean() > 0.05
    outside = np.flatnonzero(np.any((pose[:, :3] + axes.max(1)[:, None] > HI)
                                    | (pose[:, :3] - axes.max(1)[:, None] < LO), axis=1))
    assert np.isin(who[body], outside).any()
    # other groups and absent insects would have shown up had they been drawn
    t_all, _ = reference(cam, pose, axes, ~np.eye(n, dtype=bool))
    hidden = (t_all < t_body - 1e-3) & (t_all < d0 - 1e-3)
    assert hidden.sum() > 50
    assert np.all(d1[hidden] > t_all[hidden] + 1e-4)
    # nearest() lists obstacles only
    near_ids, _ = cam.nearest()
    assert int(near_ids.min()) >= L.MISS and int(near_ids.max()) < scene.n_obstacles


def test_a_body_straight_ahead_on_the_optical_axis(ti64):
    """Insect 1 turned 90 deg in yaw at distance D ahead of insect 0's camera: the centre pixel (odd
    resolution: its ray is the optical axis) reads D - b - mount exactly, with insect 1's code."""
    scene = make_scene([], LO, HI, ground_height=-10.0)
    a, b, c, d = 0.05, 0.02, 0.015, 1.7
    pose = np.array([[0.0, 0.0, 1.0, 1, 0, 0, 0], [d, 0.0, 1.0, *ref.quat_yaw_pitch(np.pi / 2, 0.0)]])
    axes = np.array([[a, b, c], [a, b, c]])
    grid = InsectGrid(LO, HI, axes.max(1), 2, dtype=torch.float64).rebuild(torch.as_tensor(pose[:, :3]))
    (d0, _), (d1, i1), _ = render_both(scene, pose, axes, grid, res=33)
    assert d0[0, 16, 16] == RANGE
    assert d1[0, 16, 16] == pytest.approx(d - b - a, abs=F32)
    assert i1[0, 16, 16] == L.insect_id(1) and L.insect_of_id(i1[0, 16, 16]) == 1
    assert i1[0, 0, 0] == L.MISS                              # the corner ray passes it
    assert d1[1, 16, 16] == RANGE                             # insect 1 looks away along +y
    assert i1[1, 16, 16] == L.MISS


def test_no_visible_insect_leaves_the_scene_image_bit_for_bit(ti64):
    """Insects given, but every other one absent or in another group, the camera inside its own body:
    depth and ids equal the scene-only render exactly."""
    scene = scene_with_obstacles()
    pose, axes, _, _ = swarm(5, n=60)
    n = len(pose)
    g = np.arange(n) % 2
    present = (np.arange(n) % 4) < 2                 # in group 0 only insects 0, 4, 8, ... present
    others = present & (g == 0)
    keep = np.flatnonzero(others)
    pose[keep[1:], :3] = [10.0, 10.0, 10.0]           # far outside the box, behind nothing
    grid = InsectGrid(LO, HI, axes.max(1), n, groups=g, dtype=torch.float64)
    grid.rebuild(torch.as_tensor(pose[:, :3]), torch.as_tensor(present & (g == 1)))
    cam = DepthCamera(scene, n, resolution=16, range_m=RANGE, body_semi_axes_m=axes)   # mount at the centre
    state = torch.as_tensor(pose)
    alone = cam.render_pose(state).clone(), cam.ids.clone()
    cam.ids.fill_(7)
    seen = cam.render_pose(state, insects=grid).clone(), cam.ids.clone()
    in_group_1 = torch.as_tensor(g == 1)
    assert not torch.equal(alone[0][in_group_1], seen[0][in_group_1])    # group 1 sees its own
    for k in (0, 1):
        assert torch.equal(alone[k][~in_group_1], seen[k][~in_group_1])


def test_the_renderer_draws_the_bodies_the_camera_sees(ti64):
    """Insect 0's camera and a third-person view from the same eye and axes: every body pixel of the
    renderer (shapes from the species, wings removed) is an insect pixel of the camera with the
    same insect and distance, and the other way round; both take the body from one helper."""
    from taichi_insect.physics.species import body_semi_axes_m, load_species
    from taichi_insect.render.poses import MAX_WINGS, InsectShapes
    from taichi_insect.render.render import Renderer, ViewCamera

    species = [load_species("hoverfly"), load_species("morpho")]
    index = np.array([0, 1, 0, 1, 0, 1, 0])
    shapes = InsectShapes.concat([InsectShapes.from_species(species[k], 1) for k in index])
    axes = body_semi_axes_m(species, index)
    np.testing.assert_array_equal(shapes.semi_axes_m, axes)
    shapes.wing_span_m[:] = 0.0                                 # bodies only
    scene = make_scene([], LO, HI, ground_height=0.0)
    rng = np.random.default_rng(3)
    n = len(index)
    quat = rng.normal(size=(n, 4))
    quat[0] = ref.quat_yaw_pitch(0.3, 0.1)
    rot0 = ref.quat_matrix(quat[0])
    eye = np.array([0.0, 0.0, 1.2]) + rot0 @ shapes.camera_mount_m[0]
    pos = eye + (rot0 @ np.column_stack([rng.uniform(0.04, 0.15, n), rng.uniform(-0.04, 0.04, (n, 2))]).T).T
    pos[0] = [0.0, 0.0, 1.2]
    pose = np.column_stack([pos, quat / np.linalg.norm(quat, axis=1, keepdims=True)])
    res = 48
    cam = DepthCamera(scene, n, resolution=res, range_m=RANGE, mount_m=shapes.camera_mount_m,
                      body_semi_axes_m=axes)
    grid = InsectGrid(LO, HI, axes.max(1), n, dtype=torch.float64).rebuild(torch.as_tensor(pos))
    depth = cam.render_pose(torch.as_tensor(pose), insects=grid)[0, 0].numpy() * RANGE
    ids = cam.ids[0].numpy()
    view = ViewCamera(eye, -rot0[:, 1], rot0[:, 2], rot0[:, 0], 90.0, res, res)
    others = pose.copy()
    others[0, :3] = 100.0                      # the renderer draws every insect: not the eye's own
    frame = Renderer(scene, shapes, res, res, range_m=RANGE).render(view, others,
                                                                   np.tile(np.eye(3), (n, MAX_WINGS, 1, 1)))
    body = frame.pix_class == L.PIX_BODY
    assert body.mean() > 0.02
    np.testing.assert_array_equal(ids <= L.INSECT_ID0, body)
    np.testing.assert_array_equal(L.insect_of_id(ids[body]), frame.pix_index[body])
    np.testing.assert_allclose(depth[body], frame.zbuf[body], rtol=1e-6)


def test_group_boxes_bound_each_groups_listed_bodies(ti64):
    """The walk's per-group boxes: min and max of the listed (present) insects' centres -+ their
    radius, each group alone; a group with none listed is put far away."""
    from taichi_insect.scenes.camera import FAR_M, group_boxes

    pose, axes, g, present = swarm(4, n=90, groups=4)
    present[g == 3] = False
    radius = axes.max(1) * 1.5
    grid = InsectGrid(LO, HI, radius, 90, groups=g, dtype=torch.float64)
    grid.rebuild(torch.as_tensor(pose[:, :3]), torch.as_tensor(present))
    box = group_boxes(grid, torch.as_tensor(pose[:, :3])).numpy()
    for k in range(3):
        sel = present & (g == k)
        np.testing.assert_allclose(box[k, :3], (pose[sel, :3] - radius[sel, None]).min(0), rtol=0, atol=1e-15)
        np.testing.assert_allclose(box[k, 3:], (pose[sel, :3] + radius[sel, None]).max(0), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(box[3], np.full(6, FAR_M))


def test_bad_insect_arguments_are_refused(ti64):
    scene = make_scene([], LO, HI)
    pose = torch.zeros((3, 7), dtype=torch.float64)
    pose[:, 3] = 1.0
    grid = InsectGrid(LO, HI, 0.05, 3, dtype=torch.float64).rebuild(pose[:, :3])
    with pytest.raises(ValueError, match="body_semi_axes_m"):
        DepthCamera(scene, 3, resolution=4).render_pose(pose, insects=grid)
    with pytest.raises(ValueError, match="holds 4 insects"):
        DepthCamera(scene, 3, resolution=4, body_semi_axes_m=[0.05, 0.02, 0.02]).render_pose(
            pose, insects=InsectGrid(LO, HI, 0.05, 4))
    with pytest.raises(ValueError, match="radius"):
        DepthCamera(scene, 3, resolution=4, body_semi_axes_m=[0.08, 0.02, 0.02]).render_pose(
            pose, insects=grid)
    with pytest.raises(ValueError, match="finite and > 0"):
        DepthCamera(scene, 3, resolution=4, body_semi_axes_m=[0.05, 0.0, 0.02])


def test_an_env_with_an_insect_grid_shows_its_insects_in_the_depth_image(f32):
    """(Last in this module: envs run in float32.) The env's depth term passes `env.insect_grid` (when
    it has one) to the camera: insect 1 put just ahead of insect 0's head appears in insect 0's
    image; without the grid it does not."""
    from taichi_insect.rl import make
    from taichi_insect.rl.env import observations

    env = make("avoid", num_envs=2, species=("hoverfly",), image_size=9)
    env.reset(seed=0)
    state = env.sim.state
    ahead = torch.zeros(3, dtype=state.dtype, device=state.device)
    ahead[0] = 0.1
    q = state[0, 3:7].double().cpu().numpy()
    state[1, :3] = state[0, :3] + torch.as_tensor(ref.quat_matrix(q) @ ahead.double().cpu().numpy(),
                                                  dtype=state.dtype, device=state.device)
    before = env.camera.render_pose(state).clone()
    assert bool((env.camera.ids[0] > L.INSECT_ID0).all())
    lo, hi = env.scene.bounds_min, env.scene.bounds_max
    axes = env.camera.semi_axes
    env.insect_grid = InsectGrid(lo, hi, axes.max(1).values, 2, device=state.device, dtype=axes.dtype)
    env.insect_grid.rebuild(state[:, :3])
    observations.observe(env, env.observation_terms)    # as a step ends: the depth term renders
    assert int(env.camera.ids[0, 4, 4]) == L.insect_id(1)
    assert float(env.obs["depth"][0, 0, 4, 4]) < float(before[0, 0, 4, 4])
