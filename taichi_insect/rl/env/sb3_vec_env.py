"""`SB3VecEnv`: an `InsectVectorEnv` as a Stable-Baselines3 `VecEnv` (docs/sb3.md).

The native env already steps all N insects in one batch; this adapter only converts at the
boundary, with no Python loop over the insects in the common path:
- actions: the numpy (N, A) array SB3 sends (float32 after its clip to the Box) goes to the
  env's device as a torch tensor; the env's own contract checks it (`check_actions`).
- observations: a Box (S,) observation space and a plain (N, S) float32 array when the env
  has only "state" (`MlpPolicy`); otherwise a Dict space and a dict of arrays, "depth" as
  (N, 1, H, W) float32 in [0, 1] (`MultiInputPolicy`). The arrays are copies: the env
  overwrites its observation buffers in place every step.
- rewards: the env's own reward, float32 (N,); dones = terminated | truncated.
- infos: a list of N dicts, empty except for the insects whose episode ended in this step
  (np.nonzero of dones): "terminal_observation" (the last observation of the episode, from the
  env's same-step autoreset, info["final_obs"]) and "TimeLimit.truncated" (SB3's flag to
  bootstrap from it: the time limit cut the episode, not a crash). With the env option
  `observe_time` the time limit is part of the task, as in our trainer, and the flag is False
  (`bootstrap_time_limit` overrides). `last_info` holds the env's own info of the last step
  (batched tensors: reward terms, counts, distances), overwritten by the next step.
Episode statistics (ep_rew_mean, ep_len_mean): wrap in SB3's `VecMonitor`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv


def _to_numpy(t: torch.Tensor) -> np.ndarray:
    """A numpy copy of a tensor (one copy, on any device)."""
    return t.detach().to("cpu", copy=True).numpy()


class SB3VecEnv(VecEnv):
    """An `InsectVectorEnv` (or an env with its contract: dict observation with "state", torch
    tensors, same-step autoreset with info["final_obs"] / info["_final_obs"]) as an SB3 VecEnv.

    `bootstrap_time_limit`: whether a time-limit end sets "TimeLimit.truncated" (default: unless
    the env observes the time left, `observe_time`).

    The N sub-environments are one batched object, so the per-index VecEnv methods act on it
    as a whole: `get_attr` returns the batched env's attribute once per requested index (the
    same object), `set_attr` and `env_method` act once on the batched env and accept only
    indices that name every sub-environment (a subset raises ValueError), `env_is_wrapped`
    tells whether the batched env is, or is wrapped in, that class. No rendering (`render`,
    `get_images` raise NotImplementedError).
    """

    def __init__(self, env, *, bootstrap_time_limit: bool | None = None):
        single = env.single_observation_space
        if not isinstance(single, gym.spaces.Dict) or "state" not in single.spaces:
            raise TypeError("SB3VecEnv wraps an env whose single_observation_space is a Dict with a "
                            f"'state' entry (InsectVectorEnv); got {single!r}")
        if getattr(env, "worlds", None) is not None:
            raise ValueError("SB3VecEnv: the env's insects share worlds (simulation.insects_per_world): "
                             "SB3's VecEnv cannot skip the steps of an insect waiting for its world's "
                             "reset; train with `taichi-insect train` or use pettingzoo_env.SwarmParallelEnv")
        self.env = env
        self.device = env.device
        self.keys = tuple(single.spaces)
        self.dict_obs = self.keys != ("state",)
        obs_space = single if self.dict_obs else single["state"]
        if bootstrap_time_limit is None:
            bootstrap_time_limit = not bool(getattr(env, "observes_time", False))
        self.bootstrap_time_limit = bool(bootstrap_time_limit)
        self.actions: torch.Tensor | None = None
        self.last_info: dict = {}
        super().__init__(env.num_envs, obs_space, env.single_action_space)

    # ------------------------------------------------------------------ conversion
    def _obs(self, obs: dict):
        if self.dict_obs:
            return {k: _to_numpy(obs[k]) for k in self.keys}
        return _to_numpy(obs["state"])

    # ------------------------------------------------------------------ VecEnv API
    def reset(self):
        """Reset every insect. Seeds from `seed(s)` (SB3: s + i for env i) map to the env's
        reset(seed=s), whose env i also gets s + i; per-env seeds that are not consecutive, or
        set for some envs only, raise ValueError. Options from `set_options` go to the env's
        reset(options=...) ("reset_mask", "randomize_clocks") and must be the same for all envs.
        No seed: the env goes on from its own seeds and episode counters."""
        seed = None
        if any(s is not None for s in self._seeds):
            s0 = self._seeds[0]
            if s0 is None or list(self._seeds) != [int(s0) + i for i in range(self.num_envs)]:
                raise ValueError("SB3VecEnv seeds must be consecutive, seed + i for env i (as VecEnv.seed "
                                 f"sets them); got {self._seeds[:4]}{'...' if self.num_envs > 4 else ''}")
            seed = int(s0)
        options = None
        if any(self._options):
            if any(o != self._options[0] for o in self._options):
                raise ValueError("SB3VecEnv options apply to the whole batch: set the same options for "
                                 "every env (set_options(dict))")
            options = dict(self._options[0])
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self.actions = None
        return self._obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = torch.as_tensor(np.asarray(actions), device=self.device)

    def step_wait(self):
        if self.actions is None:
            raise RuntimeError("step_wait() without step_async(actions) (reset() cancels a pending step)")
        actions, self.actions = self.actions, None
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        self.last_info = info
        term = _to_numpy(terminated)
        trunc = _to_numpy(truncated)
        dones = term | trunc
        rew = _to_numpy(rewards).astype(np.float32, copy=False)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = np.nonzero(dones)[0]
        if len(ended):
            mask = info["_final_obs"]
            final = {k: _to_numpy(v[mask]) for k, v in info["final_obs"].items()}
            if len(final["state"]) != len(ended):
                raise RuntimeError("the env's info['_final_obs'] does not match terminated | truncated")
            cut = trunc & ~term if self.bootstrap_time_limit else np.zeros_like(trunc)
            for j, i in enumerate(ended.tolist()):
                last = {k: final[k][j] for k in self.keys} if self.dict_obs else final["state"][j]
                infos[i] = {"terminal_observation": last, "TimeLimit.truncated": bool(cut[i])}
        return self._obs(obs), rew, dones, infos

    def close(self) -> None:
        self.env.close()

    # ------------------------------------------------------------------ attributes
    def _indices(self, indices) -> list[int]:
        idx = list(self._get_indices(indices))
        bad = [i for i in idx if not 0 <= int(i) < self.num_envs]
        if bad:
            raise IndexError(f"env indices must lie in [0, {self.num_envs}); got {bad[0]}")
        return idx

    def _whole_batch(self, indices, what: str):
        idx = self._indices(indices)
        if set(int(i) for i in idx) != set(range(self.num_envs)):
            raise ValueError(f"SB3VecEnv.{what} acts on the batched env as a whole: pass indices=None "
                             f"(or every index of the {self.num_envs} envs); got {idx[:4]}")
        return idx

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The batched env's attribute, once per index (the same object for each); AttributeError
        when it has none."""
        value = getattr(self.env, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set the batched env's attribute (indices must name every env)."""
        self._whole_batch(indices, "set_attr")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call the batched env's method once (indices must name every env); its result is
        returned once per env."""
        idx = self._whole_batch(indices, "env_method")
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """Whether the batched env is an instance of wrapper_class or wrapped in one (through
        gymnasium vector wrappers' `.env`); the same answer for every index."""
        e, found = self.env, False
        while e is not None and not found:
            found = isinstance(e, wrapper_class)
            e = getattr(e, "env", None)
        return [found for _ in self._indices(indices)]

    def get_images(self):
        raise NotImplementedError("SB3VecEnv does not render: InsectVectorEnv has no render mode (use "
                                  "`taichi-insect render` for frames and videos of a flight)")

    def render(self, mode: str | None = None):
        self.get_images()
