"""Benchmark of the environment (`taichi-insect bench env`): env steps per second.

Native `InsectVectorEnv` for N = 1, 64, 1024, 4096 with and without the depth camera,
and gymnasium's `SyncVectorEnv` over 64 single-insect envs, in the same run. One env
step of N insects counts N environment steps.
`swarm` (in the same run): 4,096 insects in one world of the pillars scene, spawned over its spawn
box (simulation.insects_per_world = 0), the insects' grid rebuild, their contact check and the
neighbours query (rl/env/insect_world.py) timed against the physics of a control step
(Simulator.advance) and the whole env step; the issue's target is <= 5 % of a step.
"""

from __future__ import annotations

import time

import torch

from taichi_insect import backend
from taichi_insect.progress import track

SIZES = (1, 64, 1024, 4096)
GPU_SIZES = (1, 64, 1024, 4096, 16384, 65536)
"""`bench env --sizes gpu`: up to 65,536 insects, for a CUDA machine."""


def _rate(env, n, min_seconds, max_steps=200):
    env.reset(seed=0)
    act = torch.zeros(n, env.n_actions, device=env.device)  # on the env's device (CUDA: no host copy)
    env.step(act)  # warm (compile)
    steps, t0 = 0, time.perf_counter()
    while steps < max_steps:
        env.step(act)
        steps += 1
        if time.perf_counter() - t0 >= min_seconds:
            break
    return n * steps / (time.perf_counter() - t0)


def _seconds(fn, reps: int, sync) -> float:
    """The least of `reps` timings of fn() (s), each finished on the device."""
    best = float("inf")
    for _ in range(reps):
        sync()
        t0 = time.perf_counter()
        fn()
        sync()
        best = min(best, time.perf_counter() - t0)
    return best


def swarm(n=4096, scene="pillars", task="goal", reps=5) -> dict:
    """The insect-insect work of one env step at n insects in one world against its physics, each
    part the least of `reps` timings, alternated in one run (s)."""
    from taichi_insect.rl import make
    from taichi_insect.rl.env import insect_world
    from taichi_insect.rl.env.observations import DEFAULT_STATE

    env = make(task, num_envs=n, scene=scene, simulation={"insects_per_world": 0},
               observation={"state": [*DEFAULT_STATE, "neighbours"]})
    env.reset(seed=0)
    env.step(env.trim_action)  # warm (compile)
    sync = torch.cuda.synchronize if env.device == "cuda" else (lambda: None)
    grid, present = env.insect_grid, env.insect_present
    parts = {"grid_rebuild_s": lambda: insect_world.rebuild(env),
             "contacts_s": lambda: env.insect_contacts.check(env.sim.state, grid, present),
             "neighbours_s": lambda: env.insect_neighbours.query(env.sim.state, grid, present),
             "physics_s": env.sim.advance, "env_step_s": lambda: env.step(env.trim_action)}
    best = dict.fromkeys(parts, float("inf"))
    for _ in range(reps):  # alternated, so that the machine's drift falls on every part
        for k, fn in parts.items():
            best[k] = min(best[k], _seconds(fn, 1, sync))
    insect = best["grid_rebuild_s"] + best["contacts_s"] + best["neighbours_s"]
    contacts = env.insect_contacts.check(env.sim.state, grid, present).contact
    obs = env.config.observation
    return {"n": n, "scene": scene, "worlds": 1, "neighbours": obs.neighbours,
            "neighbour_range_m": obs.neighbour_range_m, "contact_margin_m": env.insect_contacts.margin,
            **best, "insect_s_per_step": insect, "insect_over_physics": insect / best["physics_s"],
            "insect_over_env_step": insect / best["env_step_s"], "insects_in_contact": int(contacts.sum()),
            "grid": env.insect_grid.stats()}


def swarm_only(n=4096) -> dict:
    """`bench env --swarm`: the swarm part alone, with the backend it ran on."""
    cfg = backend.ensure(precision="f32")
    return {"benchmark": "env_swarm", "arch": cfg.arch, "threads": cfg.threads, "species": "hoverfly",
            **swarm(n)}


def run(sizes=SIZES, sync_envs=64, min_seconds=1.0, task="goal", image_size=32, progress=False,
        swarm_n=4096) -> dict:
    import gymnasium as gym
    import numpy as np

    from taichi_insect.rl import make
    from taichi_insect.rl.env.single_env import InsectEnv

    cfg = backend.ensure(precision="f32")
    rows = []
    for n in track(sizes, "bench env", enabled=progress, unit="size"):
        row = {"n": n}
        row["env_steps_per_s"] = _rate(make(task, num_envs=n), n, min_seconds)
        row["env_steps_per_s_camera"] = _rate(make(task, num_envs=n, vision=True, image_size=image_size),
                                              n, min_seconds)
        rows.append(row)
    sync = gym.vector.SyncVectorEnv([lambda: InsectEnv(task) for _ in range(sync_envs)])
    sync.reset(seed=0)
    act = np.zeros((sync_envs, 4), np.float32)
    sync.step(act)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_seconds:
        sync.step(act)
        steps += 1
    sync_rate = sync_envs * steps / (time.perf_counter() - t0)
    native = {r["n"]: r["env_steps_per_s"] for r in rows}
    return {"benchmark": "env", "task": task, "arch": cfg.arch, "threads": cfg.threads,
            "species": "hoverfly", "image_size": image_size, "rows": rows,
            "sync_vector_env": {"envs": sync_envs, "env_steps_per_s": sync_rate},
            "native_over_sync_at_64": native.get(64, float("nan")) / sync_rate,
            "native_over_sync_at_max": native[max(native)] / sync_rate, "swarm": swarm(swarm_n)}
