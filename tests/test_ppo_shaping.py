"""Progress reward (ppo.progress_bonus): capped at the top speed, no closed path pays, in the update."""

import pytest
import torch

from taichi_insect.rl.ppo_config import PPOConfig
from taichi_insect.rl.rewards import progress_reward
from taichi_insect.rl.trainer import Trainer


def test_progress_reward_caps_at_top_speed_and_no_closed_path_pays():
    unit = 0.02
    after = torch.tensor([1.0 - unit, 1.0 - 3 * unit, 1.0, 1.01])
    r = progress_reward(torch.ones(4), after, unit)
    torch.testing.assert_close(r, torch.tensor([1.0, 1.0, 0.0, -0.5]))  # top speed, 3x (capped), still, back
    g = torch.Generator().manual_seed(0)
    for _ in range(20):  # random closed paths (back where they started): the sum is never positive
        d = torch.cat([torch.tensor([2.0]), 2.0 + 0.05 * torch.randn(30, generator=g), torch.tensor([2.0])])
        assert float(progress_reward(d[:-1], d[1:], unit).sum()) <= 1e-12
    d = torch.linspace(3.0, 0.5, 40)  # an episode earns at most (d_0 - d_T) / unit
    assert float(progress_reward(d[:-1], d[1:], unit).sum()) <= (3.0 - 0.5) / unit + 1e-9


def test_progress_bonus_enters_the_update_with_consistent_distances(tmp_path, f32):
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, progress_bonus=0.5, save_every=1000)
    tr = Trainer(tmp_path / "p", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",)}, progress=False)
    ro = tr.rollout()
    dist = ro["distances"]
    done = ro["terminated"] | ro["truncated"]
    # a step's "after" distance is the next step's "before" one unless the episode ended
    cont = ~done[:-1]
    torch.testing.assert_close(dist[1:, :, 0][cont], dist[:-1, :, 1][cont], rtol=1e-6, atol=1e-7)
    stats = tr.update(ro)
    unit = tr.env.top_speed_step_m()
    expect = 0.5 * ((dist[..., 0] - dist[..., 1]) / unit).clamp(max=1.0).mean()
    assert stats["rewards/progress"] == pytest.approx(float(expect), rel=1e-9)
    assert float(unit[0]) == pytest.approx(1.0 * float(tr.env.period[0]))  # hoverfly top speed 1 m/s


def test_progress_bonus_refused_without_species_speeds(tmp_path):
    with pytest.raises(ValueError, match="progress_bonus"):
        Trainer(tmp_path / "x", PPOConfig(progress_bonus=1.0), "altitude", {"num_envs": 2}, progress=False)
