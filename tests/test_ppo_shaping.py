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


def test_action_bound_loss_is_the_squared_excess_outside_the_box():
    from taichi_insect.rl.networks import action_bound_loss
    mean = torch.tensor([[0.5, -0.9, 1.0], [1.5, -2.0, 0.0]], requires_grad=True)
    loss = action_bound_loss(mean)
    # inside the box: nothing; outside: the squared excess, summed per row, averaged over rows
    assert float(loss.detach()) == pytest.approx((0.0 + 0.25 + 1.0) / 2)
    loss.backward()  # pushes only the means past a bound, inward
    torch.testing.assert_close(mean.grad, torch.tensor([[0.0, 0.0, 0.0], [0.5, -1.0, 0.0]]))


def test_action_bound_coef_pulls_a_saturated_mean_back_into_the_box(tmp_path, f32):
    """With the actor's bias on one action far past +1 every sample clips to the same command, so
    only the bound loss moves it: one update with the coefficient lowers it, one without does not
    on that account (the policy loss alone gives it no systematic pull)."""
    def mean_after_update(coef):
        ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, save_every=1000, action_bound_coef=coef,
                        init_log_std=-3.0, learning_rate=1e-3)
        tr = Trainer(tmp_path / f"b{coef}", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",)},
                     progress=False)
        last = [m for m in tr.model.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.bias[2] = 3.0
        tr.update(tr.rollout())
        return float(last.bias[2])
    pulled, free = 3.0 - mean_after_update(10.0), 3.0 - mean_after_update(0.0)
    print("moved with / without the bound loss", pulled, free)
    # 4 epochs x 4 minibatches of Adam at lr 1e-3 move a parameter at most about 0.016
    assert pulled > 0.012 and abs(free) < 0.5 * pulled


def test_action_bound_coef_must_not_be_negative():
    with pytest.raises(ValueError, match="action_bound_coef"):
        PPOConfig(action_bound_coef=-1.0)



def _random_quats(n, seed):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(n, 4, generator=g, dtype=torch.float64)
    return q / q.norm(dim=-1, keepdim=True)


def _axis_angle(axis, angle):
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return torch.cat([torch.cos(angle / 2)[:, None], torch.sin(angle / 2)[:, None] * axis], -1)


def test_turn_cost_charges_the_twist_about_the_vertical_whatever_the_attitude():
    from taichi_insect.frames import quat_multiply
    from taichi_insect.rl.rewards import turn_cost
    import numpy as np
    n = 64
    q0 = _random_quats(n, 0)  # any attitude: rolled, pitched past 90 deg, upside down
    g = torch.Generator().manual_seed(1)
    angle = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * np.pi
    vertical = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64).expand(n, 3)
    turned = torch.as_tensor(quat_multiply(_axis_angle(vertical, angle).numpy(), q0.numpy()))
    torch.testing.assert_close(turn_cost(q0, turned), 0.5 * (1 - torch.cos(angle)))  # (1 - cos psi) / 2
    torch.testing.assert_close(turn_cost(q0, -turned), 0.5 * (1 - torch.cos(angle)))  # q and -q alike
    # a rotation about any horizontal axis (a pitch swing, a roll of a level body) has no twist
    horizontal = torch.cat([torch.randn(n, 2, generator=g, dtype=torch.float64), torch.zeros(n, 1,
                           dtype=torch.float64)], -1)
    swung = torch.as_tensor(quat_multiply(_axis_angle(horizontal, 0.9 * angle).numpy(), q0.numpy()))
    torch.testing.assert_close(turn_cost(q0, swung), torch.zeros(n, dtype=torch.float64), atol=1e-12, rtol=0)
    # swing then twist: the twist alone is charged
    both = torch.as_tensor(quat_multiply(_axis_angle(vertical, angle).numpy(), swung.numpy()))
    torch.testing.assert_close(turn_cost(swung, both), 0.5 * (1 - torch.cos(angle)))
    cost = turn_cost(q0, _random_quats(n, 2))
    assert float(cost.min()) >= 0.0 and float(cost.max()) <= 1.0


def test_turn_penalty_enters_the_update_and_skips_episode_ends(tmp_path, f32):
    from taichi_insect.rl.rewards import turn_cost
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, turn_penalty=2.0, save_every=1000)
    tr = Trainer(tmp_path / "t", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",)}, progress=False)
    ro = tr.rollout()
    att, done = ro["attitudes"], ro["terminated"] | ro["truncated"]
    cont = ~done[:-1]  # a step's "after" attitude is the next step's "before" one unless the episode ended
    torch.testing.assert_close(att[1:, :, 0][cont], att[:-1, :, 1][cont])
    cost = turn_cost(att[..., 0, :], att[..., 1, :])
    assert float(cost.max()) > 0.0  # the insects do turn a little
    stats = tr.update(ro)
    expect = 2.0 * torch.where(done, 0.0, cost).mean()
    assert stats["rewards/turn"] == pytest.approx(float(expect), rel=1e-9)
    with pytest.raises(ValueError, match="turn_penalty"):
        Trainer(tmp_path / "x", PPOConfig(turn_penalty=1.0), "altitude", {"num_envs": 2}, progress=False)
