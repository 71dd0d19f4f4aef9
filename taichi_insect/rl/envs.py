"""What the trainer needs from an environment, for `InsectVectorEnv` and the point-mass stand-in.

`make_env(task, **overrides)`: the vector env ("altitude" = `PointMassAltitudeEnv`, any
other name a task of `taichi_insect.rl.make`); `task_of`, `body_length` (N,) m,
`control_period` (N,) s; `get_state` / `set_state`: a snapshot of everything that
determines the env's future (simulator state, targets, counters, seeds), for exact resume.
"""

from __future__ import annotations

import torch

TOY_TASK = "altitude"
_SIM_TENSORS = ("state", "wingbeat", "diag", "time", "free", "external")
_ENV_TENSORS = ("targets", "steps", "episode", "seeds", "prev_vel", "prev_omega", "accel", "omega_dot",
                "weights")


def make_env(task: str, **overrides):
    if task == TOY_TASK:
        from taichi_insect.rl.point_mass import PointMassAltitudeEnv

        return PointMassAltitudeEnv(**overrides)
    from taichi_insect import backend
    from taichi_insect.rl import make

    backend.ensure(precision="f32")
    return make(task, **overrides)


def is_toy(env) -> bool:
    return not hasattr(env, "sim")


def task_of(env) -> str:
    return env.task if is_toy(env) else env.config.task


def body_length(env) -> torch.Tensor:
    if is_toy(env):
        return env.body_length
    lengths = torch.tensor([s.body_length_m for s in env.sim.species], dtype=torch.float64)
    return lengths[torch.as_tensor(env.species_index)].to(env.device)


def control_period(env) -> torch.Tensor:
    return env.period.double()


def species_names(env) -> list[str]:
    if is_toy(env):
        return ["point_mass"] * env.num_envs
    return [env.sim.species[k].name for k in env.species_index]


def get_state(env) -> dict:
    if is_toy(env):
        return env.get_state()
    out = {f"sim.{k}": getattr(env.sim, k).clone() for k in _SIM_TENSORS}
    out.update({f"env.{k}": getattr(env, k).clone() for k in _ENV_TENSORS})
    out["counts"] = {k: int(v) for k, v in env.counts.items()}
    return out


def set_state(env, state: dict):
    if is_toy(env):
        env.set_state(state)
        return
    for k in _SIM_TENSORS:
        saved, target = state[f"sim.{k}"], getattr(env.sim, k)
        if k == "diag" and saved.shape[1:] != target.shape[1:]:  # v1 runs saved 18 columns
            target.zero_()
            target[:, :saved.shape[1]].copy_(saved)
        else:
            target.copy_(saved)
    for k in _ENV_TENSORS:
        setattr(env, k, state[f"env.{k}"].clone().to(env.device))
    env.counts = dict(state["counts"])
    env.has_reset = True  # a restored env continues where the saved one was
    env._observe()
