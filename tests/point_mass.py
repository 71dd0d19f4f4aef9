"""`PointMassAltitudeEnv`: a trivial built-in task (1-D altitude hold of a point mass).

A test double of the `FlightVectorEnv` contract (env_base.py: dict observation with "state",
same-step autoreset with info["final_obs"] / info["_final_obs"], raw reward terms (N, 2) in
info["reward_terms"], `weights`), registered as "altitude" (`taichi_insect.rl.register`), for
the learning smoke test and the fast trainer tests. No Taichi. Units: m, s.
- state (N, 2) float32: altitude error to the target (target - z, m) and vertical speed (m/s).
- action (N, 1) in [-1, 1]: net vertical acceleration a * G_M_S2 (0 holds altitude).
- episode: MAX_STEPS steps of DT s; target uniform in +-TARGET_RANGE_M of the start, start
  speed uniform in +-0.5 m/s; terminated when |target - z| > CRASH_M.
- raw terms: goal r_g = exp(-d^2 / (2 DELTA_M^2)), kinematic r_k = a^2; weights (1, 0.05).
- success (a hold task): |d| within one body length (BODY_LENGTH_M) over the second half.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from taichi_insect.rl import register
from taichi_insect.rl.env import hashing
from taichi_insect.rl.env.env_base import FlightVectorEnv
from taichi_insect.rl.env.rewards import weighted_reward
from taichi_insect.rl.env.tasks import HoldTask

DT, MAX_STEPS, G_M_S2 = 0.05, 60, 9.81
TARGET_RANGE_M, CRASH_M, DELTA_M, BODY_LENGTH_M = 0.5, 1.5, 0.1, 0.1
SNAPSHOT = ("z", "vz", "target", "steps", "episode", "seeds")


class Altitude(HoldTask):
    name = "altitude"


class PointMassAltitudeEnv(FlightVectorEnv):
    """See the module docstring. Tensors on the CPU."""

    task = Altitude()
    reward_names = ("goal", "kinematic")
    reward_signs = torch.tensor([1.0, -1.0])

    def __init__(self, num_envs: int = 16, seed: int = 0, **_ignored):
        n = self.num_envs = int(num_envs)
        self.device = torch.device("cpu")
        self.single_observation_space = gym.spaces.Dict(
            {"state": gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)})
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.weights = torch.tensor([1.0, 0.05])
        self.max_steps = torch.full((n,), MAX_STEPS, dtype=torch.int64)
        self.period = torch.full((n,), DT, dtype=torch.float64)
        self.body_length = torch.full((n,), BODY_LENGTH_M, dtype=torch.float64)
        self.z, self.vz, self.target = (torch.zeros(n, dtype=torch.float64) for _ in range(3))
        self.steps = torch.zeros(n, dtype=torch.int64)
        self.episode = torch.zeros(n, dtype=torch.int64)
        self.seeds = torch.arange(n, dtype=torch.int64) + int(seed)
        self.obs = {"state": torch.zeros(n, 2)}
        self.final_obs = {"state": torch.zeros(n, 2)}

    def _reset_envs(self, mask):
        idx = torch.nonzero(mask).flatten()
        if len(idx) == 0:
            return
        u = hashing.uniform(self.seeds[idx], self.episode[idx], 2, stream=7)
        self.z[idx] = 0.0
        self.target[idx] = (2 * u[:, 0] - 1) * TARGET_RANGE_M
        self.vz[idx] = (2 * u[:, 1] - 1) * 0.5
        self.steps[idx] = 0
        self.episode[idx] += 1

    def _observe(self):
        self.obs["state"].copy_(torch.stack([self.target - self.z, self.vz], -1))

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.seeds = torch.arange(self.num_envs, dtype=torch.int64) + int(seed)
            self.episode.zero_()
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool))
        self._observe()
        return self.obs, {}

    def step(self, actions):
        a = torch.as_tensor(actions).double().reshape(self.num_envs).nan_to_num(0.0).clamp(-1, 1)
        self.vz += a * G_M_S2 * DT
        self.z += self.vz * DT
        self.steps += 1
        d = self.target - self.z
        terms = torch.zeros(self.num_envs, 2)
        terms[:, 0] = torch.exp(-d * d / (2 * DELTA_M ** 2)).float()
        terms[:, 1] = (a * a).float()
        rewards = weighted_reward(terms, self.weights, self.reward_signs)
        terminated = d.abs() > CRASH_M
        truncated = (self.steps >= self.max_steps) & ~terminated
        self._observe()
        info = {"reward_terms": terms, "distance_m": d.abs().float(),
                "collision": torch.zeros(self.num_envs, dtype=torch.bool)}
        done = terminated | truncated
        if bool(done.any()):
            self.final_obs["state"].copy_(self.obs["state"])
            info["final_obs"], info["_final_obs"] = self.final_obs, done.clone()
            self._reset_envs(done)
            self._observe()
        return self.obs, rewards, terminated, truncated, info

    def body_length_m(self):
        return self.body_length

    def control_period_s(self):
        return self.period

    def species_names(self):
        return ["point_mass"] * self.num_envs

    def body_positions_m(self):
        return torch.stack([torch.zeros_like(self.z), torch.zeros_like(self.z), self.z], -1)

    def get_state(self) -> dict:
        return {k: getattr(self, k).clone() for k in SNAPSHOT}

    def set_state(self, state: dict):
        for k in SNAPSHOT:
            getattr(self, k).copy_(state[k])
        self._observe()


register("altitude", PointMassAltitudeEnv)
