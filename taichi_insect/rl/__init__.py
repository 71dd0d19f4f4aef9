"""Reinforcement learning: the vectorized flight environment and (later) the PPO trainer.

Imports go one way: rl -> simulation (simulator, scenes) -> kernels.
"""
