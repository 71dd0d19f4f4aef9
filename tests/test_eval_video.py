"""`eval --video`: the first episodes drawn with the insect's depth view inset, at a tiny size;
the eval's figures are the same with the video as without it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_insect.apps.rl_cli import main
from taichi_insect.rl.eval.episode_video import DEPTH_NOT_SEEN, DEPTH_SEEN
from taichi_insect.rl.eval.policies import POLICY_DIR

av = pytest.importorskip("av", reason="PyAV not installed (pip install -e .)")

ROOT = Path(__file__).resolve().parents[1]
AVOID = str(POLICY_DIR / "hoverfly_avoid_extended.pt")
GOAL = str(POLICY_DIR / "hoverfly_goal_extended.pt")
SIZE = ["--video-width", "64", "--video-height", "36"]

# a short course (the avoid task's time limit: 40 control steps) with a pillar in the camera's view
SHORT_COURSE = str(ROOT / "tests" / "data" / "short_course.toml")


def run_json(capsys, argv):
    capsys.readouterr()
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def decode(path) -> list:
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="bgr24") for f in c.decode(c.streams.video[0])]


def test_video_leaves_the_figures_unchanged_and_insets_what_the_policy_sees(tmp_path, capsys, f32):
    argv = ["eval", AVOID, "--episodes", "3", "--seed", "7", "--env", f"scene={SHORT_COURSE}"]
    plain = run_json(capsys, argv)
    path = tmp_path / "eval.mp4"
    with_video = run_json(capsys, argv + ["--video", str(path), "--video-episodes", "2", *SIZE])
    video = with_video.pop("video")
    for res in (plain, with_video):
        res.pop("wall_s")
    assert with_video == plain  # every figure, bit for bit
    assert video["video"] == str(path) and video["episodes"] == 2 and video["inset"] == DEPTH_SEEN
    assert len(video["outcomes"]) == 2 and video["size"] == [64, 36]
    frames = decode(path)
    counts = video["frames_per_episode"]
    assert len(frames) == video["frames"] == sum(counts) and len(counts) == 2 and min(counts) > 5
    assert frames[0].shape[:2] == (36, 64)
    x, y, w, h = video["inset_px"]
    assert x + w <= 64 and y + h <= 36 and w == h >= 8
    inset = np.stack([f[y:y + h, x:x + w] for f in frames]).astype(float)
    assert max(float(f.std()) for f in inset) > 10  # the pillar and the ground, not a blank square
    assert [p.name for p in tmp_path.iterdir()] == ["eval.mp4"]  # no temporary file left


def test_a_policy_without_vision_gets_the_camera_rendered_and_says_so(tmp_path, capsys, f32):
    path = tmp_path / "goal.mp4"
    res = run_json(capsys, ["eval", GOAL, "--episodes", "2", "--env", 'episode_seconds={"hoverfly": 0.1}',
                            "--video", str(path), *SIZE])
    video = res["video"]
    assert video["inset"].startswith(DEPTH_NOT_SEEN) and "without vision" in video["inset"]
    # --video-episodes: 3, or --episodes when fewer; 0.1 s = 5 control steps of 21.5 ms, frames at
    # 30/s over the 4 steps before the end
    assert video["episodes"] == 2 and video["frames_per_episode"] == [3, 3] and len(decode(path)) == 6


@pytest.mark.parametrize("extra, message", [
    (["--video", "v.avi"], "--video must name an .mp4 file"),
    (["--video", "v.mp4", "--video-episodes", "3"], "--video-episodes must lie in [1, --episodes = 2]"),
    (["--video", "v.mp4", "--video-width", "8"], "--video-width must lie in"),
])
def test_bad_video_options_are_refused_before_evaluating(extra, message, tmp_path, capsys):
    extra = [str(tmp_path / a) if a.startswith("v.") else a for a in extra]
    assert main(["eval", GOAL, "--episodes", "2", *extra]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_missing_checkpoint_exits_2_with_one_clear_line(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TAICHI_INSECT_ARCH="cpu")
    proc = subprocess.run([sys.executable, "-m", "taichi_insect", "eval", str(tmp_path / "nope.pt"),
                           "--video", str(tmp_path / "v.mp4")], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2
    assert "nope.pt" in proc.stderr and "no such checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "v.mp4").exists()
