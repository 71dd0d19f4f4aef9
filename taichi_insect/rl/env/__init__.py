"""The vectorized flight environment: its contract, config, tasks, rewards, episode bookkeeping,
references."""
