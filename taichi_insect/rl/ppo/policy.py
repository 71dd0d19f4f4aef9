"""`Policy`: a trained actor-critic with its observation normaliser, `act(obs)` -> actions.

One object serves the trainer (building the networks), `eval`, the demo's swarm and export.
`Policy.load(path, env)` builds it for an env's spaces from a checkpoint; `load_env(path)`
builds the env a checkpoint was trained in (its recorded settings, any overridden).
"""

from __future__ import annotations

import torch

from taichi_insect.errors import DataFileError
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.networks import ActorCritic, NetworkConfig, RunningNorm
from taichi_insect.rl.ppo.reward_weights import RewardWeights


class Policy:
    """model: ActorCritic; norm: RunningNorm of the state vector. Obs dicts as the env returns
    them ("state" (N, S) raw, optional "depth" (N, 1, H, W)); actions (N, A) in [-1, 1]."""

    def __init__(self, model: ActorCritic, norm: RunningNorm, reward_weights: RewardWeights | None = None):
        self.model, self.norm, self.reward_weights = model, norm, reward_weights

    @classmethod
    def build(cls, env, network: NetworkConfig) -> Policy:
        """A fresh policy for an env's spaces, on its device."""
        space = env.single_observation_space
        state_dim = space["state"].shape[0]
        image = space["depth"].shape[-1] if "depth" in space.spaces else None
        model = ActorCritic(state_dim, env.single_action_space.shape[0], network.hidden, image,
                            network.conv_channels, network.encoder_dim, network.init_log_std,
                            network.conv_strides).to(env.device)
        return cls(model, RunningNorm(state_dim, network.obs_clip).to(env.device))

    @classmethod
    def load(cls, path, env, data: dict | None = None) -> Policy:
        """The policy of a checkpoint (file or run dir), built for `env`'s spaces; `data`: the
        checkpoint already loaded. Parts that do not fit raise DataFileError naming them."""
        data = ckpt.load(path) if data is None else data
        ckpt.check_finite(data, path)
        try:
            network = NetworkConfig.from_saved(data.get("network", {}))
        except (ValueError, TypeError) as exc:
            raise DataFileError(ckpt.resolve(path), "network", str(exc)) from None
        policy = cls.build(env, network)
        part = "model"
        try:
            policy.model.load_state_dict(data["model"])
            part = "normalizer"
            policy.norm.load_state_dict(data["normalizer"])
        except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as exc:
            first = (str(exc).splitlines() or [""])[0][:200]
            raise DataFileError(ckpt.resolve(path), part, "does not fit this environment's spaces or is "
                                f"incomplete: {type(exc).__name__}: {first}") from None
        policy.reward_weights = saved_reward_weights(path, data)
        policy.model.eval()
        return policy

    def normalise(self, obs: dict, update: bool = False) -> dict:
        """The network's input: the state normalised (and, with update, the running statistics
        updated first), the depth image as it is."""
        if update:
            self.norm.update(obs["state"])
        out = {"state": self.norm(obs["state"].float())}
        if "depth" in obs:
            out["depth"] = obs["depth"]
        return out

    @torch.no_grad()
    def act(self, obs: dict, stochastic: bool = False,
            generator: torch.Generator | None = None) -> torch.Tensor:
        """Actions (N, A): the Gaussian mean (or, stochastic, a sample of the Gaussian drawn
        with `generator`), not clipped (the env clips and counts)."""
        mean = self.model.action_mean(self.normalise(obs))
        if not stochastic:
            return mean
        std = self.model.actor_logstd.exp().expand_as(mean)
        return mean + std * torch.randn(mean.shape, generator=generator, dtype=mean.dtype)


def saved_reward_weights(path, data: dict) -> RewardWeights:
    """The reward weights a checkpoint `data` (read from path) learnt; DataFileError if they are
    missing or malformed. A non-learned controller flown in a checkpoint's env is scored with
    them, without building the policy (whose action space it need not share)."""
    try:
        rw = data["reward_weights"]
        weights = RewardWeights(rw["w0"], data["reward_names"], rw["signs"])
        weights.load_state_dict(rw)
    except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as exc:
        first = (str(exc).splitlines() or [""])[0][:200]
        raise DataFileError(ckpt.resolve(path), "reward_weights", "does not fit this environment's spaces "
                            f"or is incomplete: {type(exc).__name__}: {first}") from None
    return weights


def load_env(path, task=None, allow_species_mismatch: bool = False, **overrides):
    """(env, checkpoint) of a checkpoint's recorded env settings; settings the env refuses raise
    DataFileError naming the checkpoint's env section, and so do species other than the ones the
    policy was trained on (checkpoint.check_species) unless allow_species_mismatch. An override of a
    section given as a table merges into the checkpoint's section (`--env simulation='{"wind":
    ...}'` keeps its control interval), as EnvConfig.replace merges one."""
    from taichi_insect.rl import make
    from taichi_insect.rl.env import residual
    from taichi_insect.rl.env.config import EnvConfig

    data = ckpt.load(path)
    env_kw = {k: tuple(v) if isinstance(v, list) else v for k, v in data["env"].items()}
    for key, value in overrides.items():
        saved = env_kw.get(key)
        merge = key in EnvConfig.SECTIONS and isinstance(value, dict) and isinstance(saved, dict)
        env_kw[key] = {**saved, **value} if merge else value
    task = task or env_kw.pop("task", None) or data.get("task")
    env_kw.pop("task", None)
    if not isinstance(task, str):
        raise DataFileError(ckpt.resolve(path), "task", f"expected a task name, got {task!r}")
    try:
        env = make(task, **env_kw)
    except (TypeError, ValueError, KeyError) as exc:
        first = (str(exc).splitlines() or [""])[0][:200]
        raise DataFileError(ckpt.resolve(path), "env", f"settings the env refuses: {first}") from None
    ckpt.check_species(data, ckpt.species_fingerprint(env), ckpt.resolve(path), allow_species_mismatch)
    ckpt.check_residual_base(data, residual.fingerprint(env), ckpt.resolve(path))
    return env, data
