"""Reward terms owned by the env (rewards.py): each term's math, the env's total of its named
terms, the terms' constraints, and the trainer's use of the env's reward."""

import math
import re
from pathlib import Path

import pytest
import torch

from taichi_insect.rl.env.rewards import TERMS, approach_reward, progress_reward, turn_cost
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.trainer import Trainer
from taichi_insect.rl.ppo.warm_start import WarmStart

HOVERFLY = {"task": "goal", "num_envs": 4, "species": ("hoverfly",)}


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


def test_action_bound_loss_is_the_squared_excess_outside_the_box():
    from taichi_insect.rl.ppo.networks import action_bound_loss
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
        from taichi_insect.rl.ppo.networks import NetworkConfig
        ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, save_every=1000, action_bound_coef=coef,
                        learning_rate=1e-3)
        tr = Trainer(tmp_path / f"b{coef}", ppo, HOVERFLY, NetworkConfig(init_log_std=-3.0), progress=False)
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

    from taichi_insect.physics.frames import quat_from_euler, quat_multiply
    from taichi_insect.rl.env.rewards import turn_cost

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


ALL_TERMS = {"goal": 1.0, "kinematic": 0.02, "dynamics": 1e-4, "balance": 1e-8, "collision": 1.0,
             "alive": 0.7, "progress": 0.5, "approach": 0.3, "reach": 2.0, "finish": 1.5, "turn": 0.4,
             "hold_turn": 0.6, "attitude": 0.8, "within_bound": 0.5, "tracking": 0.9, "track_velocity": 0.25}


def test_the_env_rewards_the_weighted_sum_of_its_named_terms_each_recomputed_outside(f32):
    """Every shaping term recomputed from quantities read around env.step (distances, attitudes,
    termination, first reach and steps left by a plain loop), and the reward = clip(sum sign w r
    of the per-step terms) + w_finish r_finish; an arrival (end_at_target) ends the episode."""
    from taichi_insect.rl import make

    env = make("goal", num_envs=6, species=("hoverfly",), goal_radius_m=0.03, rewards=ALL_TERMS,
               reward_clip=2.0, episode_seconds={"hoverfly": 0.1}, approach_floor_body_lengths=1.0,
               end_at_target=True)
    assert env.reward_names == tuple(TERMS)  # the registry's order, whatever the config's
    env.reset(seed=5)
    g = torch.Generator().manual_seed(1)
    col = {n: i for i, n in enumerate(env.reward_names)}
    seen = torch.zeros(6, dtype=torch.bool)
    reaches = arrivals = 0
    for _ in range(14):
        d0, q0 = env.distance_m().clone(), env.sim.quaternion.double().clone()
        p0 = env.sim.position.double().clone()
        spawn_q = env.attitude_ref.clone()  # the attitude at the episode's spawn (no push here)
        steps = env.steps.clone() + 1  # episodes may start part-way (staggered starts)
        action = env.trim_action.float() + 0.3 * (torch.rand(6, env.n_actions, generator=g) - 0.5)
        _, reward, term, trunc, info = env.step(action)
        terms, d1, done = info["reward_terms"].double(), info["distance_m"].double(), term | trunc
        live = ~info["diverged"]
        torch.testing.assert_close(terms[live, col["progress"]],
                                   progress_reward(d0, d1,
                                                   env.top_speed_step_m())[live], rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(terms[live, col["approach"]],
                                   approach_reward(d0, d1,
                                                   env.body_length_m())[live], rtol=1e-5, atol=1e-6)
        arrived = info["arrived"]
        crashed = term & ~arrived
        assert torch.equal(terms[live, col["alive"]], (~crashed[live]).double())
        near = d1 < 2 * env.body_length_m()
        first = near & ~seen
        reaches += int(first.sum())
        arrivals += int(arrived.sum())
        assert torch.equal(terms[live, col["reach"]], first[live].double())
        assert torch.equal(arrived, first & ~crashed) and bool(term[arrived].all())
        left = (env.max_steps - steps).clamp(min=0).double()
        assert torch.equal(terms[live, col["finish"]], torch.where(first, left, 0.0)[live])
        seen = (seen | near) & ~done
        flying = ~done  # after an auto-reset the attitude read here is the next episode's
        torch.testing.assert_close(terms[flying, col["turn"]],
                                   turn_cost(q0, env.sim.quaternion.double())[flying].float().double(),
                                   rtol=1e-4, atol=1e-6)
        assert not bool(terms[:, col["hold_turn"]].any())  # an arrival ends the episode: nothing is held
        q1 = env.sim.quaternion.double()
        angle = 2 * torch.arccos((q1 * spawn_q).sum(-1).abs().clamp(max=1.0))
        torch.testing.assert_close(terms[flying, col["attitude"]], (0.5 * (1 - torch.cos(angle)))[flying],
                                   rtol=1e-4, atol=1e-6)
        assert bool((terms[flying, col["attitude"]] > 0).any())
        # no push: the rotation angle against the 10 deg bound
        torch.testing.assert_close(terms[flying, col["within_bound"]],
                                   torch.exp(-(angle / math.radians(10.0)) ** 2)[flying],
                                   rtol=1e-4, atol=1e-6)
        scale = env.body_length_m().double()  # track_tolerance_body_lengths 1
        gauss = torch.exp(-d1 * d1 / (2 * scale * scale))
        torch.testing.assert_close(terms[live, col["tracking"]], gauss[live], rtol=1e-5, atol=1e-6)
        u = (env.sim.position.double() - p0) / env.period.double()[:, None]  # a fixed target: -u is the gap
        speed_gauss = torch.exp(-(u * u).sum(-1) / (2 * 0.05 ** 2))  # track_velocity_tolerance_m_s 0.05
        torch.testing.assert_close(terms[flying, col["track_velocity"]], speed_gauss[flying],
                                   rtol=1e-4, atol=1e-6)
        signs = torch.tensor([TERMS[n].sign for n in env.reward_names], dtype=torch.float64)
        w = torch.tensor([ALL_TERMS[n] for n in env.reward_names], dtype=torch.float64)
        once = torch.tensor([n == "finish" for n in env.reward_names])
        expect = (terms * signs * w * ~once).sum(-1).clamp(-2, 2) + (terms * signs * w * once).sum(-1)
        torch.testing.assert_close(reward.double(), expect, rtol=1e-5, atol=1e-5)
    assert reaches > 0 and arrivals > 0, "no insect reached its goal: the reach checks would be empty"


def test_hold_turn_is_the_turn_cost_on_the_steps_after_the_arrival(f32):
    """hold_turn, recomputed by a plain loop: zero until the step after an insect first came
    within the reach radius, then the turn term, until its episode ends."""
    from taichi_insect.rl import make

    n = 8
    env = make("goal", num_envs=n, species=("hoverfly",), goal_radius_m=0.05,
               rewards={"alive": 1.0, "turn": 1.0, "hold_turn": 1.0}, episode_seconds={"hoverfly": 0.15})
    env.reset(seed=3)
    g = torch.Generator().manual_seed(2)
    col = {k: i for i, k in enumerate(env.reward_names)}
    held = torch.zeros(n, dtype=torch.bool)
    held_steps = free_steps = 0
    for _ in range(16):
        action = env.trim_action.float() + 0.3 * (torch.rand(n, env.n_actions, generator=g) - 0.5)
        _, _, term, trunc, info = env.step(action)
        terms, done = info["reward_terms"].double(), term | trunc
        live = ~info["diverged"]
        torch.testing.assert_close(terms[live, col["hold_turn"]],
                                   torch.where(held, terms[:, col["turn"]], 0.0)[live])
        held_steps += int((held & live).sum())
        free_steps += int((~held & live).sum())
        held = (held | (info["distance_m"].double() < 2 * env.body_length_m())) & ~done
    assert held_steps > 0 and free_steps > 0, (held_steps, free_steps)


def test_an_arrival_is_a_success_and_finish_needs_end_at_target():
    """The tracker reads an arrival as an episode that reached its limit: a success unless it
    collided, its record not terminated; without end_at_target the finish term is refused."""
    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.success import EpisodeTracker
    from taichi_insect.rl.env.tasks import get as task

    n = 3
    tr = EpisodeTracker(n, task("avoid"), torch.full((n,), 0.01), torch.tensor([10, 10, 10]),
                        torch.full((n,), 0.1), 1)
    z, f = torch.zeros(n), torch.zeros(n, dtype=torch.bool)
    far = torch.ones(n)
    assert tr.step(z, z[:, None], far, f, f, f) is None
    near = torch.tensor([0.005, 0.005, 1.0])  # 0 and 1 within 2 L; 1 collided, 2 crashes
    hit = torch.tensor([False, True, False])
    ends = torch.tensor([True, True, True])
    arrived = torch.tensor([True, False, False])
    rec = tr.step(z, z[:, None], near, hit, ends, f, arrived)
    assert rec["success"].tolist() == [True, False, False]
    assert rec["terminated"].tolist() == [False, True, True]
    assert rec["time_to_goal_s"][0].item() == pytest.approx(0.2)
    with pytest.raises(ValueError, match="'finish'.*end_at_target = true"):
        EnvConfig(task="avoid", rewards={"goal": 1.0, "finish": 2.0})
    EnvConfig().replace(task="avoid", rewards={"goal": 1.0, "finish": 2.0}, end_at_target=True)
    with pytest.raises(ValueError, match="end_at_target needs a task with one target"):
        EnvConfig().replace(task="hover", end_at_target=True)


def test_the_tracker_given_the_envs_reached_keeps_the_records_it_computes_from_the_distance(f32):
    """The env's on-device `reached` (info["reached"]) against the tracker's own comparison of the
    observed distance with the reach radius: the same records over episodes that reach."""
    from taichi_insect.rl import make
    from taichi_insect.rl.env.success import EpisodeTracker

    env = make("goal", num_envs=4, species=("hoverfly",), goal_radius_m=0.05, end_at_target=True)
    trackers = [EpisodeTracker(4, env.task, env.body_length_m(), env.max_steps, env.control_period_s(),
                               len(env.reward_names)) for _ in range(2)]
    env.reset(seed=3)
    gen, reached, records = torch.Generator().manual_seed(0), 0, [[], []]
    for _ in range(40):
        a = env.trim_action.float() + 0.3 * torch.randn(4, env.n_actions, generator=gen)
        _, reward, term, trunc, info = env.step(a)
        reached += int(info["reached"].sum())
        args = (reward, info["reward_terms"], info["distance_m"], info["collision"], term, trunc,
                info["arrived"])
        for tracker, out, kw in zip(trackers, records, ({"reached": info["reached"]}, {})):
            rec = tracker.step(*args, **kw)
            out += [] if rec is None else [rec]
    assert reached > 0 and len(records[0]) > 0
    for a, b in zip(*records):
        for key in a:
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True)
    assert len(records[0]) == len(records[1])


def test_reward_terms_the_task_cannot_have_and_unknown_terms_are_refused():
    from taichi_insect.rl.env.config import EnvConfig

    for name in ("reach", "approach"):
        with pytest.raises(ValueError, match=f"reward term '{name}' needs a task with one target"):
            EnvConfig(task="hover", rewards={"goal": 1.0, name: 1.0})
    with pytest.raises(ValueError, match="reward term 'speed' unknown; allowed: goal, kinematic"):
        EnvConfig(rewards={"goal": 1.0, "speed": 1.0})
    with pytest.raises(ValueError, match="weight >= 0"):
        EnvConfig(rewards={"goal": -1.0})


def test_the_trainer_learns_on_the_env_reward_and_weights_the_named_terms(tmp_path, f32):
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6, num_steps=6, save_every=1000)
    tr = Trainer(tmp_path / "t", ppo, {**HOVERFLY, "rewards": {"goal": 1.0, "alive": 1.0, "turn": 0.5}},
                 progress=False)
    assert tr.reward_weights.names == ("goal", "alive", "turn")
    ro = tr.rollout()
    assert ro["terms"].shape == (6, 4, 3)
    recomputed = tr.reward_weights.rewards(ro["terms"]).clamp(-10, 10)  # the env's default clip
    torch.testing.assert_close(ro["rewards"], recomputed, rtol=1e-5, atol=1e-5)
    tr.update(ro)
    tr.update_weights(ro["terms"])
    torch.testing.assert_close(tr.env.weights, tr.reward_weights.weights().detach())


def test_no_code_outside_the_task_registry_branches_on_a_task_name():
    """Tasks are objects: a comparison of a task name with a string, or a test of it against a
    tuple of names, may only appear in rl/env/tasks.py."""
    root = Path(__file__).resolve().parents[1] / "taichi_insect"
    pattern = re.compile(r"""task[\w.]*\s*(==|!=|\bin\b|\bnot in\b)\s*[("'\[]""")
    offenders = [f"{p.relative_to(root)}:{k}: {line.strip()}"
                 for p in root.rglob("*.py") if p.name != "tasks.py"
                 for k, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not offenders, offenders


def test_observed_time_ends_the_return_at_the_limit(tmp_path, f32):
    """observe_time: a truncated step's bootstrap value is dropped (the limit is part of the
    task); without it the final observation's value is used. Poisoning those values tells."""
    env = {"num_envs": 3, "species": ("hoverfly",), "episode_seconds": {"hoverfly": 0.03}}

    def poisoned_change(observe_time):
        ppo = PPOConfig(seed=3, total_timesteps=3 * 8, num_steps=8, save_every=1000)
        tr = Trainer(tmp_path / f"t{observe_time}", ppo, {**env, "task": "goal",
                                                          "observe_time": observe_time},
                     progress=False)
        ro = tr.rollout()
        assert bool(ro["truncated"].any()), "no time limit in the rollout: the check would be empty"
        adv, ret = tr.advantages(ro)
        ro["final_values"] = torch.where(ro["truncated"], 1e6, ro["final_values"])
        adv2, ret2 = tr.advantages(ro)
        return float((ret2 - ret).abs().max())

    assert poisoned_change(True) == 0.0
    assert poisoned_change(False) > 1e4


def test_critic_warmup_leaves_the_actor_unchanged_then_lets_it_learn(tmp_path, f32):
    ppo = PPOConfig(seed=3, total_timesteps=4 * 6 * 2, num_steps=6, save_every=1000)
    tr = Trainer(tmp_path / "w", ppo, HOVERFLY, warm_start=WarmStart(critic_warmup_iterations=1),
                 progress=False)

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
    from taichi_insect.rl.env.rewards import approach_reward
    r = 0.0625
    d = torch.tensor([4.0, 2.0, 1.0, 0.5, 0.25, 0.125, 0.0625, 0.03, 0.0625, 0.5], dtype=torch.float64)
    step = approach_reward(d[:-1], d[1:], r)
    torch.testing.assert_close(step[:6], torch.full((6,), math.log(2.0), dtype=torch.float64))
    assert float(step[6]) == 0.0 and float(step[7]) == 0.0  # within the radius: nothing
    assert float(step[8]) == pytest.approx(-float(torch.log(torch.tensor(8.0))))  # leaving costs
    assert float(step.sum()) == pytest.approx(float(torch.log(torch.tensor(4.0 / 0.5))))  # telescopes
