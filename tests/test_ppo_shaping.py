"""Progress shaping (ppo.progress_bonus): potential-based, telescoping, wired into the update."""

import pytest
import torch

from taichi_insect.rl.ppo_config import PPOConfig
from taichi_insect.rl.rewards import progress_shaping
from taichi_insect.rl.trainer import Trainer


def test_progress_shaping_telescopes_to_the_potential_difference():
    d = torch.tensor([5.0, 4.5, 4.7, 3.0, 0.1, 0.3], dtype=torch.float64)
    unit = 0.02
    for gamma in (1.0, 0.9):
        f = progress_shaping(d[:-1], d[1:], gamma, unit)
        discounted = (gamma ** torch.arange(len(f), dtype=torch.float64) * f).sum()
        # sum_t gamma^t (gamma Phi_{t+1} - Phi_t) = gamma^T Phi_T - Phi_0, Phi = -d / unit
        assert float(discounted) == pytest.approx(float(d[0] - gamma ** len(f) * d[-1]) / unit, rel=1e-12)
    # straight at the goal at top speed: about 1 per step
    assert float(progress_shaping(torch.tensor(1.0), torch.tensor(1.0 - unit), 1.0, unit)) == pytest.approx(1.0)


def test_progress_bonus_enters_the_update_with_consistent_distances(tmp_path):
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
    expect = 0.5 * ((dist[..., 0] - ppo.gamma * dist[..., 1]) / unit).mean()
    assert stats["rewards/progress_shaping"] == pytest.approx(float(expect), rel=1e-9)
    assert float(unit[0]) == pytest.approx(1.0 * float(tr.env.period[0]))  # hoverfly top speed 1 m/s


def test_progress_bonus_refused_without_species_speeds(tmp_path):
    with pytest.raises(ValueError, match="progress_bonus"):
        Trainer(tmp_path / "x", PPOConfig(progress_bonus=1.0), "altitude", {"num_envs": 2}, progress=False)
