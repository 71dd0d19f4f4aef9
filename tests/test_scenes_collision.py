"""Collisions: separated and touching bodies, ground contact, grid == brute force."""

import numpy as np
import pytest
import scene_refs as ref

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes import load_scene, make_scene
from taichi_insect.scenes.collision import SceneCollider

AXES = [0.007, 0.002, 0.0015]   # semi-axes (m), body x, y, z


def check(scene, pos, quat, margin=0.05, accelerated=True):
    col = SceneCollider(scene, AXES, len(pos), margin_m=margin, accelerated=accelerated)
    return col.check(np.asarray(pos, float), np.asarray(quat, float))


@pytest.fixture(scope="module")
def sphere_scene():
    return make_scene([{"kind": "sphere", "center_m": [0.1, 0.0, 1.0], "radius_m": 0.05}],
                      [-1, -1, 0], [1, 1, 2])


def test_separated_and_touching_sphere(ti64, sphere_scene):
    # nose pointing at the sphere: gap = distance - sphere radius - a
    gaps = np.array([0.01, 1e-4, -1e-4, -0.002])
    x = 0.1 - 0.05 - AXES[0] - gaps
    pos = np.column_stack([x, np.zeros(4), np.ones(4)])
    c = check(sphere_scene, pos, np.tile([1.0, 0, 0, 0], (4, 1)))
    np.testing.assert_allclose(c.clearance_m.numpy(), gaps, atol=1e-9)
    assert c.contact.tolist() == [False, False, True, True]
    np.testing.assert_allclose(c.penetration_m.numpy(), np.maximum(-gaps, 0), atol=1e-9)
    assert c.nearest_id.tolist() == [0, 0, 0, 0]


def test_side_on_uses_the_capsule_radius(ti64, sphere_scene):
    # body turned 90 deg in yaw: its side (radius max(b, c)) faces the sphere
    q = ref.quat_yaw_pitch(np.pi / 2, 0.0)
    pos = [[0.1 - 0.05 - AXES[1] - 0.003, 0.0, 1.0]]
    c = check(sphere_scene, pos, [q])
    assert c.clearance_m.item() == pytest.approx(0.003, abs=1e-9)


def test_ground_contact(ti64):
    scene = make_scene([], [-1, -1, 0], [1, 1, 2], ground_height=0.2)
    level = [1.0, 0, 0, 0]
    nose_down = ref.quat_yaw_pitch(0.0, -np.pi / 2)
    z = 0.2 + np.array([AXES[2] + 0.001, AXES[2] - 0.0005, AXES[0] + 0.001, AXES[0] - 0.002])
    pos = np.column_stack([np.zeros(4), np.zeros(4), z])
    c = check(scene, pos, [level, level, nose_down, nose_down])
    np.testing.assert_allclose(c.clearance_m.numpy(), [0.001, -0.0005, 0.001, -0.002], atol=1e-9)
    assert c.contact.tolist() == [False, True, False, True]
    assert c.nearest_id.tolist() == [L.GROUND] * 4
    far = check(scene, [[0.0, 0.0, 1.5]], [level], margin=0.05)
    assert far.clearance_m.item() == pytest.approx(0.05) and far.nearest_id.item() == L.MISS
    out = check(scene, [[0.0, 0.0, 2.5]], [level])
    assert out.out_of_bounds.item()


def test_grid_equals_brute_force(ti64):
    scene = load_scene("garden")
    rng = np.random.default_rng(3)
    n = 400
    pos = np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(0.0, 2.0, n)])
    quat = rng.normal(size=(n, 4))
    a = check(scene, pos, quat, margin=0.3, accelerated=True)
    b = check(scene, pos, quat, margin=0.3, accelerated=False)
    np.testing.assert_allclose(a.clearance_m.numpy(), b.clearance_m.numpy(), atol=1e-12)
    np.testing.assert_array_equal(a.nearest_id.numpy(), b.nearest_id.numpy())
    assert 0 < a.contact.sum() < n
