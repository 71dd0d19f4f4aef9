"""Benchmark of the environment (`taichi-insect bench env`): env steps per second.

Native `InsectVectorEnv` for N = 1, 64, 1024, 4096 with and without the depth camera,
and gymnasium's `SyncVectorEnv` over 64 single-insect envs, in the same run. One env
step of N insects counts N environment steps.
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


def run(sizes=SIZES, sync_envs=64, min_seconds=1.0, task="goal", image_size=32, progress=False) -> dict:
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
            "native_over_sync_at_max": native[max(native)] / sync_rate}
