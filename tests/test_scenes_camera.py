"""Depth camera: analytic depths, misses, instance ids, grid == brute force, nearest instances."""

import numpy as np
import pytest
import scene_refs as ref

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes import make_scene
from taichi_insect.scenes.camera import DepthCamera

RANGE = 5.0
TOL = 1e-6
BOUNDS = ([-6, -6, -1], [6, 6, 6])


def shoot(scene, position, quat, res=24, fov=90.0, accelerated=True, ground_far=True):
    cam = DepthCamera(scene, 1, resolution=res, fov_deg=fov, range_m=RANGE, hit_tolerance_m=TOL,
                      accelerated=accelerated)
    depth = cam.render(np.array([position], float), np.array([quat], float))
    rays = cam.ray_directions_body() @ ref.quat_matrix(quat).T
    return depth[0, 0].numpy().astype(float), cam.ids[0].numpy(), rays, cam


def check_against(depth, ids, analytic, want_id):
    """Analytic distances (inf = no hit): hits match within 1e-3 relative, the rest read 1."""
    hit = np.isfinite(analytic) & (analytic < RANGE)
    assert hit.sum() > 10 and (~hit).sum() > 10
    np.testing.assert_allclose(depth[hit] * RANGE, analytic[hit], rtol=1e-3)
    assert np.all(ids[hit] == want_id)
    assert np.all(depth[~hit] == 1.0) and np.all(ids[~hit] == L.MISS)


POSES = {"ahead": (0.0, 0.0), "off_axis": (0.35, -0.25)}


@pytest.mark.parametrize("pose", POSES)
def test_sphere(ti64, pose):
    c = np.array([2.0, 0.3, 2.0])
    scene = make_scene([{"kind": "sphere", "center_m": c.tolist(), "radius_m": 0.6}], *BOUNDS,
                       ground_height=-20)
    o = np.array([0.0, 0.0, 2.0])
    depth, ids, rays, _ = shoot(scene, o, ref.quat_yaw_pitch(*POSES[pose]))
    check_against(depth, ids, ref.ray_sphere(o, rays, c, 0.6), 0)


@pytest.mark.parametrize("pose", POSES)
def test_box_face(ti64, pose):
    lo, hi = np.array([1.5, -0.8, 1.2]), np.array([2.5, 0.6, 2.5])
    scene = make_scene([{"kind": "box", "center_m": ((lo + hi) / 2).tolist(),
                         "half_size_m": ((hi - lo) / 2).tolist()}], *BOUNDS, ground_height=-20)
    o = np.array([0.0, 0.0, 2.0])
    depth, ids, rays, _ = shoot(scene, o, ref.quat_yaw_pitch(*POSES[pose]))
    check_against(depth, ids, ref.ray_box(o, rays, lo, hi), 0)


@pytest.mark.parametrize("pose", POSES)
def test_cylinder(ti64, pose):
    base = np.array([2.2, -0.2, -1.0])
    scene = make_scene([{"kind": "cylinder", "base_m": base.tolist(), "radius_m": 0.4, "height_m": 7.0}],
                       *BOUNDS, ground_height=-20)
    o = np.array([0.0, 0.0, 2.0])
    depth, ids, rays, _ = shoot(scene, o, ref.quat_yaw_pitch(*POSES[pose]), fov=60.0)
    check_against(depth, ids, ref.ray_vertical_cylinder(o, rays, base, 0.4, 7.0), 0)


@pytest.mark.parametrize("pose", {"down": (0.0, -0.6), "off_axis": (0.8, -0.3)}.items())
def test_ground_plane(ti64, pose):
    scene = make_scene([], *BOUNDS, ground_height=0.25)
    o = np.array([0.0, 0.0, 1.0])
    depth, ids, rays, _ = shoot(scene, o, ref.quat_yaw_pitch(*pose[1]))
    with np.errstate(divide="ignore"):
        analytic = np.where(rays[..., 2] < 0, (0.25 - o[2]) / rays[..., 2], np.inf)
    check_against(depth, ids, analytic, L.GROUND)


def test_ids_of_two_obstacles(ti64):
    obs = [{"kind": "sphere", "center_m": [2.0, 0.8, 2.0], "radius_m": 0.5},
           {"kind": "box", "center_m": [2.0, -0.8, 2.0], "half_size_m": [0.37, 0.41, 0.43]}]
    scene = make_scene(obs, *BOUNDS, ground_height=-20)
    o = np.array([0.0, 0.0, 2.0])
    depth, ids, rays, cam = shoot(scene, o, [1.0, 0, 0, 0], res=32)
    t0 = ref.ray_sphere(o, rays, np.array([2.0, 0.8, 2.0]), 0.5)
    t1 = ref.ray_box(o, rays, np.array([1.63, -1.21, 1.57]), np.array([2.37, -0.39, 2.43]))
    want = np.where(np.isfinite(t0), 0, np.where(np.isfinite(t1), 1, L.MISS))
    np.testing.assert_array_equal(ids, want)
    assert ids[16, 9] == 0 and ids[16, 22] == 1   # body +y (left) is image left
    near_ids, near_depth = cam.nearest()
    assert near_ids[0, :2].tolist() in ([0, 1], [1, 0]) and np.all(near_ids[0, 2:].numpy() == L.MISS)
    for k in range(2):
        oid = int(near_ids[0, k])
        assert near_depth[0, k].item() == pytest.approx(depth[ids == oid].min(), abs=0)


def random_scene(seed, count):
    rng = np.random.default_rng(seed)
    obs = []
    for _ in range(count):
        x, y = rng.uniform(-4.5, 4.5, 2)
        k = rng.integers(0, 7)
        s = rng.uniform(0.1, 0.4)
        if k == 0:
            obs.append({"kind": "sphere", "center_m": [x, y, rng.uniform(0.5, 3)], "radius_m": s})
        elif k == 1:
            obs.append({"kind": "box", "center_m": [x, y, 1.0], "half_size_m": [s, 0.5 * s, 1.0],
                        "yaw_deg": rng.uniform(0, 90)})
        elif k == 2:
            obs.append({"kind": "cylinder", "base_m": [x, y, 0.0], "radius_m": s, "height_m": 2.5})
        elif k in (3, 4):
            d = rng.normal(size=3) * 0.6
            obs.append({"kind": "oriented_cylinder" if k == 3 else "capsule", "start_m": [x, y, 1.5],
                        "end_m": [x + d[0], y + d[1], 1.5 + d[2]], "radius_m": 0.3 * s})
        elif k == 5:
            obs.append({"kind": "tree", "base_m": [x, y, 0.0], "trunk_height_m": 1.5,
                        "trunk_radius_m": 0.3 * s,
                        "canopy_radius_m": s + 0.2, "branches": 3, "branch_length_m": 0.6,
                        "branch_radius_m": 0.05})
        else:
            obs.append({"kind": "flower", "base_m": [x, y, 0.0], "stem_height_m": 0.6, "stem_radius_m": 0.02,
                        "head_radius_m": 0.06, "petals": 6, "petal_length_m": 0.15, "petal_radius_m": 0.03})
    return make_scene(obs, [-6, -6, 0], [6, 6, 5], ground_height=0.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_grid_equals_brute_force(ti64, seed):
    """Identical images once no ray runs out of steps; at the default step limit a few
    grazing rays (< 0.2 %) stop at slightly different points along their surface."""
    scene = random_scene(seed, 150)
    rng = np.random.default_rng(seed)
    n = 6
    pos = np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(0.3, 2.5, n)])
    quat = np.stack([ref.quat_yaw_pitch(rng.uniform(-3, 3), rng.uniform(-0.5, 0.5)) for _ in range(n)])
    for steps in (4000, 192):
        out = {}
        for acc in (True, False):
            cam = DepthCamera(scene, n, resolution=32, range_m=RANGE, hit_tolerance_m=TOL, accelerated=acc,
                              max_steps=steps)
            cam.render(pos, quat)
            near = [t.numpy().copy() for t in cam.nearest()]
            out[acc] = cam.depth.numpy().copy(), cam.ids.numpy().copy(), near
        (d1, i1, n1), (d0, i0, n0) = out[True], out[False]
        assert (i1 >= 0).mean() > 0.2
        np.testing.assert_array_equal(i1, i0)
        same = np.abs(d1 - d0) <= 4 * TOL / RANGE
        if steps == 4000:
            assert same.all()
            np.testing.assert_array_equal(n1[0], n0[0])
        else:
            assert same.mean() > 0.998 and np.abs(d1 - d0).max() < 1e-3


def test_pose_rows_and_inside_obstacle(ti64):
    scene = make_scene([{"kind": "sphere", "center_m": [0.0, 0.0, 2.0], "radius_m": 0.5}], *BOUNDS)
    cam = DepthCamera(scene, 2, resolution=8, range_m=RANGE, mount_m=[0.01, 0.0, 0.0])
    import torch

    state = torch.zeros((2, 13), dtype=torch.float64)
    state[:, 3] = 1.0
    state[0, :3] = torch.tensor([0.0, 0.0, 2.0])    # inside the sphere: depth 0
    state[1, :3] = torch.tensor([-3.0, 0.0, 4.5])   # looking along +x above everything
    depth = cam.render_pose(state)
    assert torch.all(depth[0] == 0.0) and torch.all(cam.ids[0] == 0)
    assert torch.all(depth[1, 0, :4] == 1.0)


def test_masked_render_updates_only_the_masked_insects(ti64):
    import torch

    scene = make_scene([{"kind": "sphere", "center_m": [1.0, 0.0, 1.0], "radius_m": 0.4}], *BOUNDS)
    cam = DepthCamera(scene, 3, resolution=12, range_m=RANGE)
    a = torch.zeros((3, 13), dtype=torch.float64)
    a[:, 3] = 1.0
    a[:, 2] = 1.0                                     # all three look at the sphere
    b = a.clone()
    b[:, 0] = -2.5                                    # farther back: a different image
    first = cam.render_pose(a).clone()
    full_b = DepthCamera(scene, 3, resolution=12, range_m=RANGE).render_pose(b).clone()
    assert not torch.equal(first, full_b)
    got = cam.render_pose(b, mask=torch.tensor([False, True, False])).clone()
    assert torch.equal(got[1], full_b[1])
    assert torch.equal(got[0], first[0]) and torch.equal(got[2], first[2])
