"""Reinforcement learning: the vectorized flight environment and (later) the PPO trainer.

Imports go one way: rl -> simulation (simulator, scenes) -> kernels.
"""


def make(task: str = "goal", **overrides):
    """Flat registry: the vectorized environment of a task, e.g. make("avoid", num_envs=256)."""
    from taichi_insect.rl.config import EnvConfig
    from taichi_insect.rl.vector_env import InsectVectorEnv

    return InsectVectorEnv(EnvConfig(task=task).replace(**overrides))
