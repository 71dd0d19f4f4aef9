"""PPO hyperparameters: a frozen dataclass, apart from the environment settings (EnvConfig)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from taichi_insect.rl.config import check_field_types, checked_replace

LR_SCHEDULES = ("anneal", "constant", "adaptive_kl")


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
    hidden: tuple = (128, 128)
    """Widths of the fully connected trunk (tanh) of the actor and of the critic."""
    conv_channels: tuple = (16, 32, 32)
    """Channels of the encoder's three conv layers (Fig 9); used only with a depth image."""
    encoder_dim: int = 64
    """Width of the encoder's dense layer (its output, concatenated after the state)."""
    init_log_std: float = -0.5
    """Initial state-independent log SD of the Gaussian actor (actions live in [-1, 1])."""
    warm_start_log_std: float | None = None
    """On a warm start (--init-from), reset the actor's log SD to this value (None: keep the
    checkpoint's), to explore again at a new level of the curriculum."""
    reward_clip: float | None = 10.0
    """The PPO update clips each step's weighted reward to [-reward_clip, reward_clip] (None: off).
    A tumbling insect pays r_b ~ 1e8 rad^2/s^4 (w_b r_b ~ 80 per step) against r_g <= 1; the clip
    keeps value targets in range. Logged returns are unclipped."""
    alive_bonus: float = 0.0
    """Added to the reward of every step that does not terminate (0: Eq 12 exactly). A deviation
    from the paper, off by default: with the env's weights the per-step reward at trim is
    negative (w_d r_d ~ 0.44 + w_b r_b ~ 0.09 against w_g r_g ~ 0.30 for a hoverfly), so without
    it crashing early maximises the return. Logged returns exclude it."""
    progress_bonus: float = 0.0
    """Weight of the progress reward (rewards.progress_reward: progress toward the target per
    step over the top-speed step, at most 1) added to every step's reward in the update (0:
    off, Eq 12 exactly). For long courses (`avoid`): with gamma = 0.99 (a 2 s horizon for the
    hoverfly) the wide Gaussian r_g barely rewards hurrying across a 7 m course. Logged
    returns exclude it; insect environments only."""
    turn_penalty: float = 0.0
    """Weight of the turn cost (rewards.turn_cost: (1 - cos dpsi) / 2 of the heading change dpsi
    of the body's span axis over each step, in [0, 1]) subtracted from every step's reward in
    the update (0: off, Eq 12 exactly). Ours, not the paper's: no Eq 12 term sees a steady spin
    (r_b also charges the within-beat pitch swing, and raising w_b made crashing pay). Keep it
    below `alive_bonus`, or crashing can pay. The last step of an episode is not charged (the
    state after it is the next episode's). Logged returns exclude it; insect environments only."""
    approach_bonus: float = 0.0
    """Weight of the approach reward (rewards.approach_reward: the step's progress in log
    distance to the target, floored at the success radius of two body lengths) added to every
    step's reward in the update (0: off, Eq 12 exactly); `goal` and `avoid` only. Ours, not the
    paper's: dense where `reach_bonus` is sparse, it pays for the last half metre to a target
    as much as for the course before it, where the linear `progress_bonus` pays little for it.
    Logged returns exclude it. Measured with `observe_time` (policies README): added to a
    Morpho `avoid` fine-tune whose training success was 10-25 %, it took that to 75-97 % in
    1.8 M steps (`eval`: 94.5 %)."""
    critic_warmup_iterations: int = 0
    """The first this many iterations of a run (fresh or warm-started; a resumed run counts on)
    update only the critic: the actor keeps its parameters while the value function catches
    up. For warm starts whose returns change meaning (a new reward term, `observe_time`): then
    the warm-started critic's values are wrong, and the advantages it gives are noise.
    Measured (policies README): a Morpho `avoid` policy warm-started with `observe_time` and
    no warm-up lost two thirds of its speed within 15 iterations (explained variance 0.02 at
    the first, clip fraction 0.64)."""
    reach_bonus: float = 0.0
    """Reward added once per episode, at the first control step within the success radius of the
    target (two body lengths, `success.py`; `goal` and `avoid` only), in the update (0: off, Eq 12
    exactly). Ours, not the paper's: the shaped terms barely tell 0.4 m from the 6 cm the Morpho's
    success needs (r_g's fine Gaussian is about 0 at 0.4 m), so a policy can end every episode
    short of its target; the bonus pays for exactly what `eval` counts. It is not paid again
    after the target is left and re-entered. Logged returns exclude it. Alone it was too sparse
    (Morpho `avoid`: two reaches in 0.33 M steps); with `observe_time` and `approach_bonus` the
    shipped Morpho `avoid` policy learned (policies README)."""
    action_bound_coef: float = 0.0
    """Weight of a loss on the actor's Gaussian mean outside [-1, 1] (the env clips actions there),
    the mean over the minibatch of the summed squared excess per action (0: off, plain PPO). Ours,
    not the paper's. A mean far past a bound gives samples that all clip to the same command, so
    the return no longer depends on it and no reward term can pull it back (measured: the Morpho
    `goal` policy's frequency means sat at 1.3-1.6, and raising w_k from 0.02 to 0.15 for 0.9 M
    steps left its r_k unchanged). With it (1.0), a 1.1 M-step fine-tune of that policy moved its
    frequency only from 8.49 to 8.45 Hz: the policy does prefer the top frequency (policies README)."""
    obs_clip: float = 10.0
    """Normalised state vector clipped to [-obs_clip, obs_clip]."""
    learn_reward_weights: bool = True
    """Learn the Eq 12 weights (see reward_weights.py for the objective); off: fixed weights."""
    weights_lr: float = 1e-3
    """Adam learning rate of the reward-weight parameters (one step per iteration)."""
    weights_reg: float = 1.0
    """L2 coefficient pulling each weight toward its initial value (in units of that value)."""
    save_every: int = 10
    """Checkpoint every this many iterations (and at the end): a killed run loses at most this."""
    threads: int | None = 0
    """torch CPU threads: 0 (auto) = 1 without a depth image, min(2, cores) with one; None =
    torch's default. 1 is the fastest for the small state-only networks on a 2-core CPU
    (measured: a (2048, 128) tanh takes 0.2 ms on 1 thread, 6 ms on 2) and leaves the cores to
    Taichi's physics threads; the conv encoder gains from 2 (measured on this 2-core CPU, a Morpho
    `avoid` iteration of 64 x 64 steps with 32x32 depth: update 1.9 s on 2 threads against 3.3 s
    on 1, rollout 2.6-2.9 s on either; 700 training SPS against 520)."""

    def __post_init__(self):
        check_field_types(self, "PPO setting", {
            "seed": (0, 2**62), "total_timesteps": (1, None), "num_steps": (1, None), "gamma": (0.0, 1.0),
            "gae_lambda": (0.0, 1.0), "num_minibatches": (1, None), "update_epochs": (1, None),
            "learning_rate": (1e-12, 1.0), "desired_kl": (0.0, None), "target_kl": (0.0, None),
            "clip_coef": (1e-9, 10.0), "ent_coef": (0.0, None), "vf_coef": (0.0, None),
            "max_grad_norm": (1e-9, None), "encoder_dim": (1, 4096), "init_log_std": (-20.0, 5.0),
            "warm_start_log_std": (-20.0, 5.0), "reward_clip": (1e-9, None), "obs_clip": (1e-6, None),
            "weights_lr": (0.0, None), "weights_reg": (0.0, None), "save_every": (1, None)})
        if any(h < 1 for h in self.hidden) or any(c < 1 for c in self.conv_channels):
            raise ValueError(f"PPO setting hidden and conv_channels must be positive integers; got "
                             f"{self.hidden}, {self.conv_channels}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule {self.lr_schedule!r} unknown; allowed: {', '.join(LR_SCHEDULES)}")
        if self.threads is not None and self.threads < 0:
            raise ValueError(f"threads must be >= 0 or None (got {self.threads})")
        if self.critic_warmup_iterations < 0:
            raise ValueError(f"critic_warmup_iterations must be >= 0 (got {self.critic_warmup_iterations})")
        if not (self.reach_bonus >= 0 and self.approach_bonus >= 0):
            raise ValueError(f"reach_bonus and approach_bonus must be >= 0 (got {self.reach_bonus}, "
                             f"{self.approach_bonus})")
        if not self.action_bound_coef >= 0:
            raise ValueError(f"action_bound_coef must be >= 0 (got {self.action_bound_coef})")
        if self.num_steps < 1 or self.num_minibatches < 1 or self.update_epochs < 1:
            raise ValueError("num_steps, num_minibatches and update_epochs must be >= 1")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        if len(self.conv_channels) != 3:
            raise ValueError("conv_channels must give the three conv layers' channels")

    def replace(self, **overrides) -> PPOConfig:
        return checked_replace(self, "PPO setting", overrides)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PPOConfig:
        return cls().replace(**data)
