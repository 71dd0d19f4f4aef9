"""A single-insect `gymnasium.Env` over `InsectVectorEnv` (num_envs = 1), registered as
`TaichiInsect/<Task>-v0` so that any gymnasium tool can use it.

Observations are NumPy float32 (a dict with "state" and, with vision, "depth"); the
episode ends without autoreset: call `reset()`. Use the vector env for speed.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from taichi_insect.rl.env.config import TASKS, EnvConfig


class InsectEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, task="goal", species="hoverfly", **overrides):
        from taichi_insect.rl.env.vector_env import InsectVectorEnv

        cfg = EnvConfig(task=task, species=(species,), num_envs=1).replace(**overrides)
        self.vec = InsectVectorEnv(cfg)
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space

    def _numpy(self, obs):
        return {k: v[0].detach().cpu().numpy().astype(np.float32).copy() for k, v in obs.items()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and not hasattr(self, "_seeded"):
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._seeded = True
        obs, _ = self.vec.reset(seed=seed, options={"randomize_clocks": False})
        return self._numpy(obs), {}

    def step(self, action):
        obs, rew, term, trunc, info = self.vec.step(np.asarray(action, np.float64).reshape(1, -1))
        done = bool(term[0] or trunc[0])
        out = self._numpy(info["final_obs"] if done else obs)
        extra = {"reward_terms": info["reward_terms"][0].cpu().numpy().copy(),
                 "distance_m": float(info["distance_m"][0])}
        return out, float(rew[0]), bool(term[0]), bool(trunc[0]), extra


def register_all():
    """Register TaichiInsect/<Task>-v0 for every single-insect task (idempotent; `swarm`'s
    insects share a world: its multi-agent env is pettingzoo_env.SwarmParallelEnv)."""
    from taichi_insect.rl.env.tasks import get as get_task

    single = [name for name in TASKS if not get_task(name).needs_worlds]
    for name in single:
        env_id = f"TaichiInsect/{name.capitalize()}-v0"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="taichi_insect.rl.env.single_env:InsectEnv",
                         kwargs={"task": name})


register_all()
