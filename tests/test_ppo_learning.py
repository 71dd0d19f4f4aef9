"""Learning smoke test: PPO on the 1-D point-mass altitude hold clearly beats random."""

import os
import platform
import subprocess
import sys

import pytest
import torch
from point_mass import PointMassAltitudeEnv

from taichi_insect.rl.env.success import EpisodeTracker
from taichi_insect.rl.env.tasks import get as task
from taichi_insect.rl.eval.evaluate import evaluate
from taichi_insect.rl.ppo.allocator import USER_SETTINGS
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import WeightLearning
from taichi_insect.rl.ppo.trainer import Trainer


def random_policy(episodes=64, seed=12345):
    env = PointMassAltitudeEnv(episodes, seed=seed)
    env.reset(seed=seed)
    tr = EpisodeTracker(episodes, env.task, env.body_length, env.max_steps, env.period, 2)
    g = torch.Generator().manual_seed(0)
    recs = []
    for _ in range(env.max_steps[0].item()):
        _, r, te, trn, info = env.step(torch.rand(episodes, 1, generator=g) * 2 - 1)
        rec = tr.step(r, info["reward_terms"], info["distance_m"], info["collision"], te, trn)
        if rec is not None:
            recs.append(rec)
    return (torch.cat([x["return"] for x in recs]).mean().item(),
            torch.cat([x["success"] for x in recs]).double().mean().item())


def test_ppo_learns_altitude_hold_within_a_small_cpu_budget(tmp_path):
    ppo = PPOConfig(seed=1, total_timesteps=24_576, num_steps=32, learning_rate=3e-3, save_every=1000)
    res = Trainer(tmp_path / "run", ppo, {"task": "altitude", "num_envs": 32}, progress=False).train()
    assert res["global_step"] == 24_576  # the budget is in environment steps (its time: `bench`)
    trained = evaluate(tmp_path / "run", episodes=64)
    rand_return, rand_success = random_policy()
    assert rand_success < 0.1
    assert trained["success_rate"] >= 0.8, trained
    assert trained["mean_return"] > rand_return + 20, (trained["mean_return"], rand_return)


def test_variants_run_adaptive_kl_clipped_value_loss_fixed_weights(tmp_path):
    ppo = PPOConfig(seed=2, total_timesteps=3 * 8 * 8, num_steps=8, lr_schedule="adaptive_kl",
                    desired_kl=1e-6,
                    clip_vloss=True, target_kl=1.0, save_every=1000)
    tr = Trainer(tmp_path / "v", ppo, {"task": "altitude", "num_envs": 8}, progress=False,
                 weights=WeightLearning(learn=False))
    res = tr.train()
    assert res["iteration"] == 3
    assert tr.optimizer.param_groups[0]["lr"] < ppo.learning_rate  # KL above 2 x desired: lr shrinks
    torch.testing.assert_close(tr.reward_weights.weights(), tr.reward_weights.w0)  # fixed weights


def test_episode_records_hold_the_closest_approach_and_reset_it():
    """Two insects, body length 1 cm: insect 0 comes within 0.03 m and ends (a timeout),
    insect 1 flies on; the next episode of insect 0 starts its closest approach afresh."""
    n = 2
    tr = EpisodeTracker(n, task("goal"), torch.full((n,), 0.01), torch.tensor([3, 10]), torch.full((n,), 0.1))
    zeros, no = torch.zeros(n), torch.zeros(n, dtype=torch.bool)

    def step(d, terminated=no, truncated=no):
        return tr.step(zeros, torch.zeros(n, 5), torch.tensor(d, dtype=torch.float64), no,
                       terminated, truncated)

    assert step([0.5, 0.4]) is None and step([0.03, 0.2]) is None
    rec = step([0.3, 0.1], truncated=torch.tensor([True, False]))
    assert rec["index"].tolist() == [0] and rec["closest_m"].tolist() == [0.03]
    assert not bool(rec["success"][0])  # 0.03 m is 3 body lengths: no success
    step([0.7, 0.05])
    rec = step([0.6, 0.3], terminated=torch.tensor([True, True]))
    assert rec["closest_m"].tolist() == [0.6, 0.05]


def test_auto_threads_one_in_the_rollout_and_the_cores_in_the_update(tmp_path, monkeypatch):
    import os

    from taichi_insect.rl.ppo.trainer import torch_threads

    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert torch_threads(0, vision=False) == (1, 4)
    assert torch_threads(0, vision=False, world_size=2) == (1, 2)  # the cores shared over the ranks
    assert torch_threads(0, vision=True) == (1, 2)
    assert torch_threads(3, vision=False) == (3, 3)
    assert torch_threads(None, vision=True) == (None, None)
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")  # two runs side by side: each its half, not all 4
    assert torch_threads(0, vision=False) == (1, 2)
    monkeypatch.delenv("LOCAL_WORLD_SIZE")
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    before = torch.get_num_threads()
    try:
        tr = Trainer(tmp_path / "t", PPOConfig(total_timesteps=64, num_steps=8, save_every=1000),
                     {"task": "altitude", "num_envs": 8}, progress=False)
        ro = tr.rollout()
        assert torch.get_num_threads() == 1
        tr.update(ro)
        assert torch.get_num_threads() == 2
        tr.rollout()
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_allocator_settings_apply_once_on_glibc_and_step_aside_for_the_users_own():
    """allocator.keep_freed_memory (called by the Trainer) sets glibc's mmap and trim thresholds
    on Linux; TAICHI_INSECT_MALLOC=default or the user's own MALLOC_* variables turn it off.
    Each case runs in a fresh process, since the settings are process-wide."""
    if not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        pytest.skip("glibc's malloc settings: Linux with glibc only")
    code = ("from taichi_insect.rl.ppo import allocator; "
            "print(allocator.keep_freed_memory(), allocator.keep_freed_memory())")
    base = {k: v for k, v in os.environ.items() if k not in (*USER_SETTINGS, "TAICHI_INSECT_MALLOC")}

    def run(extra):
        out = subprocess.run([sys.executable, "-c", code], env={**base, **extra}, capture_output=True,
                             text=True, check=True)
        return out.stdout.split()

    assert run({}) == ["True", "True"]
    assert run({"TAICHI_INSECT_MALLOC": "default"}) == ["False", "False"]
    assert run({"MALLOC_TRIM_THRESHOLD_": "1000000"}) == ["False", "False"]
