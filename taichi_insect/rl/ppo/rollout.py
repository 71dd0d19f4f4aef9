"""The one loop that flies a policy in a `FlightVectorEnv`, for training and for evaluation.

`unroll(env, act, steps, tracker, after_step)` steps the env from its current observation: for
each control step t, action = act(t, obs), env.step(action), the episode tracker's records of the
episodes that ended (env/success.py), then after_step(t, Step), which returns True to stop early.
`collect(...)` is the trainer's use of it: time-major (num_steps, num_envs, ...) buffers of the
normalised observations, actions, log-probabilities, values and rewards (CleanRL's rollout
buffers); `run_first_episodes` in eval/runner.py is evaluation's, which scores each
sub-environment's first episode.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import torch

from taichi_insect.rl.env.success import EpisodeTracker


class Step(NamedTuple):
    """One env step's outcome: what env.step returned and the tracker's record of it."""

    obs: dict
    """The next observation (after the same-step autoreset for the envs whose episode ended)."""
    reward: torch.Tensor
    """(N,) the weighted reward."""
    terminated: torch.Tensor
    """(N,) bool."""
    truncated: torch.Tensor
    """(N,) bool (the time limit)."""
    info: dict
    """env.step's info ("reward_terms" (N, R), "final_obs", ...)."""
    ended: dict | None
    """The tracker's record of the episodes that ended at this step ("index" and per-episode
    values), None when none did."""


def episode_tracker(env) -> EpisodeTracker:
    """A fresh tracker of the env's episodes (success rule, body length, limits, terms)."""
    return EpisodeTracker(env.num_envs, env.task, env.body_length_m(), env.max_steps, env.control_period_s(),
                          len(env.reward_names))


def unroll(env, act: Callable, steps: int, tracker: EpisodeTracker,
           after_step: Callable | None = None) -> dict:
    """Fly `steps` control steps from env.obs (see the module docstring); returns the last
    observation."""
    obs = env.obs
    for t in range(int(steps)):
        action = act(t, obs)
        obs, reward, term, trunc, info = env.step(action)
        ended = tracker.step(reward, info["reward_terms"], info["distance_m"], info["collision"], term, trunc,
                             info.get("arrived"), reached=info.get("reached"), push=info.get("push"),
                             active=info.get("active"))
        if after_step is not None and after_step(t, Step(obs, reward, term, trunc, info, ended)):
            break
    return obs


def collect(env, policy, num_steps: int, tracker: EpisodeTracker, update_norm: Callable) -> dict:
    """The training rollout: `num_steps` steps of the policy's sampled actions from the env's
    current state. update_norm(norm, states) updates the observation normaliser with each step's
    raw states before they are normalised (distributed.update_norm: every rank's).

    Returns time-major buffers: "obs" {k: (T, N, ...)} normalised, "actions" (T, N, A),
    "logprobs", "values", "rewards" (T, N), "final_values" (T, N) V(final_obs) where an episode
    ended (0 elsewhere), "terms" (T, N, R) raw reward terms, "terminated", "truncated" (T, N) bool,
    "active" (T, N) bool (the transition counts; False for an insect waiting out of the scene for
    its world's reset, worlds.py), "last_value" (N,) V of the last observation, "episodes" the
    tracker's records."""
    model, T, n, dev = policy.model, num_steps, env.num_envs, env.device
    space = env.single_observation_space
    buf = {k: torch.zeros((T, n) + space[k].shape, device=dev) for k in space.spaces}
    actions = torch.zeros((T, n) + env.single_action_space.shape, device=dev)
    logprobs, values, final_values, rewards = (torch.zeros(T, n, device=dev) for _ in range(4))
    terms = torch.zeros(T, n, len(env.reward_names), device=dev)
    terminated, truncated = (torch.zeros(T, n, dtype=torch.bool, device=dev) for _ in range(2))
    active = torch.ones(T, n, dtype=torch.bool, device=dev)
    episodes = []

    def act(t, obs):
        in_scene = getattr(env, "active", None)  # worlds.py: an insect waiting for its world's reset
        if in_scene is not None:
            active[t] = in_scene
        if in_scene is None or bool(in_scene.all()):
            update_norm(policy.norm, obs["state"])
        elif bool(in_scene.any()):
            update_norm(policy.norm, obs["state"][in_scene])
        o = policy.normalise(obs)
        for k in buf:
            buf[k][t] = o[k]
        action, logp, _, value = model.get_action_and_value(o)
        actions[t], logprobs[t], values[t] = action, logp, value
        return action

    def after_step(t, s: Step):
        rewards[t], terms[t] = s.reward, s.info["reward_terms"]
        terminated[t], truncated[t] = s.terminated, s.truncated
        if "final_obs" in s.info:
            mask = s.info["_final_obs"].to(dev)
            fo = policy.normalise({k: v[mask] for k, v in s.info["final_obs"].items()})
            final_values[t, mask] = model.get_value(fo)
        if s.ended is not None:
            episodes.append(s.ended)

    with torch.no_grad():
        obs = unroll(env, act, T, tracker, after_step)
        last_value = model.get_value(policy.normalise(obs))
    return dict(obs=buf, actions=actions, logprobs=logprobs, values=values, final_values=final_values,
                rewards=rewards, terms=terms, terminated=terminated, truncated=truncated, active=active,
                last_value=last_value, episodes=episodes)
