"""Actor-critic of Lu et al. Fig 9 and the running observation normaliser.

Actor and critic are separate networks of the same architecture: an optional visual
encoder (depth image (B, 1, H, W) in [0, 1] -> three conv layers (strides
NetworkConfig.conv_strides) -> dense, ReLU) whose
features are concatenated AFTER the normalised state vector (B, S), then a tanh MLP trunk;
the actor ends in the Gaussian mean (B, A) with a state-independent log-SD parameter (A,),
the critic in one linear output. Without a depth image the encoder is absent. Orthogonal
init (gain sqrt 2 hidden, 0.01 actor head, 1 critic head; biases 0) as in CleanRL.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn
from torch.distributions import Normal

from taichi_insect.rl.env.config_checks import check_field_types, checked_replace

SQRT2 = math.sqrt(2.0)


MAX_WIDTH = 16384
"""The widest layer a NetworkConfig takes (a 16384-wide square layer is 1 GiB of float32 weights)."""
MAX_LAYERS = 16
CONV_STRIDES = (2, 2, 2)
"""The encoder's conv strides of a new run (NetworkConfig.conv_strides)."""
LEGACY_CONV_STRIDES = (2, 2, 2)
"""The strides of every network saved before conv_strides was a setting (its checkpoints lack the
field, and NetworkConfig.from_saved gives them these, whatever the default becomes)."""
FAST_CONV_STRIDES = (4, 2, 1)
"""The cheaper strides (a third of the update's conv arithmetic at 32x32), opt-in: in a short
learning comparison they learned less per step (docs/training.md, Speed)."""


@dataclass(frozen=True)
class NetworkConfig:
    """The actor-critic's architecture and the observation normaliser's clip."""

    hidden: tuple = (128, 128)
    """Widths of the fully connected trunk (tanh) of the actor and of the critic."""
    conv_channels: tuple = (16, 32, 32)
    """Channels of the encoder's three conv layers (Fig 9); used only with a depth image."""
    conv_strides: tuple = CONV_STRIDES
    """Strides of the encoder's 5x5, 3x3 and 3x3 conv layers. (4, 2, 1) (FAST_CONV_STRIDES) takes
    a 32x32 image to the same 4x4 x channels[2] features (and the same dense layer) as (2, 2, 2),
    with a third of the update's conv arithmetic, but learned less per step in a short
    comparison (docs/training.md, Speed); checkpoints from before the setting keep (2, 2, 2)
    (from_saved)."""
    encoder_dim: int = 64
    """Width of the encoder's dense layer (its output, concatenated after the state)."""
    init_log_std: float = -0.5
    """Initial state-independent log SD of the Gaussian actor (actions live in [-1, 1])."""
    obs_clip: float = 10.0
    """Normalised state vector clipped to [-obs_clip, obs_clip]."""

    def __post_init__(self):
        check_field_types(self, "network setting", {"encoder_dim": (1, 4096), "init_log_std": (-20.0, 5.0),
                                                    "obs_clip": (1e-6, None)})
        if (not 1 <= len(self.hidden) <= MAX_LAYERS or any(not 1 <= int(h) <= MAX_WIDTH for h in self.hidden)
                or any(not 1 <= int(c) <= MAX_WIDTH for c in self.conv_channels)):
            raise ValueError(f"network setting hidden must be 1 to {MAX_LAYERS} widths and conv_channels "
                             f"three, each an integer in [1, {MAX_WIDTH}]; got {self.hidden}, "
                             f"{self.conv_channels}")
        if len(self.conv_channels) != 3:
            raise ValueError("network setting conv_channels must give the three conv layers' channels")
        if len(self.conv_strides) != 3 or any(not 1 <= int(s) <= 8 for s in self.conv_strides):
            raise ValueError(f"network setting conv_strides must be three integers in [1, 8] (the three "
                             f"conv layers' strides); got {self.conv_strides}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        object.__setattr__(self, "conv_strides", tuple(int(s) for s in self.conv_strides))

    def replace(self, **overrides) -> NetworkConfig:
        return checked_replace(self, "network setting", overrides)

    @classmethod
    def from_saved(cls, saved: dict) -> NetworkConfig:
        """The network of a checkpoint's "network" settings: a field it lacks takes the value the
        networks had before the field existed (conv_strides LEGACY_CONV_STRIDES), not today's
        default, so an older checkpoint builds the architecture it was trained with."""
        return cls().replace(**{"conv_strides": LEGACY_CONV_STRIDES, **saved})


def layer_init(layer, std=SQRT2, bias=0.0):
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


class RunningNorm(nn.Module):
    """Running mean / variance of the state vector (parallel Welford); saved as buffers."""

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self.clip, self.eps = float(clip), float(eps)

    @torch.no_grad()
    def update(self, x: torch.Tensor):
        x = x.double().reshape(-1, self.mean.shape[0])
        self.merge(x.mean(0), x.var(0, unbiased=False), x.shape[0])

    @torch.no_grad()
    def merge(self, b_mean: torch.Tensor, b_var: torch.Tensor, b):
        """Fold in a batch of b values of mean b_mean (S,) and population variance b_var (S,)
        (distributed.update_norm merges every rank's batch so)."""
        delta, tot = b_mean - self.mean, self.count + b
        m2 = self.var * self.count + b_var * b + delta * delta * self.count * b / tot
        self.mean += delta * b / tot
        self.var.copy_(m2 / tot)
        self.count.copy_(tot)

    @torch.no_grad()
    def load_widened(self, state: dict):
        """Load a normaliser of the first len(state["mean"]) of these values (the state before
        values were appended to it); the appended ones keep mean 0 and variance 1."""
        k = state["mean"].shape[0]
        if k > self.mean.shape[0]:
            raise ValueError(f"cannot widen a state of {k} values to {self.mean.shape[0]}")
        self.mean.zero_()
        self.var.fill_(1.0)
        self.mean[:k], self.var[:k] = state["mean"], state["var"]
        self.count.copy_(state["count"])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = (x.double() - self.mean) / torch.sqrt(self.var + self.eps)
        return torch.clamp(y, -self.clip, self.clip).to(x.dtype)


class DepthEncoder(nn.Module):
    """(B, 1, H, W) -> (B, out_dim): conv 5x5/s1, conv 3x3/s2, conv 3x3/s3 (ReLU; strides
    (s1, s2, s3), padding 2, 1, 1), flatten, dense."""

    def __init__(self, image_size: int, channels=(16, 32, 32), out_dim: int = 64, strides=CONV_STRIDES):
        super().__init__()
        c1, c2, c3 = channels
        s1, s2, s3 = strides
        self.conv = nn.Sequential(
            layer_init(nn.Conv2d(1, c1, 5, stride=s1, padding=2)), nn.ReLU(),
            layer_init(nn.Conv2d(c1, c2, 3, stride=s2, padding=1)), nn.ReLU(),
            layer_init(nn.Conv2d(c2, c3, 3, stride=s3, padding=1)), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, 1, image_size, image_size)).shape[1]
        self.dense = nn.Sequential(layer_init(nn.Linear(flat, out_dim)), nn.ReLU())

    def forward(self, depth):
        return self.dense(self.conv(depth))


class Tower(nn.Module):
    """Encoder (optional) + trunk + linear head: one actor or critic network."""

    def __init__(self, state_dim, out_dim, hidden, image_size=None, channels=(16, 32, 32),
                 encoder_dim=64, head_std=1.0, strides=CONV_STRIDES):
        super().__init__()
        self.encoder = DepthEncoder(image_size, channels, encoder_dim, strides) if image_size else None
        width = state_dim + (encoder_dim if self.encoder is not None else 0)
        layers = []
        for h in hidden:
            layers += [layer_init(nn.Linear(width, h)), nn.Tanh()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.head = layer_init(nn.Linear(width, out_dim), std=head_std)

    def forward(self, state, depth=None):
        x = state if self.encoder is None else torch.cat([state, self.encoder(depth)], -1)
        return self.head(self.trunk(x))


class ActorCritic(nn.Module):
    """`get_value(obs)` (B,); `get_action_and_value(obs, action=None)` -> action, log-prob,
    entropy, value. obs: dict with "state" (B, S) already normalised and optional "depth"."""

    def __init__(self, state_dim: int, action_dim: int, hidden=(128, 128), image_size=None,
                 channels=(16, 32, 32), encoder_dim=64, init_log_std=-0.5, strides=CONV_STRIDES):
        super().__init__()
        kw = dict(hidden=hidden, image_size=image_size, channels=channels, encoder_dim=encoder_dim,
                  strides=strides)
        self.critic = Tower(state_dim, 1, head_std=1.0, **kw)
        self.actor = Tower(state_dim, action_dim, head_std=0.01, **kw)
        self.actor_logstd = nn.Parameter(torch.full((action_dim,), float(init_log_std)))

    def get_value(self, obs):
        return self.critic(obs["state"], obs.get("depth")).squeeze(-1)

    def action_mean(self, obs):
        return self.actor(obs["state"], obs.get("depth"))

    def get_action_and_value(self, obs, action=None, mean=None):
        """`mean`: the actor's output for `obs` when the caller already has it."""
        mean = self.action_mean(obs) if mean is None else mean
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.get_value(obs)


@contextmanager
def convs_channels_last(model: nn.Module):
    """Within the block the model's conv weights (and their gradients) are stored channels-last,
    then back in the standard layout: the same values, another memory order. oneDNN's conv
    backward is much faster on channels-last weights on this CPU (measured: the depth encoder's
    backward at 1,024 images of 32x32, 79 ms against 43 ms on 2 threads), but its results
    differ from the standard layout's in the last bits (a forward pass by up to 1e-6). So the
    PPO update runs inside the block, and the rollout, eval and export outside it keep the
    standard layout's forward pass, bit for bit. Without a conv layer it does nothing."""
    convs = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
    for m in convs:
        m.to(memory_format=torch.channels_last)
    try:
        yield
    finally:
        for m in convs:
            m.to(memory_format=torch.contiguous_format)


def encoder_strides(model: nn.Module) -> tuple | None:
    """The conv strides of a model's depth encoder (the actor's; the critic's are the same), None
    without one."""
    encoder = getattr(getattr(model, "actor", None), "encoder", None)
    if encoder is None:
        return None
    return tuple(int(m.stride[0]) for m in encoder.conv if isinstance(m, nn.Conv2d))


def action_bound_loss(mean: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of the summed squared excess of the actor's mean (B, A) outside the
    action box [-1, 1] (the env clips there); 0 inside. `PPOConfig.action_bound_coef`."""
    excess = torch.clamp(mean.abs() - 1.0, min=0.0)
    return (excess * excess).sum(-1).mean()


def warm_start(model: nn.Module, source: dict, state_dims: tuple[int, int] | None = None) -> list[str]:
    """Copy `source` (a state dict) into `model` where names match. A 2-D weight whose input
    width grew (the first trunk layer) gets the old columns and zeros for the new inputs, so
    the warm-started policy acts as before: a depth encoder added after the state, and, with
    state_dims = (old, new), new - old values appended to the state (observe_phase,
    observe_time), whose zero columns go between the old state's and any depth features'.
    Returns the names left at their init."""
    old_s, new_s = state_dims or (0, 0)
    if old_s > new_s:
        raise ValueError(f"cannot widen a state of {old_s} values to {new_s}")
    own = model.state_dict()
    fresh = []
    for name, value in own.items():
        src = source.get(name)
        if src is None:
            fresh.append(name)
        elif src.shape == value.shape:
            value.copy_(src)
        elif value.ndim == 2 and src.ndim == 2 and src.shape[0] == value.shape[0] \
                and src.shape[1] < value.shape[1]:
            value.zero_()
            value[:, :old_s] = src[:, :old_s]
            value[:, new_s:new_s + src.shape[1] - old_s] = src[:, old_s:]
        else:
            fresh.append(name)
    model.load_state_dict(own)
    return fresh
