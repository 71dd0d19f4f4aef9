"""SDF helpers against closest-point NumPy references: distances, signs, gradients, unions."""

import numpy as np
import pytest
import scene_refs as ref

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes import make_scene

OBSTACLES = [
    {"kind": "sphere", "center_m": [0.3, -0.2, 1.0], "radius_m": 0.4},
    {"kind": "box", "center_m": [-0.5, 0.4, 0.8], "half_size_m": [0.3, 0.2, 0.5], "yaw_deg": 30.0},
    {"kind": "cylinder", "base_m": [0.6, 0.6, 0.2], "radius_m": 0.25, "height_m": 1.2},
    {"kind": "oriented_cylinder", "start_m": [-0.6, -0.6, 0.3], "end_m": [0.1, -0.3, 1.4], "radius_m": 0.2},
    {"kind": "capsule", "start_m": [0.0, 0.8, 0.5], "end_m": [-0.7, 0.2, 1.5], "radius_m": 0.15},
    {"kind": "tree", "base_m": [0.0, 0.0, 0.0], "trunk_height_m": 1.0, "trunk_radius_m": 0.08,
     "canopy_radius_m": 0.4, "branches": 3, "branch_length_m": 0.5, "branch_radius_m": 0.04, "yaw_deg": 20.0},
    {"kind": "flower", "base_m": [0.2, 0.1, 0.0], "stem_height_m": 0.5, "stem_radius_m": 0.02,
     "head_radius_m": 0.06, "petals": 5, "petal_length_m": 0.15, "petal_radius_m": 0.03, "yaw_deg": 10.0},
]


def tree_parts(ob):
    b = np.array(ob["base_m"])
    h, yaw = ob["trunk_height_m"], np.radians(ob["yaw_deg"])
    root = b + [0, 0, L.BRANCH_HEIGHT * h]
    tips = ref.spokes(root, ob["branches"], ob["branch_length_m"], yaw, L.BRANCH_ELEVATION)
    parts = [lambda p: ref.cylinder_vertical(p, b, ob["trunk_radius_m"], h),
             lambda p: ref.sphere(p, b + [0, 0, h], ob["canopy_radius_m"])]
    parts += [lambda p, t=t: ref.capsule(p, root, t, ob["branch_radius_m"]) for t in tips]
    return parts


def flower_parts(ob):
    b = np.array(ob["base_m"])
    head = b + [0, 0, ob["stem_height_m"]]
    tips = ref.spokes(head, ob["petals"], ob["petal_length_m"], np.radians(ob["yaw_deg"]), L.PETAL_ELEVATION)
    parts = [lambda p: ref.cylinder_vertical(p, b, ob["stem_radius_m"], ob["stem_height_m"]),
             lambda p: ref.sphere(p, head, ob["head_radius_m"])]
    parts += [lambda p, t=t: ref.capsule(p, head, t, ob["petal_radius_m"]) for t in tips]
    return parts


def reference(ob, p):
    k = ob["kind"]
    if k == "sphere":
        return ref.sphere(p, np.array(ob["center_m"]), ob["radius_m"])
    if k == "box":
        return ref.box(p, np.array(ob["center_m"]), np.array(ob["half_size_m"]), np.radians(ob["yaw_deg"]))
    if k == "cylinder":
        return ref.cylinder_vertical(p, np.array(ob["base_m"]), ob["radius_m"], ob["height_m"])
    if k == "oriented_cylinder":
        return ref.cylinder(p, np.array(ob["start_m"]), np.array(ob["end_m"]), ob["radius_m"])
    if k == "capsule":
        return ref.capsule(p, np.array(ob["start_m"]), np.array(ob["end_m"]), ob["radius_m"])
    parts = tree_parts(ob) if k == "tree" else flower_parts(ob)
    return np.min([f(p) for f in parts], axis=0)


@pytest.fixture(scope="module")
def table(ti64):
    import torch

    from taichi_insect.kernels.sdf import sdf_table

    scene = make_scene(OBSTACLES, [-2, -2, -1], [2, 2, 3], ground_height=-0.5)
    rng = np.random.default_rng(5)
    pts = rng.uniform([-1.2, -1.2, -0.3], [1.2, 1.2, 2.0], (600, 3))

    def run(points):
        out = torch.zeros((len(points), scene.n_obstacles + 2), dtype=torch.float64)
        sdf_table(torch.as_tensor(scene.kinds), torch.as_tensor(scene.params), scene.ground_height,
                  torch.as_tensor(points), out)
        return out.numpy()

    return scene, pts, run


@pytest.mark.parametrize("m", range(len(OBSTACLES)))
def test_distance_and_sign_match_reference(table, m):
    scene, pts, run = table
    got = run(pts)[:, m]
    want = reference(OBSTACLES[m], pts)
    tol = 1e-9
    np.testing.assert_allclose(got, want, atol=tol)
    assert np.all(np.sign(got[np.abs(want) > tol]) == np.sign(want[np.abs(want) > tol]))


def test_capsule_against_dense_segment_samples(table):
    scene, pts, run = table
    ob = OBSTACLES[4]
    want = ref.capsule_sampled(pts[:100], np.array(ob["start_m"]), np.array(ob["end_m"]), ob["radius_m"])
    np.testing.assert_allclose(run(pts[:100])[:, 4], want, atol=1e-4)


@pytest.mark.parametrize("m", range(len(OBSTACLES)))
def test_gradient_norm_is_one_outside(table, m):
    scene, pts, run = table
    h = 1e-5
    d0 = run(pts)[:, m]
    grad = np.stack([(run(pts + h * e)[:, m] - run(pts - h * e)[:, m]) / (2 * h) for e in np.eye(3)], -1)
    norm = np.linalg.norm(grad, axis=1)
    outside = d0 > 1e-3
    assert outside.sum() > 50
    assert np.mean(np.abs(norm[outside] - 1.0) < 1e-3) > 0.97


def test_union_is_the_minimum(table):
    scene, pts, run = table
    out = run(pts)
    np.testing.assert_array_equal(out[:, -1], out[:, :-1].min(axis=1))
    np.testing.assert_allclose(out[:, -2], pts[:, 2] + 0.5)


@pytest.mark.parametrize("m", [5, 6])
def test_compounds_contain_their_parts(table, m):
    scene, pts, run = table
    ob = OBSTACLES[m]
    parts = tree_parts(ob) if ob["kind"] == "tree" else flower_parts(ob)
    rng = np.random.default_rng(m)
    dense = rng.uniform(scene.boxes[m, 0], scene.boxes[m, 1], (4000, 3))
    got = run(dense)[:, m]
    for f in parts:
        inside = f(dense) < -1e-4
        assert inside.any()
        assert np.all(got[inside] < 0.0)
    np.testing.assert_allclose(got, np.min([f(dense) for f in parts], axis=0), atol=1e-9)
