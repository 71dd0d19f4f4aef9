"""Insects that share worlds (rl/env/worlds.py), the `swarm` task (swarm_task.py), the trainer's
handling of waiting insects and the PettingZoo adapter (pettingzoo_env.py)."""

import numpy as np
import pytest
import torch

from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.swarm_task import mirrored_box, slot_lattice
from taichi_insect.rl.env.vector_env import InsectVectorEnv
from taichi_insect.rl.env.worlds import Worlds


def swarm_config(n=16, k=8, **kw):
    return EnvConfig().replace(task="swarm", num_envs=n, seed=5, sensors={"image_size": 8},
                               simulation={"insects_per_world": k}, **kw)


def test_worlds_reset_when_their_last_insect_ends_and_not_before():
    w = Worlds(6, 3, "cpu")
    reset, leaving = w.end(torch.tensor([1, 0, 0, 0, 1, 0], dtype=torch.bool))
    assert not reset.any() and leaving.tolist() == [1, 0, 0, 0, 1, 0]
    assert w.active.tolist() == [0, 1, 1, 1, 0, 1]
    reset, leaving = w.end(torch.tensor([0, 1, 1, 0, 0, 0], dtype=torch.bool))
    assert reset.tolist() == [1, 1, 1, 0, 0, 0]  # world 0 is empty: it resets whole
    assert leaving.tolist() == [0, 0, 0, 0, 0, 0]
    assert w.active.tolist() == [1, 1, 1, 1, 0, 1]
    assert w.whole_worlds(torch.tensor([0, 0, 0, 1, 1, 1], dtype=torch.bool))
    assert not w.whole_worlds(torch.tensor([0, 0, 0, 1, 1, 0], dtype=torch.bool))
    with pytest.raises(ValueError, match="insects_per_world"):
        Worlds(7, 3, "cpu")


def test_slot_lattice_and_mirror():
    box = np.array([[-3.6, -1.0, 0.8], [-3.0, 1.0, 1.2]])
    other = mirrored_box(box, np.array([-4.0, -4, 0]), np.array([4.0, 4, 3]))
    np.testing.assert_allclose(other, [[3.0, -1.0, 0.8], [3.6, 1.0, 1.2]])
    centres, spacing = slot_lattice(box, 16)
    assert len(centres) >= 16
    assert np.all((centres >= box[0]) & (centres <= box[1]))
    d = np.linalg.norm(centres[:, None] - centres[None], axis=-1) + np.eye(len(centres)) * 9
    assert d.min() >= spacing.min() - 1e-12


def test_swarm_spawns_two_teams_that_swap_sides(f32):
    env = InsectVectorEnv(swarm_config())
    env.reset(seed=11)
    p, t = env.sim.position.double().cpu().numpy(), env.target_m().cpu().numpy()
    for w in range(2):
        a, b = slice(8 * w, 8 * w + 4), slice(8 * w + 4, 8 * w + 8)
        assert np.all(p[a, 0] < -2.9) and np.all(p[b, 0] > 2.9)  # team A left, team B right
        assert np.all(t[a, 0] > 2.9) and np.all(t[b, 0] < -2.9)  # each flies to the other side
        # every target is a distinct slot; team B starts in the slots team A flies to
        assert len({tuple(x) for x in t[8 * w:8 * w + 8].round(9)}) == 8
        start_slots_b = {tuple(x) for x in t[a][:, 1:].round(6)}
        nearest = [min(start_slots_b, key=lambda s: np.hypot(*(np.array(s) - q[1:]))) for q in p[b]]
        assert len(set(nearest)) == 4
        # insects of one world share the clock, so they share the time limit
        assert len(set(env.steps[8 * w:8 * w + 8].tolist())) == 1
    gap = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(16) * 9
    assert gap.min() > 4 * float(env.body_length[0])
    again = InsectVectorEnv(swarm_config())
    again.reset(seed=11)
    np.testing.assert_array_equal(again.target_m().cpu().numpy(), t)
    again.reset(seed=12)
    assert not np.allclose(again.target_m().cpu().numpy(), t)


def test_an_insect_that_ends_waits_out_of_the_scene_until_its_world_resets(f32):
    env = InsectVectorEnv(swarm_config(n=8, k=4))
    env.reset(seed=3)
    drop = env.trim_action.clone()
    drop[:, :] = -1.0  # smallest amplitude: every insect sinks to the ground, one by one
    ended, reset_seen = torch.zeros(8, dtype=torch.bool), False
    for _ in range(300):
        before = env.active.clone()
        _, r, te, tr, info = env.step(drop)
        assert torch.equal(info["active"], before)
        waiting = ~before
        assert not (te | tr)[waiting].any() and torch.all(r[waiting] == 0)
        assert not info["collision"][waiting].any()
        assert torch.all(info["reward_terms"][waiting] == 0)
        ended |= te | tr
        world_done = (~env.active.view(2, 4)).all(1)
        assert not world_done.any(), "an empty world is reset in the same step"
        if bool((te | tr).any()) and bool(env.active.all()):
            reset_seen = True
        still = waiting & ~env.active  # waited through the step, and waits on
        if still.any():
            assert torch.all(env.sim.position[still].double().abs() < 1e-9), "a waiting insect is parked"
        if reset_seen and ended.all():
            break
    assert ended.all() and reset_seen
    with pytest.raises(ValueError, match="whole worlds"):
        env.reset(options={"reset_mask": torch.tensor([1, 0, 0, 0, 0, 0, 0, 0], dtype=torch.bool)})


def test_a_world_shares_its_clock_and_its_air_but_not_its_targets(f32):
    cfg = EnvConfig().replace(task="goal", num_envs=8, seed=3, simulation={"insects_per_world": 4,
                                                                           "wind": {"kind": "turbulence"}})
    env = InsectVectorEnv(cfg)
    env.reset(seed=3)
    assert env.steps[:4].unique().numel() == 1 and env.steps[4:].unique().numel() == 1
    goal = (env.target_m() - env.sim.position.double()).cpu().numpy()
    assert len({tuple(g.round(9)) for g in goal[:4]}) == 4, "each insect draws its own goal"
    p = torch.zeros(8, 3, dtype=torch.float64)
    p[:, 2] = 1.0
    air = env.wind.sample(p, torch.zeros(8, dtype=torch.float64)).velocity
    assert torch.allclose(air[:4], air[:1].expand(4, 3)) and torch.allclose(air[4:], air[4:5].expand(4, 3))
    assert not torch.allclose(air[0], air[4]), "another world flies in other air"


def test_bad_world_settings_are_refused():
    with pytest.raises(ValueError, match="insects_per_world"):
        InsectVectorEnv(EnvConfig().replace(task="swarm", num_envs=4))
    with pytest.raises(ValueError, match="must divide num_envs"):
        InsectVectorEnv(swarm_config(n=10, k=4))
    with pytest.raises(ValueError, match="insects_per_world"):
        EnvConfig().replace(simulation={"insects_per_world": -1})
    with pytest.raises(ValueError, match="one control interval"):
        InsectVectorEnv(swarm_config(n=4, k=4, species=("hoverfly", "morpho")))


def test_the_trainer_drops_waiting_insects_from_the_update():
    from taichi_insect.rl.ppo.trainer import active_samples, active_terms

    active = torch.tensor([[1, 1, 0], [1, 0, 0]], dtype=torch.bool)
    ro = {"active": active, "terms": torch.arange(12.0).reshape(2, 3, 2)}
    batch = {"obs": {"state": torch.arange(6.0)[:, None]}, "logprobs": torch.arange(6.0)}
    kept = active_samples(batch, ro)
    assert kept["logprobs"].tolist() == [0.0, 1.0, 3.0]
    assert kept["obs"]["state"].flatten().tolist() == [0.0, 1.0, 3.0]
    assert active_terms(ro).shape == (3, 2)
    everyone = {"active": torch.ones(2, 3, dtype=torch.bool), "terms": ro["terms"]}
    assert active_samples(batch, everyone) is batch


def test_the_tracker_ends_no_episode_of_a_waiting_insect():
    from taichi_insect.rl.env.success import EpisodeTracker
    from taichi_insect.rl.env.tasks import get

    tr = EpisodeTracker(2, get("swarm"), torch.ones(2), torch.full((2,), 10), torch.ones(2), 1)
    z, f = torch.zeros(2), torch.zeros(2, dtype=torch.bool)
    one = torch.tensor([True, False])
    tr.step(torch.ones(2), torch.zeros(2, 1), z + 5, f, one, f, active=torch.tensor([True, True]))
    rec = tr.step(torch.ones(2), torch.zeros(2, 1), z + 5, one, one, f, active=torch.tensor([False, True]))
    assert rec is None and tr.ret[0] == 0 and not tr.collided[0]  # its sums stay clear while it waits
    rec = tr.step(torch.ones(2), torch.zeros(2, 1), z + 5, f, f, torch.tensor([False, True]),
                  active=torch.tensor([True, True]))
    assert rec["index"].tolist() == [1] and rec["length"].tolist() == [3]


def test_swarm_trains_one_iteration(f32, tmp_path):
    from taichi_insect.rl.ppo.ppo_config import PPOConfig
    from taichi_insect.rl.ppo.trainer import Trainer

    ppo = PPOConfig(total_timesteps=8 * 48, num_steps=48, num_minibatches=2, update_epochs=1, seed=0)
    env = {"task": "swarm", "num_envs": 8, "simulation": {"insects_per_world": 4},
           "sensors": {"image_size": 8}}
    trainer = Trainer(tmp_path / "run", ppo, env, progress=False)
    ro = trainer.rollout()
    assert not ro["active"].all(), "in 48 steps of a fresh policy some insect waits for its world"
    stats = trainer.update(ro)
    assert np.isfinite(stats["losses/value_loss"]) and np.isfinite(stats["losses/policy_loss"])


def test_the_pettingzoo_adapter_passes_the_parallel_api_test(f32):
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    from taichi_insect.rl.env.pettingzoo_env import SwarmParallelEnv

    env = SwarmParallelEnv(agents=4, sensors={"image_size": 8})
    parallel_api_test(env, num_cycles=40)
    parallel_seed_test(lambda: SwarmParallelEnv(agents=4, sensors={"image_size": 8}), num_cycles=10)
    obs, _ = env.reset(seed=2)
    assert set(obs) == set(env.possible_agents) and obs["hoverfly_0"]["depth"].shape == (1, 8, 8)
    with pytest.raises(ValueError, match="not in the scene"):
        env.step({"nobody": np.zeros(4)})


def test_sb3_refuses_insects_that_share_worlds(f32):
    pytest.importorskip("stable_baselines3")
    from taichi_insect.rl.env.sb3_vec_env import SB3VecEnv

    with pytest.raises(ValueError, match="share worlds"):
        SB3VecEnv(InsectVectorEnv(swarm_config(n=4, k=4)))


def test_a_refused_reset_mask_changes_nothing(f32):
    env = InsectVectorEnv(swarm_config(n=8, k=4))
    env.reset(seed=3)
    seeds, episodes = env.seeds.clone(), env.episode.clone()
    with pytest.raises(ValueError, match="whole worlds"):
        env.reset(seed=100, options={"reset_mask": torch.tensor([1, 0, 0, 0, 0, 0, 0, 0], dtype=torch.bool)})
    assert torch.equal(env.seeds, seeds) and torch.equal(env.episode, episodes)


def test_minibatches_of_a_thinned_batch_are_near_equal(tmp_path):
    from taichi_insect.rl.ppo.trainer import Trainer

    class Probe:  # the minibatch split alone, on a trainer's sizes
        local_batch_size, minibatch_size, device, minibatch_generator = 64, 16, "cpu", None
        ppo = type("P", (), {"num_minibatches": 4})()

    full = Trainer.minibatches(Probe(), 64)
    thin = Trainer.minibatches(Probe(), 37)
    assert [len(m) for m in full] == [16] * 4
    assert sorted(len(m) for m in thin) == [9, 9, 9, 10]
    assert sorted(torch.cat(thin).tolist()) == list(range(37))


def test_insects_of_a_world_spawn_apart_and_the_spread_is_seeded(f32):
    from taichi_insect.rl.env.worlds import SPAWN_GAP_BODY_LENGTHS

    cfg = EnvConfig().replace(task="goal", num_envs=256, seed=1, simulation={"insects_per_world": 128},
                              scene="pillars")
    env = InsectVectorEnv(cfg)
    env.reset(seed=1)
    p = env.sim.position.double().view(2, 128, 3)
    d = torch.cdist(p, p) + torch.eye(128, dtype=torch.float64) * 9
    assert float(d.min()) >= SPAWN_GAP_BODY_LENGTHS * float(env.body_length[0]) - 1e-9
    alone = InsectVectorEnv(cfg.replace(simulation={"insects_per_world": 1}))
    alone.reset(seed=1)
    q = alone.sim.position.double().view(2, 128, 3)
    e = torch.cdist(q, q) + torch.eye(128, dtype=torch.float64) * 9
    assert float(e.min()) < SPAWN_GAP_BODY_LENGTHS * float(env.body_length[0]), "alone, they may overlap"
    again = InsectVectorEnv(cfg)
    again.reset(seed=1)
    assert torch.equal(again.sim.position, env.sim.position)
