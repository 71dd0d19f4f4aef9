"""The demo swarm's display poses: interpolation between control steps and freezing at episode end."""

import numpy as np

from taichi_insect.physics.kinematics import PHASE
from taichi_insect.rl.eval.swarm import SpeciesFlight, display_poses


def _flight(period, steps, n=3, frozen=(-1, 2, -1)):
    t = np.arange(steps + 1) * period
    pos = [np.stack([np.array([k * 1.0, i, 0.0]) for i in range(n)]) for k in range(steps + 1)]
    yaw = lambda a: np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])  # noqa: E731
    quat = [np.stack([yaw(0.2 * k)] * n) for k in range(steps + 1)]
    wb = []
    for k in range(steps + 1):
        w = np.zeros((n, 2, 10))
        w[..., PHASE] = t[k] * 7.0  # 7 wingbeats per second
        wb.append(w)
    return SpeciesFlight("x", "-", "goal", None, None, period, pos, quat, wb,
                         np.array(frozen), np.zeros(n, bool), {})


def test_display_poses_interpolate_between_control_steps():
    f = _flight(period=0.1, steps=4)
    times = np.array([0.0, 0.05, 0.1, 0.125, 0.4])
    p, q, w = display_poses(f, times)
    assert p.shape == (5, 3, 3) and q.shape == (5, 3, 4) and w.shape == (5, 3, 2, 10)
    np.testing.assert_allclose(p[:, 0, 0], [0.0, 0.5, 1.0, 1.25, 4.0])
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0)
    np.testing.assert_allclose(w[:, 0, 0, PHASE], 7.0 * times)  # the wings keep flapping between steps
    # yaw between steps lies between the neighbours' yaw
    yaw = 2 * np.arctan2(q[:, 0, 3], q[:, 0, 0])
    assert 0.0 < yaw[1] < 0.2 and 0.2 < yaw[3] < 0.4


def test_display_poses_freeze_an_insect_after_its_episode():
    f = _flight(period=0.1, steps=4, frozen=(-1, 2, -1))
    p, _, w = display_poses(f, np.array([0.0, 0.05, 0.1, 0.2, 0.35]))
    # insect 1's episode ended at step 2 (its recorded step 2 is already the re-spawned one):
    # it holds the pose of step 1
    np.testing.assert_allclose(p[:, 1, 0], [0.0, 0.5, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(p[:, 0, 0], [0.0, 0.5, 1.0, 2.0, 3.5])
    assert w[-1, 1, 0, PHASE] == w[2, 1, 0, PHASE]


def test_demo_end_to_end_at_a_tiny_size(tmp_path, capsys):
    from taichi_insect import backend, jsonio
    from taichi_insect.apps.cli import main

    out = tmp_path / "demo"
    try:
        assert main(["demo", "--out", str(out), "--insects", "4", "--seconds", "0.2", "--no-progress",
                     "--json"]) == 0
    finally:
        backend.ensure(precision="f64", arch="cpu")
    printed = capsys.readouterr().out
    res = jsonio.loads_strict([line for line in printed.splitlines() if line.startswith("{")][-1])
    metrics = jsonio.loads_strict((out / "metrics.json").read_text())  # strict JSON: no bare NaN
    assert set(metrics["species"]) == {"hoverfly", "morpho"}
    # 0.2 s is too short to reach a goal: the time to goal was not measured (NaN), and reads as null
    assert all(sp["time_to_goal_s"] is None for sp in metrics["species"].values())
    assert sum(s["insects"] for s in metrics["species"].values()) == 4
    for sp in metrics["species"].values():  # every insect's flight so far has a heading turn rate
        assert sp["body_motion"]["angular_speed_mean_rad_s"] > 0
        assert 0 <= sp["body_motion"]["heading_turn_rate_mean_deg_s"] < 1e5
    assert (out / "video.mp4").stat().st_size > 0 and (out / "depth_mosaic.png").exists()
    assert len(list((out / "frames").glob("frame_*.png"))) == metrics["frames"] == res["swarm"]["frames"]
    # the flight leaves the project as data and as an animated glTF whose keys are its poses
    import pygltflib

    from taichi_insect.render.poses import load_flight

    shapes, traj, scene = load_flight(out / "flight.npz")
    assert scene == "pillars" and traj.n_frames == metrics["frames"] and shapes.n == 4
    doc = pygltflib.GLTF2().load(str(out / "flight.glb"))
    assert sum(n.name.startswith("insect_") and "wing" not in n.name for n in doc.nodes) == 4
