"""Progress reward (ppo.progress_bonus): capped at the top speed, no closed path pays, in the update."""

import math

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
        return float(last.bias[2].detach())
    pulled, free = 3.0 - mean_after_update(10.0), 3.0 - mean_after_update(0.0)
    print("moved with / without the bound loss", pulled, free)
    # 4 epochs x 4 minibatches of Adam at lr 1e-3 move a parameter at most about 0.016
    assert pulled > 0.012 and abs(free) < 0.5 * pulled


def test_action_bound_coef_must_not_be_negative():
    with pytest.raises(ValueError, match="action_bound_coef"):
        PPOConfig(action_bound_coef=-1.0)



def test_turn_cost_is_half_one_minus_cos_of_a_turn_and_ignores_rotation_about_the_span():
    import numpy as np

    from taichi_insect.frames import quat_from_euler, quat_multiply
    from taichi_insect.rl.rewards import turn_cost

    def t(a):
        return torch.as_tensor(a, dtype=torch.float64)

    g = np.random.default_rng(0)
    n = 64
    q0 = np.asarray(quat_from_euler(g.uniform(-1.2, 1.2, n), g.uniform(-1.5, 1.5, n),
                                    g.uniform(-np.pi, np.pi, n)))
    dpsi, alpha = g.uniform(-np.pi, np.pi, n), g.uniform(-np.pi, np.pi, n)
    turn = np.stack([np.cos(dpsi / 2), 0 * dpsi, 0 * dpsi, np.sin(dpsi / 2)], -1)  # about world z
    swing = np.stack([np.cos(alpha / 2), 0 * alpha, np.sin(alpha / 2), 0 * alpha], -1)  # about body y
    turned = quat_multiply(turn, q0)
    torch.testing.assert_close(turn_cost(t(q0), t(turned)), t(0.5 * (1 - np.cos(dpsi))))
    torch.testing.assert_close(turn_cost(t(q0), t(-turned)), t(0.5 * (1 - np.cos(dpsi))))  # q, -q alike
    # the within-beat pitch swing, a rotation about the span axis, costs nothing at any attitude
    torch.testing.assert_close(turn_cost(t(q0), t(quat_multiply(q0, swing))), t(np.zeros(n)),
                               atol=1e-9, rtol=0)
    # a swing and a turn: the turn alone
    both = quat_multiply(turn, quat_multiply(q0, swing))
    torch.testing.assert_close(turn_cost(t(q0), t(both)), t(0.5 * (1 - np.cos(dpsi))))
    # a roll of a level body (about its horizontal long axis) leaves the span heading as it was
    level = np.asarray(quat_from_euler(0 * dpsi, 0 * dpsi, dpsi))
    rolled = np.asarray(quat_from_euler(g.uniform(-1.4, 1.4, n), 0 * dpsi, dpsi))
    torch.testing.assert_close(turn_cost(t(level), t(rolled)), t(np.zeros(n)), atol=1e-9, rtol=0)


def test_turn_penalty_enters_the_update_and_skips_episode_ends(tmp_path, f32):
    from taichi_insect.rl.rewards import turn_cost
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, turn_penalty=2.0, alive_bonus=2.0,
                    save_every=1000)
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
    with pytest.warns(UserWarning, match="turn_penalty 2.0 is above ppo.alive_bonus 0.0"):
        Trainer(tmp_path / "w", PPOConfig(turn_penalty=2.0), "goal",
                {"num_envs": 2, "species": ("hoverfly",)}, progress=False)


def test_reach_bonus_is_paid_once_per_episode_at_the_first_reach(tmp_path, f32):
    """The bonus marks exactly the steps where an episode first comes within 2 body lengths:
    recomputed here from the rollout's own distances and episode ends, then checked in the update."""
    ppo = PPOConfig(seed=3, total_timesteps=4 * 12, num_steps=12, reach_bonus=2.0, progress_bonus=0.5,
                    save_every=1000)
    tr = Trainer(tmp_path / "r", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",),
                                               "goal_radius_m": 0.03}, progress=False)
    ro = tr.rollout()
    d_after, done = ro["distances"][..., 1], ro["terminated"] | ro["truncated"]
    radius = 2 * tr.tracker.body_length
    expect = torch.zeros_like(ro["reached"])
    seen = torch.zeros(4, dtype=torch.bool)
    for t in range(12):  # a plain loop: first step within the radius in each episode
        near = d_after[t] < radius
        expect[t] = near & ~seen
        seen = (seen | near) & ~done[t]
    assert bool(expect.any()), "no episode reached its goal: the check would be empty"
    assert torch.equal(ro["reached"], expect)
    stats = tr.update(ro)
    assert stats["rewards/reach"] == pytest.approx(2.0 * float(expect.double().mean()), rel=1e-12)


def test_reach_bonus_refused_without_a_target_to_reach(tmp_path):
    with pytest.raises(ValueError, match="reach_bonus"):
        Trainer(tmp_path / "x", PPOConfig(reach_bonus=1.0), "hover", {"num_envs": 2}, progress=False)
    with pytest.raises(ValueError, match="reach_bonus and approach_bonus must be >= 0"):
        PPOConfig(reach_bonus=-1.0)


def test_observed_time_ends_the_return_at_the_limit(tmp_path, f32):
    """observe_time: a truncated step's bootstrap value is dropped (the limit is part of the
    task); without it the final observation's value is used. Poisoning those values tells."""
    env = {"num_envs": 3, "species": ("hoverfly",), "episode_seconds": {"hoverfly": 0.03}}

    def poisoned_change(observe_time):
        ppo = PPOConfig(seed=3, total_timesteps=3 * 8, num_steps=8, save_every=1000)
        tr = Trainer(tmp_path / f"t{observe_time}", ppo, "goal", {**env, "observe_time": observe_time},
                     progress=False)
        ro = tr.rollout()
        assert bool(ro["truncated"].any()), "no time limit in the rollout: the check would be empty"
        adv, ret, _ = tr.advantages(ro)
        ro["final_values"] = torch.where(ro["truncated"], 1e6, ro["final_values"])
        adv2, ret2, _ = tr.advantages(ro)
        return float((ret2 - ret).abs().max())

    assert poisoned_change(True) == 0.0
    assert poisoned_change(False) > 1e4


def test_critic_warmup_leaves_the_actor_unchanged_then_lets_it_learn(tmp_path, f32):
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6 * 2, num_steps=6, critic_warmup_iterations=1,
                    save_every=1000)
    tr = Trainer(tmp_path / "w", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",)}, progress=False)

    def actor():
        params = list(tr.model.actor.parameters()) + [tr.model.actor_logstd]
        return [p.detach().clone() for p in params]

    actor0 = actor()
    critic0 = [p.detach().clone() for p in tr.model.critic.parameters()]
    tr.train(until_iteration=1)
    actor1 = actor()
    assert all(torch.equal(a, b) for a, b in zip(actor0, actor1))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, tr.model.critic.parameters()))
    tr.train(until_iteration=2)
    assert not all(torch.equal(a, b) for a, b in zip(actor1, actor()))


def test_approach_reward_pays_each_halving_alike_and_nothing_inside_the_radius():
    from taichi_insect.rl.rewards import approach_reward
    r = 0.0625
    d = torch.tensor([4.0, 2.0, 1.0, 0.5, 0.25, 0.125, 0.0625, 0.03, 0.0625, 0.5], dtype=torch.float64)
    step = approach_reward(d[:-1], d[1:], r)
    torch.testing.assert_close(step[:6], torch.full((6,), math.log(2.0), dtype=torch.float64))
    assert float(step[6]) == 0.0 and float(step[7]) == 0.0  # within the radius: nothing
    assert float(step[8]) == pytest.approx(-float(torch.log(torch.tensor(8.0))))  # leaving costs
    assert float(step.sum()) == pytest.approx(float(torch.log(torch.tensor(4.0 / 0.5))))  # telescopes


def test_approach_bonus_enters_the_update(tmp_path, f32):
    from taichi_insect.rl.rewards import approach_reward
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, approach_bonus=0.7, save_every=1000)
    tr = Trainer(tmp_path / "a", ppo, "goal", {"num_envs": 4, "species": ("hoverfly",)}, progress=False)
    ro = tr.rollout()
    dist = ro["distances"]
    stats = tr.update(ro)
    radius = 2 * tr.tracker.body_length
    expect = 0.7 * approach_reward(dist[..., 0], dist[..., 1], radius).mean()
    assert stats["rewards/approach"] == pytest.approx(float(expect), rel=1e-9)
    assert float(radius[0]) == pytest.approx(2 * 0.014, rel=0.2)  # two hoverfly body lengths
    with pytest.raises(ValueError, match="approach_bonus"):
        Trainer(tmp_path / "h", PPOConfig(approach_bonus=1.0), "hover", {"num_envs": 2}, progress=False)
