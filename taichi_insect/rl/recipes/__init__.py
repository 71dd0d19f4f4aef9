"""Training recipes that compose PPO and evaluation: curricula of stages, presets (curricula in data
files), a stage's checkpoint selection, ablations. The top of rl/: it may import env, ppo and eval;
none of them imports it."""
