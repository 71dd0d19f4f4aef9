"""The muscle-response delay: a policy's actions act a few control steps late.

A fly's sensorimotor latency is about 5 ms (Beatus, Guckenheimer & Cohen 2015, J R Soc Interface
12:20150075); `ActionConfig.delay_ms` = (lo, hi) draws each episode's delay uniformly in it (the
reset event `delay`, counter-based, its own stream), applied in whole control intervals: the
commands latched at a step are the actions of round(delay / control period) steps before (at a
one-wingbeat interval of a fly, 0 or 1 step for 0 to 5 ms; the wingbeat's latch adds its own wait
of up to one wingbeat, as a real wing's does). The steps before an episode's first actions repeat
the trim action (the wings' trim, env.wing_trim_action: in a residual env the delay acts on the
commanded actions, the base controller's and the policy's together, as a fly's latency delays its
whole response). (0, 0): no delay, and no buffer.

Per-insect tensors: delay_steps (N,) int64; action_queue (N, D + 1, A) float64, the last D + 1
actions, newest first (D the largest delay in steps over the env's species).
"""

from __future__ import annotations

import math

import torch

from taichi_insect.rl.env import hashing

DELAY_STREAM = 4
BUFFERS = ("delay_steps", "action_queue")


def allocate(env):
    lo, hi = env.config.action.delay_ms
    period = float(env.period.min())
    env.max_delay_steps = int(math.floor(hi * 1e-3 / period + 0.5)) if hi > 0 else 0
    env.delay_steps = torch.zeros(env.num_envs, dtype=torch.int64, device=env.device)
    env.action_queue = env.wing_trim_action.double()[:, None].repeat(1, env.max_delay_steps + 1, 1)


def draw(env, d):
    """The reset event: each reset insect's delay of this episode, its queue refilled with the trim."""
    if env.max_delay_steps == 0:
        return
    lo, hi = env.config.action.delay_ms
    u = hashing.uniform(env.seeds[d.idx], env.episode[d.idx], 1, stream=DELAY_STREAM)[:, 0].to(env.device)
    delay_s = (lo + (hi - lo) * u) * 1e-3
    steps = torch.floor(delay_s / env.period.double()[d.idx] + 0.5).long()
    env.delay_steps[d.idx] = steps.clamp(0, env.max_delay_steps)
    env.action_queue[d.idx] = env.wing_trim_action.double()[d.idx][:, None]


def delayed(env, actions: torch.Tensor) -> torch.Tensor:
    """The actions (N, A) that act now: this step's, queued, read delay_steps back."""
    if env.max_delay_steps == 0:
        return actions
    env.action_queue = torch.cat([actions.double()[:, None], env.action_queue[:, :-1]], 1)
    rows = torch.arange(env.num_envs, device=env.device)
    return env.action_queue[rows, env.delay_steps]
