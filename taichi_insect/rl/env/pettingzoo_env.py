"""`SwarmParallelEnv`: one world of K insects as a PettingZoo `ParallelEnv` (multi-agent users).

    env = SwarmParallelEnv(species="hoverfly", agents=8)        # the `swarm` task, pillars
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: policy(obs[a]) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

It wraps an `InsectVectorEnv` of K insects that share one world (`simulation.insects_per_world
= 0`, worlds.py): agent i is sub-environment i, named "<species>_<i>". Every agent has the
vector env's single observation space (a Dict: "state" (S,) float32, and "depth" (1, H, W)
float32 in [0, 1] with vision) and action space (Box in [-1, 1]). The world flies one episode:
an agent that arrives, collides, leaves the scene or reaches the time limit is terminated or
truncated at that step (its last observation returned) and leaves `agents`, as PettingZoo's
parallel API expects; when `agents` is empty, call `reset`. An agent that has left takes no
action (the vector env flies it parked, out of the scene). infos[agent]: "arrived",
"collision" (bool), "distance_m" (float, to its target) and "reward_terms" (K,) float.

The vector env itself is the fast path (one batch of W worlds x K insects; the native trainer
drops the waiting insects' steps): this adapter is for PettingZoo tools, one world at a time.
"""

from __future__ import annotations

import numpy as np
import torch
from pettingzoo import ParallelEnv

from taichi_insect.rl.env.config import EnvConfig


class SwarmParallelEnv(ParallelEnv):
    """See the module docstring. task: a task whose insects share a world (default `swarm`);
    agents: K; overrides: EnvConfig fields (a `simulation` table merges into the section)."""

    metadata = {"name": "taichi_insect_swarm_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, task: str = "swarm", species: str = "hoverfly", agents: int = 8, **overrides):
        from taichi_insect.rl.env.vector_env import InsectVectorEnv

        sim = {**dict(overrides.pop("simulation", {}) or {}), "insects_per_world": 0}
        cfg = EnvConfig(task=task, species=(species,), num_envs=int(agents))
        cfg = cfg.replace(simulation=sim, **overrides)
        self.vec = InsectVectorEnv(cfg)
        self.possible_agents = [f"{species}_{i}" for i in range(cfg.num_envs)]
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents = []
        self.render_mode = None
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return self.vec.single_observation_space

    def action_space(self, agent):
        return self.vec.single_action_space

    def _obs_of(self, obs: dict, i: int) -> dict:
        return {k: v[i].detach().cpu().numpy().astype(np.float32).copy() for k, v in obs.items()}

    def reset(self, seed=None, options=None):
        if seed is None:
            seed = int(self._rng.integers(0, 2**31 - 1))
        obs, _ = self.vec.reset(seed=int(seed), options={"randomize_clocks": False})
        self.agents = list(self.possible_agents)
        return ({a: self._obs_of(obs, i) for i, a in enumerate(self.agents)},
                {a: {} for a in self.agents})

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("SwarmParallelEnv.step: every agent has left; call reset()")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise ValueError(f"SwarmParallelEnv.step: actions for agents not in the scene: {unknown[:4]}")
        a = self.vec.trim_action.clone() if self.vec.trim_action is not None else torch.zeros(
            self.vec.num_envs, self.vec.n_actions, device=self.vec.device)
        a = a.double()
        for agent, act in actions.items():
            a[self.agent_name_mapping[agent]] = torch.as_tensor(np.asarray(act, np.float64), device=a.device)
        obs, rew, term, trunc, info = self.vec.step(a)
        ended = term | trunc
        live = [(agent, self.agent_name_mapping[agent]) for agent in self.agents]
        out = {agent: self._obs_of(info["final_obs"] if bool(ended[i]) else obs, i) for agent, i in live}
        arrived = info.get("arrived", torch.zeros_like(term))
        infos = {agent: {"arrived": bool(arrived[i]), "collision": bool(info["collision"][i]),
                         "distance_m": float(info["distance_m"][i]),
                         "reward_terms": info["reward_terms"][i].detach().cpu().numpy().copy()}
                 for agent, i in live}
        rewards = {agent: float(rew[i]) for agent, i in live}
        terminations = {agent: bool(term[i]) for agent, i in live}
        truncations = {agent: bool(trunc[i]) for agent, i in live}
        self.agents = [agent for agent, i in live if not bool(ended[i])]
        return out, rewards, terminations, truncations, infos

    def render(self):
        return None

    def close(self):
        pass
