"""A run's logs: TensorBoard events under tb/ with CleanRL's names, scalars.csv read back, and the
`plot` command's training curves (one run, a preset's stage folders, bad input)."""

import json

import pytest

from taichi_insect.apps.cli import main
from taichi_insect.rl.ppo import logger
from taichi_insect.rl.ppo.ppo_config import PPOConfig

ITERATIONS, ENVS, STEPS = 3, 4, 32  # 96 steps per env: the point mass's 60-step episodes end


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from taichi_insect.rl.ppo.trainer import Trainer

    run = tmp_path_factory.mktemp("logs") / "run"
    ppo = PPOConfig(seed=0, total_timesteps=ITERATIONS * ENVS * STEPS, num_steps=STEPS, save_every=100)
    Trainer(run, ppo, {"task": "altitude", "num_envs": ENVS}, progress=False).train()
    return run


def test_training_writes_tensorboard_scalars_with_cleanrl_names(tiny_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = list((tiny_run / "tb").glob("events.out.tfevents.*"))
    assert len(files) == 1
    acc = EventAccumulator(str(tiny_run / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in ("charts/episodic_return", "charts/SPS", "charts/success_rate", "charts/learning_rate",
                "losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/approx_kl",
                "rewards/goal", "rewards/weighted_kinematic", "weights/goal"):
        assert tag in tags, tag
    sps = acc.Scalars("charts/SPS")
    assert [e.step for e in sps] == [k * ENVS * STEPS for k in range(1, ITERATIONS + 1)]
    csv = logger.read_csv(tiny_run)
    assert [e.value for e in acc.Scalars("losses/value_loss")] == pytest.approx(csv["losses/value_loss"])
    assert len(acc.Scalars("charts/episodic_return")) >= 1  # logged where episodes ended (not NaN)


def test_without_tensorboard_one_warning_and_the_csv_still(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "torch.utils.tensorboard", None)  # import fails
    monkeypatch.setattr(logger, "_warned", False)
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        log = logger.ScalarLogger(tmp_path / name)
        assert log.tb is None
        log.log({"iteration": 1, "global_step": 8, "charts/SPS": 1.0})
        log.close()
    err = capsys.readouterr().err
    assert err.count("warning: TensorBoard logs are off") == 1
    assert logger.read_csv(tmp_path / "b") == {"iteration": [1.0], "global_step": [8.0], "charts/SPS": [1.0]}


def test_plot_draws_a_real_run(tiny_run, tmp_path, capsys):
    out = tmp_path / "curves.png"
    assert main(["plot", str(tiny_run), "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["png"] == str(out) and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert res["stages"] == [{"label": "run", "rows": ITERATIONS, "first_step": ENVS * STEPS,
                              "last_step": ITERATIONS * ENVS * STEPS}]
    assert main(["plot", str(tiny_run)]) == 0  # the default path, printed
    assert capsys.readouterr().out.strip() == str(tiny_run / "training_curves.png")
    assert (tiny_run / "training_curves.png").exists()


def _write_csv(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    head = "iteration,global_step,charts/episodic_return,charts/success_rate,charts/SPS,rewards/goal," \
           "rewards/weighted_goal\n"
    path.write_text(head + "".join(",".join(map(str, r)) + "\n" for r in rows))


def test_plot_lays_a_presets_stages_end_to_end(tmp_path, capsys):
    run = tmp_path / "preset_run"
    _write_csv(run / "1_coarse" / "scalars.csv",
               [(1, 100, "", 0.0, 50, 0.1, 0.1), (2, 200, 1.5, 0.5, 60, 0.2, 0.2)])
    _write_csv(run / "2_fine" / "scalars.csv", [(1, 50, 2.0, 0.7, 70, 0.3, 0.3)])
    (run / "3_polish").mkdir()  # not started yet: skipped
    (run / "notes").mkdir()
    assert main(["plot", str(run), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [(s["label"], s["rows"], s["first_step"], s["last_step"]) for s in res["stages"]] == [
        ("1_coarse", 2, 100, 200), ("2_fine", 1, 250, 250)]
    assert (run / "training_curves.png").exists()
    cols = logger.read_csv(run / "1_coarse")
    assert cols["charts/episodic_return"][0] != cols["charts/episodic_return"][0]  # an empty cell: NaN


@pytest.mark.parametrize("case", ["missing", "empty", "header_only", "no_csv"])
def test_plot_bad_input_exits_2_naming_the_file(tmp_path, capsys, case):
    run = tmp_path / "run"
    if case != "missing":
        run.mkdir()
    if case == "empty":
        (run / "scalars.csv").write_text("")
    if case == "header_only":
        (run / "scalars.csv").write_text("iteration,global_step,charts/SPS\n")
    assert main(["plot", str(run)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err and err.startswith("error: ")
    named = run / "scalars.csv" if case in ("empty", "header_only") else run
    assert f"{named}:" in err
    assert {"missing": "no such run folder", "empty": "global_step", "header_only": "no rows",
            "no_csv": "stage folders"}[case] in err


def test_a_resumed_run_continues_its_tensorboard_steps_without_duplicates(tmp_path, monkeypatch):
    """Killed in iteration 4 after iteration 3 was logged but only iteration 2 saved: the resumed
    run's events hold each iteration's step once (TensorBoard's purge of the steps after the
    checkpoint), as scalars.csv does."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from taichi_insect.rl.ppo.trainer import Trainer

    run, batch = tmp_path / "run", ENVS * STEPS
    ppo = PPOConfig(seed=0, total_timesteps=5 * batch, num_steps=STEPS, save_every=2)
    real_update = Trainer.update

    def dying_update(self, ro):
        if self.iteration == 4:
            raise KeyboardInterrupt
        return real_update(self, ro)

    monkeypatch.setattr(Trainer, "update", dying_update)
    with pytest.raises(KeyboardInterrupt):
        Trainer(run, ppo, {"task": "altitude", "num_envs": ENVS}, progress=False).train()
    monkeypatch.setattr(Trainer, "update", real_update)
    Trainer.resume(run, progress=False).train()
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    steps = [e.step for e in acc.Scalars("charts/SPS")]
    assert steps == [k * batch for k in range(1, 6)]
    assert logger.read_csv(run)["global_step"] == [float(s) for s in steps]
