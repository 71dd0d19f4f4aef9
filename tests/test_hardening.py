"""Hardening (issue: strict env contract, no silent wrong results, clean errors): the vector env's
action and seed contract, checkpoints that are corrupt, non-finite or do not fit, config
values out of range, strict JSON, and long flights' phase precision."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from taichi_insect.errors import DataFileError


def make(**kw):
    from taichi_insect.rl import make as make_env

    return make_env(kw.pop("task", "goal"), **kw)


# ---------------------------------------------------------------- the env's contract
def test_actions_must_have_the_env_shape_dtype_and_device(f32):
    env = make(num_envs=3)
    env.reset(seed=0)
    n, k = 3, env.n_actions
    good = torch.zeros(n, k)
    env.step(good)
    for bad in (torch.zeros(k, n), torch.zeros(n * k), torch.zeros(2 * n, k // 2), torch.zeros(n, k, 1)):
        with pytest.raises(ValueError, match=r"shape \(3, 4\)"):
            env.step(bad)
    for bad in (torch.zeros(n, k, dtype=torch.bool), torch.zeros(n, k, dtype=torch.uint8),
                torch.zeros(n, k, dtype=torch.complex64), np.zeros((n, k), dtype=np.int64)):
        with pytest.raises(TypeError, match="real floating point"):
            env.step(bad)
    with pytest.raises(TypeError, match="torch tensor or numpy array"):
        env.step([[0.0] * k] * n)
    with pytest.raises(ValueError, match="device meta"):
        env.step(torch.zeros(n, k, device="meta"))
    env.step(np.zeros((n, k), dtype=np.float32))  # a numpy float array is fine


def test_step_before_reset_raises(f32):
    env = make(num_envs=2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(torch.zeros(2, env.n_actions))


def test_actions_that_require_grad_never_tie_the_env_to_autograd(f32):
    env = make(num_envs=2)
    env.reset(seed=0)
    a = torch.zeros(2, env.n_actions, requires_grad=True)
    obs, rew, *_ = env.step(a * 1.0)
    assert not env.sim.wingbeat.requires_grad and not rew.requires_grad and not obs["state"].requires_grad
    env.reset(seed=1)
    assert not env.sim.wingbeat.requires_grad


@pytest.mark.parametrize("seed", [True, 1.5, float("nan"), "abc", -1, 2**64 + 5])
def test_bad_seeds_are_refused(f32, seed):
    env = make(num_envs=2)
    with pytest.raises(ValueError, match="seed must be an integer"):
        env.reset(seed=seed)


@pytest.mark.parametrize("overrides, match", [
    ({"num_envs": 2.5}, "num_envs must be an integer"), ({"num_envs": True}, "num_envs must be an integer"),
    ({"num_envs": "4"}, "num_envs must be an integer"), ({"num_envs": 10**6}, r"num_envs must lie in \[1, "),
    ({"episode_seconds": {"hoverfly": float("nan")}}, "episode_seconds"),
    ({"episode_seconds": {"wasp": 2.0}}, "names species 'wasp'"),
    ({"rewards": {"goal": 1.0, "balance": float("nan")}}, "rewards must be a table of finite numbers"),
    ({"max_speed_m_s": float("nan")}, "max_speed_m_s must be a finite number"),
    ({"image_size": 0}, "image_size must lie in"),
])
def test_env_settings_out_of_range_are_refused(overrides, match):
    from taichi_insect.rl.env.config import EnvConfig

    with pytest.raises(ValueError, match=match):
        EnvConfig().replace(**overrides)


@pytest.mark.parametrize("overrides, match", [
    ({"gamma": 2.0}, r"gamma must lie in \[0.0, 1.0\]"), ({"clip_coef": -1.0}, "clip_coef must lie in"),
    ({"save_every": 0}, "save_every must lie in"), ({"learning_rate": float("nan")}, "learning_rate"),
    ({"num_steps": 1.5}, "num_steps must be an integer"), ({"threads": -1}, "threads must lie in"),
])
def test_ppo_settings_out_of_range_are_refused(overrides, match):
    from taichi_insect.rl.ppo.ppo_config import PPOConfig

    with pytest.raises(ValueError, match=match):
        PPOConfig(**overrides)


# ---------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny real checkpoint (point-mass stand-in: no physics compile)."""
    from taichi_insect.rl.ppo.ppo_config import PPOConfig
    from taichi_insect.rl.ppo.trainer import Trainer

    run = tmp_path_factory.mktemp("run")
    ppo = PPOConfig(total_timesteps=256, num_steps=16, save_every=1, threads=1)
    tr = Trainer(run, ppo, {"task": "altitude", "num_envs": 8, "seed": 0}, progress=False)
    tr.train()
    return run


def _payload(run):
    return torch.load(run / "checkpoints" / "latest.pt", weights_only=True)


def test_non_finite_parameters_are_refused_by_eval_and_export(trained, tmp_path):
    from taichi_insect.rl.eval.export import export
    from taichi_insect.rl.ppo import checkpoint as ckpt

    data = _payload(trained)
    name = next(k for k, v in data["model"].items() if v.is_floating_point())
    data["model"][name] = torch.full_like(data["model"][name], float("nan"))
    bad = tmp_path / "nan.pt"
    torch.save(data, bad)
    with pytest.raises(DataFileError, match=rf"nan\.pt.*model\.{name}.*NaN or infinite"):
        ckpt.check_finite(ckpt.load(bad), bad)
    out = tmp_path / "export"
    with pytest.raises(DataFileError, match="NaN or infinite"):
        export(bad, out)
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("damage", ["drop_rng", "bad_rng", "wrong_shape", "drop_normalizer", "iteration_str"])
def test_checkpoints_that_do_not_fit_give_clean_errors_on_resume(trained, tmp_path, damage):
    import shutil

    from taichi_insect.rl.ppo.trainer import Trainer

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    data = _payload(run)
    if damage == "drop_rng":
        del data["rng"]
    elif damage == "bad_rng":
        data["rng"]["torch"] = torch.zeros(3, dtype=torch.uint8)
    elif damage == "wrong_shape":
        name = next(k for k, v in data["model"].items() if v.ndim == 2)
        data["model"][name] = torch.zeros(3, 3)
    elif damage == "drop_normalizer":
        del data["normalizer"]
    elif damage == "iteration_str":
        data["iteration"] = "7"
    torch.save(data, run / "checkpoints" / "latest.pt")
    with pytest.raises(DataFileError, match="latest.pt"):
        Trainer.resume(run, progress=False)


def test_resume_repairs_a_corrupt_config_json_and_a_cut_scalars_csv(trained, tmp_path):
    import shutil

    from taichi_insect.rl.ppo.trainer import Trainer

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (run / "config.json").write_text("{not json")
    with open(run / "scalars.csv", "a") as fh:
        fh.write("garbage,\x00,row\n")
    Trainer.resume(run, progress=False)
    assert json.loads((run / "config.json").read_text())["task"] == "altitude"
    rows = (run / "scalars.csv").read_text().splitlines()
    assert not any("garbage" in r for r in rows)


def test_a_failed_checkpoint_write_leaves_no_temporary_file_and_the_old_checkpoint(tmp_path, monkeypatch):
    from taichi_insect.rl.ppo import checkpoint as ckpt

    path = tmp_path / "c.pt"
    ckpt.save(path, {"model": {}, "x": 1})
    before = path.read_bytes()

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(DataFileError, match="No space left on device"):
        ckpt.save(path, {"model": {}, "x": 2})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]



@pytest.mark.parametrize("binary", [False, True])
def test_an_interrupted_atomic_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, binary):
    from taichi_insect import atomic

    path = tmp_path / "sub" / "result.json"
    atomic.write_text(path, "old")

    def half_then_fail(fh):
        fh.write(b"new, half" if binary else "new, half")
        raise KeyboardInterrupt  # an interrupted run, not only an OSError

    with pytest.raises(KeyboardInterrupt):
        atomic.write_atomically(path, half_then_fail, binary=binary)
    assert path.read_text() == "old"
    assert [q.name for q in path.parent.iterdir()] == ["result.json"]
    atomic.write_json(path, {"a": 1})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [q.name for q in path.parent.iterdir()] == ["result.json"]


def test_result_writers_keep_their_old_file_when_the_disk_fills(tmp_path, monkeypatch):
    """Each writer below, failing at its final flush to disk, leaves its old file whole and no
    temporary beside it: eval's tracks, the force CSV, a run's scalars on resume, the config."""
    from taichi_insect import atomic
    from taichi_insect.aero_fit.dataset import write_csv_case
    from taichi_insect.rl.eval.evaluate import write_tracks
    from taichi_insect.rl.ppo.logger import ScalarLogger

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    run = tmp_path / "run"
    run.mkdir()
    scalars = "iteration,global_step\n1,8\n2,16\n"
    (run / "scalars.csv").write_text(scalars)
    writers = {
        "tracks.csv": lambda p: write_tracks(p, [np.zeros((1, 3))], np.array([-1]), np.array([0.1])),
        "forces.csv": lambda p: write_csv_case(p, np.zeros(2), np.zeros(2), {"l": {"fx": np.zeros(2)}}, {}),
        "config.json": lambda p: atomic.write_json(p, {"task": "goal"}),
    }
    for name, writer in writers.items():
        (tmp_path / name).write_text("old")
        with pytest.raises(OSError, match="No space"):
            writer(tmp_path / name)
        assert (tmp_path / name).read_text() == "old"
    with pytest.raises(OSError, match="No space"):
        ScalarLogger(run, resume_iteration=1, resume_step=9)
    assert (run / "scalars.csv").read_text() == scalars
    assert sorted(q.name for q in tmp_path.iterdir()) == ["config.json", "forces.csv", "run", "tracks.csv"]
    assert [q.name for q in run.iterdir()] == ["scalars.csv"]


def test_a_writer_that_takes_a_file_name_fails_without_touching_the_old_file(tmp_path):
    from taichi_insect import atomic

    path = tmp_path / "policy.onnx"
    path.write_bytes(b"old")

    def half(tmp):
        assert tmp.suffix == ".onnx" and tmp.parent == tmp_path  # its format read from the name
        tmp.write_bytes(b"half")
        raise RuntimeError("exporter failed")

    with pytest.raises(RuntimeError, match="exporter failed"):
        atomic.produce_atomically(path, half)
    assert path.read_bytes() == b"old" and [q.name for q in tmp_path.iterdir()] == ["policy.onnx"]
    atomic.produce_atomically(path, lambda tmp: tmp.write_bytes(b"new"))
    assert path.read_bytes() == b"new" and [q.name for q in tmp_path.iterdir()] == ["policy.onnx"]
    image = np.zeros((4, 6, 3), np.uint8)
    image[1, 2] = (10, 20, 30)
    import cv2

    back = cv2.imread(str(atomic.save_image(tmp_path / "frame.png", image, durable=False)))
    assert np.array_equal(back, image)
    with pytest.raises(ValueError, match="cannot encode"):
        atomic.save_image(tmp_path / "frame.unknown", image)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["frame.png", "policy.onnx"]

def test_listings_of_data_files_leave_out_a_write_under_way(tmp_path):
    """The temporary of an atomic write keeps its target's suffix; the listings of species,
    scenes, presets and policies must not offer it as a name."""
    from taichi_insect import atomic
    from taichi_insect.validation import data_file_stems

    for name in ("morpho.toml", "notes.txt"):
        (tmp_path / name).write_text("x")
    atomic.temporary_path(tmp_path / "hoverfly.toml").write_text("half")
    assert data_file_stems(tmp_path) == ["morpho"]
    assert data_file_stems(tmp_path, ".txt") == ["notes"]

def test_a_figure_is_saved_atomically_in_the_format_of_its_suffix(tmp_path):
    from taichi_insect import atomic
    from taichi_insect.render.plotting import _plt

    plt = _plt()
    fig = plt.figure(figsize=(1, 1))
    png, svg = atomic.save_figure(fig, tmp_path / "f.png"), atomic.save_figure(fig, tmp_path / "f.svg")
    plt.close(fig)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:400]
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f.png", "f.svg"]


# ---------------------------------------------------------------- long flights
def test_phase_keeps_full_precision_over_two_million_wingbeats(ti64):
    """A bare hoverfly body (no wing loads: fast) flies 2 x 10^6 wingbeats in one launch at 4
    substeps per wingbeat in float32, past the 2^22 / 4 (about 10^6) where the unwrapped phase
    froze: the phase wraps below kinematics.PHASE_WRAP and its fraction is exact (dt f = 1/4 is
    exact in binary)."""
    from taichi_insect import backend
    from taichi_insect.physics.kinematics import PHASE, PHASE_WRAP
    from taichi_insect.physics.simulator import Simulator

    backend.ensure(precision="f32", arch="cpu")
    try:
        sim = Simulator(["hoverfly"], [0], wings=False, control_wingbeats=2e6, substeps_per_wingbeat=4)
        sim.reset(phase=[0.25], tethered=[True])
        sim.advance()
        phase = float(sim.wingbeat[0, 0, PHASE])
        assert 0.0 <= phase < PHASE_WRAP + 1.0
        assert math.isclose(phase % 1.0, 0.25, abs_tol=1e-6)
    finally:
        backend.ensure(precision="f64", arch="cpu")


def test_eval_reports_non_finite_and_clipped_policy_actions(trained):
    from taichi_insect.rl.eval.evaluate import evaluate

    out = evaluate(trained, episodes=4, seed=999)
    acts = out["policy_actions"]
    assert acts["count"] > 0 and acts["nonfinite"] == 0 and 0 <= acts["clipped"] <= acts["count"]


def test_trim_of_a_one_kilogram_species_reports_instead_of_crashing(ti64, tmp_path):
    """A species that validates but cannot fly at its wingbeat (1 kg on hoverfly wings): the
    trim ends infeasible, the frequency at its upper bound (twice the species' highest), and
    the report says the frequency is out of range."""
    from taichi_insect.physics import plausibility
    from taichi_insect.physics.species import load_species

    text = open(load_species("hoverfly").path).read().splitlines()
    first_mass = next(i for i, line in enumerate(text) if line.startswith("mass_kg"))
    text[first_mass] = "mass_kg = 1.0"
    path = tmp_path / "heavy.toml"
    path.write_text("\n".join(text) + "\n")
    result = plausibility.run(str(path))
    assert result["trim_in_range"] is False
    assert result["trim"]["status"] == "infeasible"
    assert result["trim"]["limiting"]["variable"] == "frequency_hz"
    assert result["trim"]["limiting"]["side"] == "upper"


@pytest.mark.parametrize("extra, match", [
    (["--width", "0"], "--width must lie in"), (["--height", "99999"], "--height"),
    (["--fps", "0"], "--fps"), (["--seconds", "nan"], "--seconds"),
    (["--insect-scale", "-1"], "--insect-scale"),
])
def test_render_refuses_bad_sizes_and_writes_nothing(tmp_path, capsys, extra, match):
    from taichi_insect.apps.cli import main

    out = tmp_path / "render"
    assert main(["render", "--out", str(out), *extra]) != 0
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_read_text_file_refuses_pipes_and_non_utf8_for_csv_and_tables(tmp_path):
    import os

    from taichi_insect.aero_fit.dataset import load_csv_case
    from taichi_insect.physics.fourier_fit import load_columns

    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(DataFileError, match="pipe"):
        load_csv_case(fifo)
    bad = tmp_path / "latin1.csv"
    bad.write_bytes(b"time,eta\n\xff\xfe\n")
    with pytest.raises(DataFileError, match="not UTF-8"):
        load_csv_case(bad)
    with pytest.raises(DataFileError, match="not UTF-8"):
        load_columns(bad, [0, 1])


def test_a_species_name_never_becomes_a_path(tmp_path):
    """A species file named "../../x" makes the wingbeat plots land inside --out."""
    from taichi_insect.apps.wingbeat_demo import plot_species_wingbeats
    from taichi_insect.physics.species import load_species

    text = open(load_species("hoverfly").path).read()
    src = tmp_path / "evil.toml"
    first = next(line for line in text.splitlines() if line.startswith("name ="))
    src.write_text(text.replace(first, 'name = "../../x"', 1))
    out = tmp_path / "a" / "b" / "out"
    result = plot_species_wingbeats([str(src)], out)
    written = [Path(p).resolve() for p in result["png"]]
    assert written and all(out.resolve() in p.parents for p in written) and all(p.exists() for p in written)
    assert not list(tmp_path.glob("*.png")) and not (tmp_path / "a" / "x_wingbeats.png").exists()
