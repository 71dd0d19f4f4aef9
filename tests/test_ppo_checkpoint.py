"""Checkpoints: round trip, exact resume after an interruption, clear errors on bad files."""

import csv

import pytest
import torch

from taichi_insect.errors import DataFileError
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.trainer import Trainer
from taichi_insect.rl.ppo.warm_start import WarmStart

PPO = PPOConfig(seed=3, total_timesteps=6 * 8 * 16, num_steps=16, save_every=2, num_minibatches=2,
                update_epochs=2)
ENV = {"num_envs": 8}


def rows(run_dir):
    with open(run_dir / "scalars.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def params(trainer):
    out = {f"model.{k}": v for k, v in trainer.model.state_dict().items()}
    out.update({f"norm.{k}": v for k, v in trainer.norm.state_dict().items()})
    out["w"] = trainer.reward_weights.weights().detach()
    return out


def train_until_killed(run_dir, ppo, env, monkeypatch, dies_in: int) -> None:
    """A run killed (KeyboardInterrupt) inside iteration `dies_in`, before its update."""
    killed = Trainer(run_dir, ppo, env, progress=False)
    real_update = Trainer.update

    def dying_update(self, ro):
        if self.iteration == dies_in:
            raise KeyboardInterrupt
        return real_update(self, ro)

    monkeypatch.setattr(Trainer, "update", dying_update)
    with pytest.raises(KeyboardInterrupt):
        killed.train()
    monkeypatch.setattr(Trainer, "update", real_update)


def test_checkpoint_round_trip_loads_with_weights_only(tmp_path):
    tr = Trainer(tmp_path / "a", PPO, {"task": "altitude", **ENV}, progress=False)
    tr.train(until_iteration=2)
    path = tmp_path / "a" / "checkpoints" / "latest.pt"
    data = torch.load(path, weights_only=True)
    assert data["format"] == ckpt.FORMAT and data["iteration"] == 2 and data["global_step"] == 2 * 8 * 16
    for key in ("model", "optimizer", "normalizer", "reward_weights", "weights_optimizer", "rng", "env_state",
                "tracker", "ppo_config", "env"):
        assert key in data
    again = Trainer.resume(tmp_path / "a", progress=False)
    assert (again.iteration, again.global_step) == (2, tr.global_step)
    for k, v in params(tr).items():
        assert torch.equal(v, params(again)[k]), k
    assert torch.equal(again.env.obs["state"], tr.env.obs["state"])
    assert not list((tmp_path / "a" / "checkpoints").glob(".*tmp*"))  # atomic write left no temp file
    assert data["env"]["physics"] == "v2"  # new runs record the physics they train on


def test_checkpoints_without_a_physics_version_load_as_v1(tmp_path):
    tr = Trainer(tmp_path / "a", PPO, {"task": "altitude", **ENV}, progress=False)
    tr.train(until_iteration=1)
    path = tmp_path / "a" / "checkpoints" / "latest.pt"
    data = torch.load(path, weights_only=True)
    del data["env"]["physics"]
    torch.save(data, path)
    assert ckpt.load(path)["env"]["physics"] == "v1"


def test_resume_after_a_kill_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    full = Trainer(tmp_path / "full", PPO, {"task": "altitude", **ENV}, progress=False)
    full.train()
    # the killed run: dies inside iteration 5, after checkpoints at 2 and 4 and log rows 1-4
    train_until_killed(tmp_path / "killed", PPO, {"task": "altitude", **ENV}, monkeypatch, dies_in=5)
    assert torch.load(tmp_path / "killed" / "checkpoints" / "latest.pt", weights_only=True)["iteration"] == 4
    resumed = Trainer.resume(tmp_path / "killed", progress=False)
    assert (resumed.iteration, resumed.global_step) == (4, 4 * 8 * 16)
    resumed.train()
    assert (resumed.iteration, resumed.global_step) == (full.iteration, full.global_step) == (6, 6 * 8 * 16)
    for k, v in params(full).items():
        assert torch.equal(v, params(resumed)[k]), k
    a, b = rows(tmp_path / "full"), rows(tmp_path / "killed")
    assert [r["iteration"] for r in b] == [str(i) for i in range(1, 7)]
    for ra, rb in zip(a, b):
        for key in ("global_step", "losses/value_loss", "losses/approx_kl", "charts/episodic_return",
                    "weights/goal"):
            assert ra[key] == rb[key], (key, ra["iteration"])


def test_truncated_foreign_and_missing_checkpoints_give_clear_errors(tmp_path):
    tr = Trainer(tmp_path / "a", PPO, {"task": "altitude", **ENV}, progress=False)
    tr.train(until_iteration=1)
    good = (tmp_path / "a" / "checkpoints" / "latest.pt").read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good[: len(good) // 2])
    with pytest.raises(DataFileError, match=r"cut\.pt.*truncated or corrupt"):
        ckpt.load(cut)
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    with pytest.raises(DataFileError, match=r"empty\.pt.*truncated or corrupt"):
        ckpt.load(empty)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": torch.zeros(2)}, foreign)
    with pytest.raises(DataFileError, match=r"foreign\.pt.*not a taichi-insect PPO checkpoint"):
        ckpt.load(foreign)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"hello world" * 10)
    with pytest.raises(DataFileError, match=r"junk\.pt"):
        Trainer.resume(junk)
    with pytest.raises(DataFileError, match="no such checkpoint"):
        ckpt.load(tmp_path / "nowhere")


def test_warm_start_copies_the_policy_and_can_reset_its_exploration(tmp_path):
    src = Trainer(tmp_path / "src", PPO, {"task": "altitude", **ENV}, progress=False)
    src.train()
    keep = Trainer(tmp_path / "keep", PPO, {"task": "altitude", **ENV}, progress=False,
                   warm_start=WarmStart(init_from=str(tmp_path / "src")))
    for k, v in src.model.state_dict().items():
        assert torch.equal(v, keep.model.state_dict()[k]), k
    reset = Trainer(tmp_path / "reset", PPO, {"task": "altitude", **ENV}, progress=False,
                    warm_start=WarmStart(init_from=str(tmp_path / "src"), log_std=-3.0))
    assert torch.equal(reset.model.actor_logstd, torch.full_like(reset.model.actor_logstd, -3.0))
    for k, v in src.model.state_dict().items():
        if k != "actor_logstd":
            assert torch.equal(v, reset.model.state_dict()[k]), k


def test_vision_run_resumes_exactly_with_its_channels_last_update(tmp_path, monkeypatch, f32):
    """A depth-image run: its update runs the conv passes on channels-last weights (and creates
    Adam's conv state so), the checkpoints hold the standard layout; killed after the checkpoint
    at iteration 2 and resumed, it ends where the uninterrupted run ends, bit for bit."""
    ppo = PPOConfig(seed=5, total_timesteps=4 * 2 * 4, num_steps=4, save_every=2, num_minibatches=2,
                    update_epochs=1)
    env = {"task": "avoid", "species": ["hoverfly"], "num_envs": 2, "image_size": 8}
    full = Trainer(tmp_path / "full", ppo, env, progress=False)
    assert full.env.camera is not None
    full.train()
    train_until_killed(tmp_path / "killed", ppo, env, monkeypatch, dies_in=3)
    saved = torch.load(tmp_path / "killed" / "checkpoints" / "latest.pt", weights_only=True)
    assert saved["iteration"] == 2
    assert all(v.is_contiguous() for v in saved["model"].values())
    resumed = Trainer.resume(tmp_path / "killed", progress=False)
    resumed.train()
    assert resumed.iteration == full.iteration == 4
    for k, v in params(full).items():
        assert torch.equal(v, params(resumed)[k]), k


def test_the_checkpoints_due_after_an_iteration():
    due = [ckpt.names_due(i, stop=7, save_every=3, snapshot_every=None) for i in range(1, 8)]
    assert due == [(), (), ("latest.pt",), (), (), ("latest.pt",), ("latest.pt",)]  # every 3rd and the stop
    assert ckpt.names_due(4, stop=7, save_every=3, snapshot_every=2) == ("latest.pt", "iteration_000004.pt")
    assert ckpt.names_due(5, stop=7, save_every=3, snapshot_every=2) == ()
