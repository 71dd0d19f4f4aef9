"""PPO: the trainer, its settings, networks, checkpoints, scale-out."""
