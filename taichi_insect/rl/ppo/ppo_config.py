"""PPO hyperparameters: a frozen dataclass. The environment (EnvConfig, which owns the reward),
the network (networks.NetworkConfig), the reward-weight learning (reward_weights.WeightLearning)
and a stage's warm start (curriculum.WarmStart) have their own."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from taichi_insect.rl.env.config_checks import check_field_types, checked_replace

LR_SCHEDULES = ("anneal", "constant", "adaptive_kl")
MAX_TIMESTEPS = 10**12
"""The longest run a PPOConfig takes: 1e12 env steps, decades at this trainer's rates."""


@dataclass(frozen=True)
class PPOConfig:
    """Settings of the PPO trainer (CleanRL's `ppo_continuous_action` names where they exist)."""

    seed: int = 1
    """Seed of torch, numpy, python `random` and of the environments' reset."""
    total_timesteps: int = 1_000_000
    """Environment steps of the whole run (one env step of N insects counts N)."""
    num_steps: int = 64
    """Control steps per environment per rollout; the rollout buffer is (num_steps, num_envs, ...)."""
    gamma: float = 0.99
    """Discount factor per control step."""
    gae_lambda: float = 0.95
    """lambda of GAE(lambda)."""
    num_minibatches: int = 4
    """Minibatches per epoch; minibatch size = num_steps * num_envs / num_minibatches."""
    update_epochs: int = 4
    """Passes over the rollout per update."""
    learning_rate: float = 3e-4
    """Adam learning rate of the networks (start value of the schedule)."""
    lr_schedule: str = "anneal"
    """anneal (linear to 0 over the run), constant, or adaptive_kl (x/÷ 1.5 toward desired_kl)."""
    desired_kl: float = 0.01
    """adaptive_kl: target approximate KL per update."""
    target_kl: float | None = None
    """Early stop of the epochs when the approximate KL exceeds this (None: never)."""
    norm_adv: bool = True
    """Normalise advantages per minibatch (zero mean, unit SD)."""
    clip_coef: float = 0.2
    """Surrogate clipping epsilon."""
    clip_vloss: bool = False
    """Clip the value loss around the rollout's values (CleanRL's default) instead of plain MSE.
    Off by default: returns here are O(10-100) and the clip (clip_coef per update) then keeps the
    critic from following them (explained variance stayed ~0 on the point-mass task)."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient."""
    vf_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip over actor and critic."""
    action_bound_coef: float = 0.0
    """Weight of a loss on the actor's Gaussian mean outside the action box [-1, 1], where the env
    clips actions: the minibatch mean of the summed squared excess per action (0: off, plain
    PPO). A mean far past a bound gives samples that all clip to the same command, so the return
    no longer depends on it and no reward term can pull it back; this loss does. Ours, not the
    paper's (its measurements: the policies README)."""
    save_every: int = 10
    """Checkpoint every this many iterations (and at the end): a killed run loses at most this."""
    threads: int | None = 0
    """torch CPU threads: 0 (auto) = 1 in the rollout and in the update the cores (at most 2 with
    a depth image), the cores shared over the ranks; None = torch's default; N = N in both. The
    rollout's small batches are fastest on 1 thread (measured: a (2048, 128) tanh takes 0.2 ms
    on 1 thread, 6 ms on 2), which leaves the cores to Taichi's physics and camera (a hoverfly
    `avoid` rollout of 64 x 64 steps, alternated in one process on a loaded 2-core CPU: 2.0-2.3 s
    on 1 thread, 10.6-18.9 s on 2); the update's 16,384-sample minibatches gain from 2 when the
    physics is idle (measured on this 2-core CPU, the 1,024-env hoverfly update, 6 alternations:
    1.64 s on 1 thread, 1.30 s on 2, from no gain to 1.9 against 1.25 s); so does the conv
    encoder (a Morpho `avoid` update of 64 x 64 steps with 32x32 depth: 1.9 s on 2 threads
    against 3.3 s on 1)."""

    def __post_init__(self):
        check_field_types(self, "PPO setting", {
            "seed": (0, 2**62), "total_timesteps": (1, MAX_TIMESTEPS), "num_steps": (1, 100_000),
            "gamma": (0.0, 1.0), "gae_lambda": (0.0, 1.0), "num_minibatches": (1, None),
            "update_epochs": (1, 10_000),
            "learning_rate": (1e-12, 1.0), "desired_kl": (0.0, None), "target_kl": (0.0, None),
            "clip_coef": (1e-9, 10.0), "ent_coef": (0.0, None), "vf_coef": (0.0, None),
            "max_grad_norm": (1e-9, None), "action_bound_coef": (0.0, None), "save_every": (1, None),
            "threads": (0, None)})
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule {self.lr_schedule!r} unknown; allowed: {', '.join(LR_SCHEDULES)}")

    def replace(self, **overrides) -> PPOConfig:
        return checked_replace(self, "PPO setting", overrides)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PPOConfig:
        return cls().replace(**data)


def split_legacy(ppo: dict) -> tuple[dict, dict, dict, dict]:
    """A checkpoint's PPO settings from before the split (one 36-field dict) as the (ppo,
    network, weight learning, warm start) settings of today; the shaping options and the reward
    clip are the env's now (config.upgrade_env_settings) and are dropped here. Today's PPO
    settings come back as they are, with empty others."""
    from taichi_insect.rl.env.config_migration import LEGACY_SHAPING

    names = {f.name for f in dataclasses.fields(PPOConfig)}
    network = ("hidden", "conv_channels", "encoder_dim", "init_log_std", "obs_clip")
    weights = {"learn_reward_weights": "learn", "weights_lr": "lr", "weights_reg": "reg"}
    warm = {"warm_start_log_std": "log_std", "critic_warmup_iterations": "critic_warmup_iterations"}
    out = ({k: v for k, v in ppo.items() if k in names}, {k: ppo[k] for k in network if k in ppo},
           {new: ppo[old] for old, new in weights.items() if old in ppo},
           {new: ppo[old] for old, new in warm.items() if old in ppo})
    known = names | set(network) | set(weights) | set(warm) | set(LEGACY_SHAPING) | {"reward_clip"}
    unknown = sorted(set(ppo) - known)
    if unknown:
        raise ValueError(f"unknown PPO setting {unknown[0]!r}; allowed: {', '.join(sorted(names))}")
    return out
