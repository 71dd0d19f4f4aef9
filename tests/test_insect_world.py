"""Insects sharing a world in the env (rl/env/insect_world.py): the setting, the insect_collision
termination and its counts, the neighbours observation against brute force, eval's outcomes."""

import numpy as np
import pytest
import torch

from taichi_insect.rl.env.observations import DEFAULT_STATE

K, R = 3, 0.5
TERMS = ["collision", "insect_collision", "out_of_bounds", "divergence"]


def make(**kw):
    from taichi_insect.rl import make as make_env

    return make_env("hover", **kw)


@pytest.fixture(scope="module")
def shared(f32):
    """8 insects, worlds of 2 (0-1, 2-3, 4-5, 6-7), the neighbours observed, insect collisions end."""
    observation = {"state": [*DEFAULT_STATE, "neighbours"], "neighbours": K, "neighbour_range_m": R}
    return make(num_envs=8, simulation={"insects_per_world": 2}, termination={"terms": TERMS},
                observation=observation)


def test_the_setting_is_checked():
    from taichi_insect.rl.env.config import EnvConfig

    with pytest.raises(ValueError, match="insects_per_world must lie in"):
        EnvConfig().replace(simulation={"insects_per_world": -1})
    with pytest.raises(ValueError, match="insects_per_world = 3 must divide num_envs = 64"):
        EnvConfig().replace(simulation={"insects_per_world": 3})
    with pytest.raises(ValueError, match="'insect_collision' needs insects sharing a world"):
        EnvConfig().replace(termination={"terms": TERMS})
    with pytest.raises(ValueError, match="neighbours must lie in"):
        EnvConfig().replace(observation={"neighbours": 0})
    with pytest.raises(ValueError, match="neighbour_range_m must lie in"):
        EnvConfig().replace(observation={"neighbour_range_m": 0.0})
    EnvConfig().replace(simulation={"insects_per_world": 0}, termination={"terms": TERMS})
    EnvConfig().replace(simulation={"insects_per_world": 16})


def test_alone_builds_nothing_and_the_neighbours_read_none(f32):
    env = make(num_envs=4, observation={"state": [*DEFAULT_STATE, "neighbours"], "neighbours": 2})
    assert env.insect_grid is None and env.insect_contacts is None and bool(env.insect_present.all())
    obs, _ = env.reset(seed=0)
    _, _, _, _, info = env.step(env.trim_action)
    assert info["counts"]["insect_collisions"] == 0 and not info["insect_collision"].any()
    expect = torch.tensor([1.0, 0, 0, 0, 0, 0, 0] * 2)
    assert torch.equal(obs["state"][:, -14:], expect.expand(4, 14))


def _place(env, positions):
    """Put the insects at positions (N, 3) (level, at rest) and list them there."""
    from taichi_insect.rl.env import insect_world

    s = env.sim.state
    s[:, 0:3] = torch.as_tensor(positions, dtype=s.dtype)
    s[:, 3:7] = torch.tensor([1.0, 0, 0, 0], dtype=s.dtype)
    s[:, 7:13] = 0.0
    insect_world.rebuild(env)


def test_insect_collisions_end_episodes_in_their_world_only(shared):
    env = shared
    env.reset(seed=1)
    x = 0.004  # hoverfly body about 12 mm long: 4 mm apart along x overlaps
    pos = np.array([[0, 0, 1], [x, 0, 1], [0.5, 0, 1], [0.5, 0.3, 1],
                    [0.5, 0.001, 1], [-0.5, 0, 1], [1.0, 0.5, 1], [1.0 + x, 0.5, 1]])
    _place(env, pos)  # 0-1 touch (world 0); 2 and 4 touch but live in worlds 1 and 2; 6-7 touch
    env.insect_present[7] = False  # ... but 7 has left its world
    before = env.counts["insect_collisions"]
    _, _, term, _, info = env.step(env.trim_action)
    hit = info["insect_collision"].cpu()
    assert hit.tolist() == [True, True] + [False] * 6
    assert term.cpu()[:2].all() and not term.cpu()[2:].any()
    assert info["collision"].cpu()[:2].all(), "an insect collision is a collision of the episode"
    assert info["counts"]["insect_collisions"] - before == 2 and info["counts"]["collisions"] == 0
    env.insect_present.fill_(True)


def _neighbours_ref(state, groups, present, v_max):
    p, q, v = state[:, :3], state[:, 3:7], state[:, 7:10]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    rot = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                    np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                    np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)
    n = len(p)
    out = np.zeros((n, K, 7))
    out[..., 0] = 1.0
    for i in range(n):
        d = np.linalg.norm(p - p[i], axis=1)
        cand = sorted((d[j], j) for j in range(n) if j != i and groups[j] == groups[i] and present[j]
                      and d[j] < R)
        for s, (_, j) in enumerate(cand[:K]):
            out[i, s, :3] = rot[i].T @ (p[j] - p[i]) / R
            out[i, s, 3:6] = rot[i].T @ (v[j] - v[i]) / v_max[i]
            out[i, s, 6] = 1.0
    return out.reshape(n, 7 * K)


def test_the_neighbours_observation_equals_brute_force(shared):
    env = shared
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    _place(env, rng.uniform([-0.2, -0.2, 0.8], [0.2, 0.2, 1.2], (8, 3)))
    env.sim.state[:, 7:10] = torch.as_tensor(rng.normal(0, 0.3, (8, 3)), dtype=env.sim.state.dtype)
    for _ in range(3):
        obs, *_ = env.step(env.trim_action)
    state = env.sim.state.double().cpu().numpy()
    groups = np.arange(8) // 2
    expect = _neighbours_ref(state, groups, np.ones(8, bool), env.stats["v_max"].cpu().numpy())
    got = obs["state"][:, -7 * K:].double().cpu().numpy()
    np.testing.assert_allclose(got, expect, atol=2e-5)
    assert (got.reshape(8, K, 7)[:, 0, 6] == 1).sum() >= 4, "most insects should see their partner"
    assert (got.reshape(8, K, 7)[:, 1:, 6] == 0).all(), "a world of two: one neighbour at most"


def test_presence_survives_a_snapshot_and_eval_reports_insect_collisions(shared):
    from taichi_insect.rl.eval.runner import run_first_episodes

    env = shared
    env.reset(seed=3)
    env.insect_present[5] = False
    snap = env.get_state()
    env.insect_present.fill_(True)
    env.set_state(snap)
    assert env.insect_present.tolist() == [True] * 5 + [False] + [True] * 2
    env.insect_present.fill_(True)
    env.reset(seed=3, options={"randomize_clocks": False})
    _place(env, [[0, 0, 1], [0.004, 0, 1], [0.5, 0, 1], [0.5, 0.3, 1],
                 [-0.5, 0, 1], [-0.5, 0.3, 1], [1, 0.5, 1], [1, 0.8, 1]])

    class Trim:
        def act(self, obs, stochastic=False, generator=None):
            return env.trim_action.clone()

    run = run_first_episodes(env, Trim(), steps=2, stop_when_done=False)
    ended = run.ended
    assert ended[:2].all()
    assert run.records["insect_collision"][:2].all() and run.records["collision"][:2].all()
    assert not run.records["insect_collision"][2:][ended[2:]].any()


def test_the_swarm_bench_runs_at_a_quick_size(f32):
    from taichi_insect.apps.bench_env import swarm_only

    res = swarm_only(n=64)
    parts = ("grid_rebuild_s", "contacts_s", "neighbours_s", "physics_s", "env_step_s")
    assert all(res[k] > 0 for k in parts) and res["n"] == 64 and res["worlds"] == 1
    total = res["grid_rebuild_s"] + res["contacts_s"] + res["neighbours_s"]
    assert res["insect_s_per_step"] == pytest.approx(total)
    assert res["insect_over_physics"] == pytest.approx(total / res["physics_s"])
    assert res["grid"]["entries"] >= 64
