"""Reinforcement learning: the vectorized flight environment, tasks and rewards (env/), PPO (ppo/),
evaluation (eval/) and the training recipes that compose them (recipes/).

Imports go one way: rl -> simulation (simulator, scenes) -> kernels, and inside rl
recipes -> eval -> ppo -> env, this registry (make, register) at env's level.
"""


_FACTORIES = {}


def register(name: str, factory):
    """Register another FlightVectorEnv (env_base.py) under a name of its own: make(name, **kw)
    then calls factory(**kw), and checkpoints of runs on it evaluate and resume like the
    insects' (gymnasium's `register` pattern; the tests' point-mass stand-in uses it)."""
    from taichi_insect.rl.env.tasks import TASKS

    if name in TASKS:
        raise ValueError(f"{name!r} is a built-in task; register other envs under another name")
    _FACTORIES[name] = factory


def registered() -> tuple:
    """The names of the envs registered with `register` (not the built-in tasks)."""
    return tuple(_FACTORIES)


def make(task: str = "goal", **overrides):
    """The vectorized environment of a task, e.g. make("avoid", num_envs=256), or of a
    registered env."""
    if task in _FACTORIES:
        return _FACTORIES[task](**overrides)
    from taichi_insect import backend
    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.vector_env import InsectVectorEnv

    backend.ensure(precision="f32")
    return InsectVectorEnv(EnvConfig(task=task).replace(**overrides))
