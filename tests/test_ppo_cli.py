"""`train`, `eval`, `export` end to end from the CLI at a tiny size (point mass and insects)."""

import json

import pytest
import torch

from taichi_insect.apps.rl_cli import main


def run_json(capsys, argv):
    capsys.readouterr()
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_train_eval_export_point_mass(tmp_path, capsys):
    run = str(tmp_path / "run")
    res = run_json(capsys, ["train", "--task", "altitude", "--num-envs", "4", "--total-timesteps", "64",
                            "--num-steps", "8", "--run-dir", run, "--no-progress"])
    assert res["iteration"] == 2 and res["global_step"] == 64
    ev = run_json(capsys, ["eval", run, "--episodes", "5"])
    assert ev["episodes"] == 5 and 0 <= ev["success_rate"] <= 1 and "mean_return" in ev
    ex = run_json(capsys, ["export", run, "--out", str(tmp_path / "ex")])
    assert "not installed" in ex["onnx"] or ex["onnx"].endswith(".onnx")
    policy = torch.export.load(ex["torch_export"]).module()
    from taichi_insect.rl.ppo.policy import Policy, load_env

    env, _ = load_env(run, num_envs=3)
    trained = Policy.load(run, env)
    s = torch.randn(3, 2) * 0.5
    torch.testing.assert_close(policy(s), trained.act({"state": s}).clamp(-1, 1))
    assert main(["train", "--task", "altitude", "--run-dir", run]) == 2  # refuses to overwrite a run


def test_insect_goal_train_resume_eval_export(tmp_path, capsys, f32):
    common = ["train", "--task", "goal", "--species", "hoverfly", "--num-envs", "2", "--num-steps", "4",
              "--total-timesteps", "16", "--no-progress", "--set", "network.hidden=[16,16]"]
    run_json(capsys, common + ["--run-dir", str(tmp_path / "full")])
    part = run_json(capsys, common + ["--run-dir", str(tmp_path / "part"), "--until-iteration", "1"])
    assert part["iteration"] == 1
    res = run_json(capsys, ["train", "--resume", str(tmp_path / "part"), "--no-progress"])
    assert (res["iteration"], res["global_step"]) == (2, 16)
    a = torch.load(tmp_path / "full" / "checkpoints" / "latest.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "checkpoints" / "latest.pt", weights_only=True)
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    assert torch.equal(a["env_state"]["sim.state"], b["env_state"]["sim.state"])
    ev = run_json(capsys, ["eval", str(tmp_path / "part"), "--episodes", "2"])
    assert ev["task"] == "goal" and ev["episodes"] == 2
    kin = ev["kinematics"]["hoverfly"]
    assert kin["amplitude_sd_deg"] >= 0 and kin["frequency_mean_hz"] > 0
    motion = ev["body_motion"]["hoverfly"]
    assert motion["angular_speed_mean_rad_s"] > 0 and motion["roll_sd_deg"] >= 0
    assert 0 <= motion["heading_turn_rate_mean_deg_s"] < 1e5
    ex = run_json(capsys, ["export", str(tmp_path / "part"), "--out", str(tmp_path / "ex")])
    assert torch.export.load(ex["torch_export"]).module()(torch.zeros(1, 19)).shape == (1, 4)
    assert ex["action_mapping"].startswith("A_l, A_r, f_l, f_r in [-1, 1]")


def test_curriculum_warm_starts_a_vision_level(tmp_path, capsys, f32):
    root = tmp_path / "ladder"
    res = run_json(capsys, ["train", "--curriculum", "--levels", "goal,avoid", "--num-envs", "2",
                            "--num-steps", "4", "--total-timesteps", "8", "--image-size", "16",
                            "--run-dir", str(root), "--no-progress", "--set", "network.hidden=[16,16]"])
    assert [x["task"] for x in res["stages"]] == ["goal", "avoid"]
    cfg = json.loads((root / "2_expert_avoid" / "config.json").read_text())
    assert cfg["warm_started_from"].endswith("1_beginner_goal/checkpoints/latest.pt")
    ex = run_json(capsys, ["export", str(root / "2_expert_avoid"), "--out", str(tmp_path / "ex")])
    assert ex["inputs"]["depth"] == [1, 16, 16]
    state, depth = torch.randn(3, 19), torch.rand(3, 1, 16, 16)
    out = torch.export.load(ex["torch_export"]).module()(state, depth).detach()
    assert out.shape == (3, 4) and out.abs().max() <= 1
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime not installed (pip install -e '.[dev]')")
    got = ort.InferenceSession(ex["onnx"]).run(None, {"state": state.numpy(), "depth": depth.numpy()})[0]
    torch.testing.assert_close(torch.from_numpy(got), out, atol=1e-5, rtol=1e-5)
    assert ex["onnx_max_abs_difference"] < 1e-5  # export's own check against the torch policy
    args = ["train", "--curriculum", "--levels", "goal,avoid", "--num-envs", "2", "--num-steps", "4",
            "--total-timesteps", "8", "--image-size", "16", "--run-dir", str(root), "--no-progress", "--set",
            "network.hidden=[16,16]"]
    again = run_json(capsys, args)
    assert all(x.get("skipped") == "finished" for x in again["stages"])
    # the same run dir with other settings (the defaults' sizes) is refused, not skipped
    assert main(["train", "--curriculum", "--levels", "goal,avoid", "--run-dir", str(root),
                 "--no-progress"]) == 2
    assert "env.num_envs: 2 -> 64" in capsys.readouterr().err


def test_cli_reports_a_corrupt_checkpoint_by_name(tmp_path, capsys):
    bad = tmp_path / "broken.pt"
    bad.write_bytes(b"\x00not a zip")
    assert main(["eval", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "broken.pt" in err and "truncated or corrupt" in err


def test_until_iteration_with_a_preset_is_refused_before_any_training(tmp_path, capsys):
    """A preset's stages run to their end: --until-iteration there was ignored and is now an error."""
    run = tmp_path / "p"
    assert main(["train", "--preset", "hoverfly-goal", "--until-iteration", "1", "--run-dir", str(run)]) == 2
    assert "--until-iteration" in capsys.readouterr().err
    assert not run.exists()


def test_bench_train_splits_an_iteration_into_its_parts(capsys, f32):
    """`bench train --quick`: the parts add up to the iteration (none negative) and the bare
    env runs faster than training on it."""
    from taichi_insect.apps.cli import main as top

    capsys.readouterr()
    assert top(["bench", "train", "--quick", "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"][0]
    parts = row["seconds_per_iteration"]
    assert set(parts) == {"physics", "camera", "env_bookkeeping", "policy_forward", "update",
                          "trainer_bookkeeping"}
    assert all(v >= 0 for v in parts.values()) and parts["physics"] > 0 and parts["update"] > 0
    assert sum(row["fraction_of_iteration"].values()) == pytest.approx(1.0, abs=1e-9)
    assert row["bare_env_steps_per_s"] > row["training_sps"] > 0


def test_bench_train_of_the_avoid_task_times_its_camera_and_compares_the_settings(capsys, f32):
    """`bench train --task avoid --compare --quick`: the camera is one of the timed parts, and each
    size runs every compared setting in turns, with their ratios to the before setting's."""
    from taichi_insect.apps import bench_train
    from taichi_insect.apps.cli import main as top

    capsys.readouterr()
    assert top(["bench", "train", "--task", "avoid", "--species", "hoverfly", "--sizes", "3", "--quick",
                "--compare", "--rounds", "2", "--json", "--no-progress"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["task"] == "avoid" and result["species"] == ["hoverfly"]
    assert result["settings"] == bench_train.COMPARE_SETTINGS
    names = list(bench_train.COMPARE_SETTINGS)
    assert names == ["before", "after", "after_fast_encoder"]
    assert [(r["setting"], r["round"]) for r in result["rows"]] == [(k, i) for i in range(2) for k in names]
    for row in result["rows"]:
        parts = row["seconds_per_iteration"]
        assert parts["camera"] > 0 and parts["physics"] > 0 and parts["update"] > 0
        assert all(v >= 0 for v in parts.values())
        assert sum(row["fraction_of_iteration"].values()) == pytest.approx(1.0, abs=1e-9)
    (cmp,) = result["comparison"]
    sps = {k: [r["training_sps"] for r in result["rows"] if r["setting"] == k] for k in names}
    assert cmp["num_envs"] == 3 and all(cmp[k]["rounds"] == 2 for k in names)
    assert cmp["after"]["over_before"] == pytest.approx(sum(sps["after"]) / sum(sps["before"]))  # of 2: means
    assert cmp["before"]["over_before"] == 1.0
    assert bench_train.default_sizes("avoid") == bench_train.VISION_SIZES
    assert bench_train.default_sizes("goal") == bench_train.SIZES


@pytest.mark.parametrize("argv, message", [
    (["--task", "fly"], "--task 'fly' unknown; allowed: hover"),
    (["--species", "dragon"], "--species 'dragon'"),
    (["--species", ","], "--species ','"),
    (["--sizes", "64,x"], "--sizes '64,x': give env counts"),
    (["--sizes", "0"], "--sizes '0'"),
    (["--world-size", "1,2", "--sizes", "8,16"], "--sizes with --world-size takes one env count"),
    (["--rounds", "2"], "--rounds 2: give 1..100 rounds, with --compare"),
    (["--compare", "--rounds", "0"], "--rounds 0"),
])
def test_bench_train_refuses_bad_options_naming_them(argv, message, capsys):
    from taichi_insect.apps.cli import main as top

    assert top(["bench", "train", "--quick", *argv]) == 2
    assert message in capsys.readouterr().err
