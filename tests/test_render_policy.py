"""`render --policy CKPT`: insects flown by a trained policy in its own env, task and scene, drawn
as `render` draws them (PNG frames, MP4, depth mosaic), at a tiny size."""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from taichi_insect.apps.cli import main
from taichi_insect.rl.eval.policies import POLICY_DIR

ROOT = Path(__file__).resolve().parents[1]
GOAL = str(POLICY_DIR / "hoverfly_goal_extended.pt")
TINY = ["-n", "2", "--seconds", "0.05", "--fps", "20", "--width", "64", "--height", "36"]


def test_render_policy_writes_frames_video_and_mosaic(tmp_path, capsys, f32):
    out = tmp_path / "r"
    capsys.readouterr()
    assert main(["render", "--policy", GOAL, *TINY, "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["policy"], res["task"], res["species"]) == (GOAL, "goal", "hoverfly")
    assert res["scene"] == "empty" and res["scene_from"] == "policy"  # the goal policy's own scene
    assert res["flight"] == "simulated, policy" and res["outcome"]["insects"] == 2
    assert res["targets_drawn"] == 2  # a goal policy: each insect's own target is outlined
    frames = sorted((out / "frames").glob("frame_*.png"))
    assert len(frames) == res["n_frames"] == 2  # t = 0 and 0.05 s
    assert cv2.imread(str(frames[-1])).shape == (36, 64, 3)
    av = pytest.importorskip("av", reason="PyAV not installed (pip install -e .)")
    with av.open(res["video"]) as c:
        decoded = [f.to_ndarray(format="bgr24") for f in c.decode(c.streams.video[0])]
    assert len(decoded) == 2
    assert cv2.imread(res["depth_mosaic"], cv2.IMREAD_GRAYSCALE) is not None


def test_render_policy_in_another_scene_says_the_scene_was_overridden(tmp_path, capsys, f32):
    capsys.readouterr()
    assert main(["render", "--policy", GOAL, *TINY, "-n", "1", "--scene", "pillars",
                 "--out", str(tmp_path / "p"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["scene"] == "pillars" and res["scene_from"] == "--scene"
    assert res["targets_drawn"] == 1  # -n 1: the one insect's own target, in any scene


def test_target_markers_are_each_insects_first_target_with_the_reach_radius(f32):
    """The spheres `render --policy` outlines for a goal policy: every insect's target at its
    first step (the env's own), with the reach radius (2 body lengths)."""
    import numpy as np

    from taichi_insect.rl.eval.swarm import fly_policy, target_markers

    res = fly_policy(GOAL, insects=3, seconds=0.05, seed=4, progress=False)
    flight = res["flights"][0]
    marks = target_markers(flight)
    assert marks.shape == (3, 4)
    env = flight.env
    env.reset(seed=4)  # the same seed draws the same first targets
    np.testing.assert_array_equal(marks[:, :3], env.target_m().cpu().numpy())
    np.testing.assert_allclose(marks[:, 3], 2.0 * env.body_length_m().cpu().numpy())


@pytest.mark.parametrize("extra, message", [
    (["--species", "morpho"], "a policy for morpho was expected, the checkpoint flies hoverfly"),
    (["--motion", "kinematic"], "--motion kinematic draws straight lines"),
])
def test_render_policy_refuses_what_contradicts_the_policy(extra, message, tmp_path, capsys, f32):
    assert main(["render", "--policy", GOAL, *TINY, *extra, "--out", str(tmp_path / "x")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / "video.mp4").exists()


def test_render_with_a_missing_policy_exits_2_with_one_clear_line(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TAICHI_INSECT_ARCH="cpu")
    proc = subprocess.run([sys.executable, "-m", "taichi_insect", "render", "--policy",
                           str(tmp_path / "nope.pt"), "--out", str(tmp_path / "r")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "nope.pt" in proc.stderr and "no such checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "r").exists()
