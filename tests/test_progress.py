"""Progress bars: off without a terminal (train then logs plain lines), forced on for a test by
TAICHI_INSECT_PROGRESS=1, off with --no-progress; the bar of a preset's stage names the stage."""

import io
import json

import pytest

from taichi_insect import progress
from taichi_insect.progress import PROGRESS_ENV, progress_bar, track


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_bars_are_off_without_a_terminal_and_with_no_progress(monkeypatch):
    monkeypatch.delenv(PROGRESS_ENV, raising=False)
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress_bar(10, "x") is None
    monkeypatch.setattr("sys.stderr", Tty())
    bar = progress_bar(10, "x")
    assert bar is not None
    bar.close()
    assert progress_bar(10, "x", enabled=False) is None
    monkeypatch.setenv(PROGRESS_ENV, "0")
    assert progress_bar(10, "x") is None


def test_a_forced_bar_shows_its_desc_and_eta(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    monkeypatch.setenv(PROGRESS_ENV, "1")
    assert list(track(range(3), "counting")) == [0, 1, 2]
    text = err.getvalue()
    assert "counting" in text and "3/3" in text and "<" in text  # tqdm's elapsed<remaining
    progress.write("a line")
    assert "a line\n" in err.getvalue()


PRESET = ('description = "t"\n[env]\ntask = "altitude"\nnum_envs = 4\n'
          '[ppo]\nseed = 1\ntotal_timesteps = 64\nnum_steps = 8\nsave_every = 100\n'
          '[[stages]]\nname = "a"\n[[stages]]\nname = "b"\n')


@pytest.mark.parametrize("forced", ["0", "1"])
def test_train_names_the_stage_in_its_bar_or_its_log_lines(tmp_path, monkeypatch, capsys, forced):
    from taichi_insect.apps.rl_cli import main

    monkeypatch.setenv(PROGRESS_ENV, forced)
    p = tmp_path / "p.toml"
    p.write_text(PRESET)
    assert main(["train", "--preset", str(p), "--run-dir", str(tmp_path / "run"), "--json"]) == 0
    out, err = capsys.readouterr()
    json.loads(out)  # stdout keeps exactly the JSON
    assert "stage 1/2 a" in err and "stage 2/2 b" in err
    # the altitude episodes outlast these short stages: return and success read as not measured
    # yet, never as nan (test_train_reports_return_and_success_once_episodes_end: the other case)
    assert "nan" not in err and "no episode ended yet" in err
    if forced == "1":
        assert "SPS" in err and "steps 64" in err
    else:  # one plain line per iteration
        lines = [ln for ln in err.splitlines() if ln.startswith("stage ")]
        assert len(lines) == 4 and lines[0].startswith("stage 1/2 a: iter 1/2 step 32 SPS")
        assert lines[0].endswith("no episode ended yet")
    assert json.loads((tmp_path / "run" / "2_b" / "stage.json").read_text())["of"] == 2
    for flag in ((), ("--no-progress",)):
        assert main(["eval", str(tmp_path / "run" / "2_b"), "--episodes", "2", "--json", *flag]) == 0
        out, err = capsys.readouterr()
        json.loads(out)
        shown = forced == "1" and not flag
        assert ("eval:" in err and "episodes done 2/2" in err) == shown, err


def test_no_progress_silences_train(tmp_path, monkeypatch, capsys):
    from taichi_insect.apps.rl_cli import main

    monkeypatch.setenv(PROGRESS_ENV, "1")
    assert main(["train", "--task", "altitude", "--num-envs", "4", "--num-steps", "8",
                 "--total-timesteps", "32", "--run-dir", str(tmp_path / "r"), "--no-progress", "--json"]) == 0
    _, err = capsys.readouterr()
    assert "train altitude" not in err and "SPS" not in err


def test_first_compile_notice_names_the_cache_and_the_duration(tmp_path):
    from taichi_insect import backend

    notice = backend.first_compile_notice(tmp_path / "missing", "cpu")
    assert notice.startswith("taichi-insect: first run on this machine: compiling Taichi kernels")
    assert str(tmp_path / "missing") in notice and "min" in notice and "later runs reuse them" in notice
    (tmp_path / "ticache.tcb").write_bytes(b"")
    assert backend.first_compile_notice(tmp_path, "cpu") is not None  # an index without kernels
    (tmp_path / "T0123.tic").write_bytes(b"x")
    assert backend.first_compile_notice(tmp_path, "cpu") is None


KERNEL = """
import sys
import numpy as np
from taichi_insect import backend
backend.init(arch="cpu", offline_cache_dir=sys.argv[1])
from taichi_insect.kernels.camera import nearest_instances
near_ids, near_depth = np.zeros((1, 2), np.int32), np.zeros((1, 2), np.float32)
nearest_instances(np.ones((1, 1, 2, 2), np.float32), np.zeros((1, 2, 2), np.int32), near_ids, near_depth)
"""


def test_a_fresh_cache_gets_the_notice_once_and_a_filled_one_none(tmp_path):
    """Two processes on one fresh cache: the first compiles one tiny kernel after the notice,
    the second finds the kernel Taichi wrote there and prints nothing."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    cache = tmp_path / "cache"
    root = Path(__file__).resolve().parents[1]
    script = tmp_path / "one_kernel.py"
    script.write_text(KERNEL)
    env = {**os.environ, "PYTHONPATH": str(root)}
    runs = [subprocess.run([sys.executable, str(script), str(cache)], cwd=root, capture_output=True,
                           text=True, env=env, timeout=300) for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr + runs[1].stderr
    assert runs[0].stderr.count("first run on this machine") == 1
    assert "first run on this machine" not in runs[1].stderr
    assert runs[0].stdout == runs[1].stdout == ""


def test_train_reports_return_and_success_once_episodes_end(capsys):
    """The log line of an iteration with ended episodes gives their return and success; one
    with none says so instead of printing nan."""
    from types import SimpleNamespace

    from taichi_insect.rl.ppo.trainer import Trainer

    me = SimpleNamespace(global_step=64, iteration=2, num_iterations=4, progress=True)
    row = {"charts/SPS": 1000.0, "charts/episodic_return": 1.5, "charts/success_rate": 0.25}
    Trainer._report(me, None, "stage 1/1 a", row)
    Trainer._report(me, None, "stage 1/1 a", {**row, "charts/episodic_return": float("nan"),
                                               "charts/success_rate": float("nan")})
    first, second = capsys.readouterr().err.splitlines()
    assert first == "stage 1/1 a: iter 2/4 step 64 SPS 1000 return 1.500 success 0.250"
    assert second == "stage 1/1 a: iter 2/4 step 64 SPS 1000 no episode ended yet"
