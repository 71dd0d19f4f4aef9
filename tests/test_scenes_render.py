"""Renders: an insect at a known pose lands where projected; files exist with the right size."""

import argparse
import json

import cv2
import numpy as np
import pytest

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.physics.species import load_species
from taichi_insect.render.poses import MAX_WINGS, InsectShapes, Trajectory, straight_flight, wing_matrix
from taichi_insect.render.render import Renderer, ViewCamera, depth_mosaic
from taichi_insect.scenes import load_scene, make_scene


@pytest.fixture(scope="module")
def hoverfly():
    return load_species("hoverfly")


def test_wing_matrix_conventions():
    np.testing.assert_allclose(wing_matrix(0, 0, 0, 0, right=False), np.eye(3), atol=1e-15)
    right = wing_matrix(0, 0, 0, 0, right=True)
    np.testing.assert_allclose(right, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    for r in (False, True):
        m = wing_matrix(0.7, -0.2, 0.4, -0.8, right=r)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)


def test_insect_at_known_pose_lands_at_projected_pixel(ti64, hoverfly):
    scene = make_scene([{"kind": "sphere", "center_m": [0.5, 0.5, 0.3], "radius_m": 0.1}],
                       [-1, -1, 0], [1, 1, 1])
    shapes = InsectShapes.from_species(hoverfly, 1)
    pos = np.array([0.1, -0.05, 0.4])
    pose = np.concatenate([pos, [1.0, 0, 0, 0]])[None]
    wings = np.tile(np.eye(3), (1, MAX_WINGS, 1, 1))       # wings spread flat, left wing along +y
    view = ViewCamera.look_at(pos + [0.0, 0.0, 0.06], pos, 96, 72, fov_deg=40.0, up=(1.0, 0.0, 0.0))
    frame = Renderer(scene, shapes, 96, 72).render(view, pose, wings)
    assert frame.image.shape == (72, 96, 3) and frame.image.std() > 5
    (col, row), = np.round(view.project(pos[None])[0]).astype(int)
    assert frame.pix_class[row, col] == L.PIX_BODY and frame.pix_index[row, col] == 0
    pair = hoverfly.wing_pairs[0]
    r = 0.5 * (pair.planform.root + pair.planform.tip)
    x_le, x_te = pair.planform.edges(r)
    mid = pos + pair.hinge_left_m + [0.5 * (x_le + x_te), r, 0.0]
    (col, row), = np.round(view.project(mid[None])[0]).astype(int)
    assert frame.pix_class[row, col] == L.PIX_WING
    assert frame.pix_class[0, 0] == L.PIX_GROUND
    assert frame.zbuf[72 // 2, 96 // 2] == pytest.approx(0.06 - shapes.semi_axes_m[0, 2], rel=0.05)


def test_render_command_writes_files(ti64, tmp_path, capsys):
    from taichi_insect.apps.scenes_cli import add_commands

    parser = argparse.ArgumentParser()
    add_commands(parser.add_subparsers(dest="command"))
    out = tmp_path / "r"
    args = parser.parse_args(["render", "--scene", "garden", "--species", "hoverfly", "-n", "3",
                              "--seconds", "0.2", "--fps", "20", "--width", "80", "--height", "48",
                              "--out", str(out), "--json"])
    assert args.func(args) == 0
    result = json.loads(capsys.readouterr().out)
    frames = sorted((out / "frames").glob("*.png"))
    assert len(frames) == result["n_frames"] == 4
    img = cv2.imread(str(frames[-1]))
    assert img.shape == (48, 80, 3) and img.std() > 5
    cap = cv2.VideoCapture(result["video"])
    ok, first = cap.read()
    assert ok and first.shape == (48, 80, 3)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    mosaic = cv2.imread(result["depth_mosaic"], cv2.IMREAD_GRAYSCALE)
    assert mosaic is not None and mosaic.std() > 1


def test_mosaic_layout(tmp_path):
    import torch

    depth = torch.rand((5, 1, 8, 8))
    info = depth_mosaic(depth, tmp_path / "m.png", pixel_scale=2)
    img = cv2.imread(info["png"], cv2.IMREAD_GRAYSCALE)
    assert info["grid"] == [2, 3] and img.shape == (2 + 2 * 18, 2 + 3 * 18)


def test_straight_flight_stops_on_contact(ti64, hoverfly):
    scene = load_scene("pillars")
    shapes, traj = straight_flight(scene, hoverfly, 2, 0.2, 10, seed=0, speed_m_s=3.0)
    assert isinstance(traj, Trajectory) and traj.position_m.shape == (2, 2, 3)
    step = np.linalg.norm(traj.position_m[1] - traj.position_m[0], axis=1)
    np.testing.assert_allclose(step, 0.3)
    scene = make_scene([{"kind": "box", "center_m": [0.3, 0.0, 1.0], "half_size_m": [0.05, 2.0, 0.9]}],
                       [-1, -3, 0], [1, 3, 2])
    raw = dict(scene.__dict__)
    raw.update(spawns=np.array([[[0.0, -0.1, 1.0], [0.0, 0.1, 1.0]]]), goals=np.array([[1.0, 0.0, 1.0, 0.1]]))
    scene = type(scene)(**raw)
    _, traj = straight_flight(scene, hoverfly, 1, 1.0, 20, speed_m_s=1.0)
    assert traj.contact[-1, 0] and traj.position_m[-1, 0, 0] < 0.3
    np.testing.assert_array_equal(traj.position_m[-1], traj.position_m[-2])


def test_camera_bench_tiny(ti64):
    from taichi_insect.apps.bench_scenes import camera_bench

    result = camera_bench(counts=(10, 40), insects=(2,), resolution=8, min_time_s=0.0, swarm=(8, 24),
                          swarm_repeats=2)
    text = json.dumps(result)
    assert "brute_force_rays_per_s" in text
    assert all(r["accelerated_rays_per_s"]["2"] > 0 for r in result["rows"])
    seen = result["insects_in_view"]
    assert [(r["box"], r["insects"]) for r in seen["rows"]] == [("spread", 8), ("spread", 24), ("dense", 8),
                                                                 ("dense", 24)]
    for r in seen["rows"]:
        assert r["with_over_without"] == pytest.approx(r["with_insects_s"] / r["without_insects_s"])
        assert len(r["with_over_without_repeats"]) == 2 and r["rebuild_s"] >= 0
        assert 0 <= r["insect_pixel_fraction"] <= r["images_seeing_insects"] <= 1
    assert seen["target"]["insects"] == 24 and set(seen["target"]["ratio"]) == {"spread", "dense"}


def test_insect_tiles_give_the_same_picture_as_testing_every_insect(ti64):
    """A swarm in front of, beside, behind and around the camera: binning the insects over
    16-pixel tiles changes no pixel, depth, class or index against testing all of them."""
    from taichi_insect.physics.species import load_species
    from taichi_insect.render.poses import straight_flight
    from taichi_insect.render.render import Renderer, ViewCamera
    from taichi_insect.scenes.scene import load_scene

    scene = load_scene("pillars")
    shapes, traj = straight_flight(scene, load_species("morpho"), 60, 0.05, 40.0, seed=4)
    g = np.random.default_rng(2)
    view = ViewCamera.look_at([0.0, -3.0, 1.2], [0.0, 0.0, 1.0], 160, 96)
    pose = traj.pose(0).copy()
    pose[:, :3] = view.eye + g.normal(0, 1.0, (60, 3)) + 2.0 * view.forward  # many in view
    pose[:5, :3] = view.eye + g.normal(0, 0.03, (5, 3))  # around the eye
    pose[5:10, :3] = view.eye - 2.0 * view.forward + g.normal(0, 0.3, (5, 3))  # behind
    frames = []
    for binned in (True, False):
        r = Renderer(scene, shapes, 160, 96, insect_scale=4.0, insect_tiles=binned)
        frames.append(r.render(view, pose, traj.wing_rotation[0]))
    a, b = frames
    assert (a.pix_class >= 3).sum() > 200  # insects are drawn
    assert np.array_equal(a.image, b.image) and np.array_equal(a.zbuf, b.zbuf)
    assert np.array_equal(a.pix_class, b.pix_class) and np.array_equal(a.pix_index, b.pix_index)
