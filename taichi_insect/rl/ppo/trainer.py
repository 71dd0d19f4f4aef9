"""PPO trainer (clipped surrogate, GAE(lambda)) on the environment's device, with run directory,
checkpoints and exact resume.

One iteration (`iterate`) = the schedule's learning rate (learning_rate.py) -> rollout
(rollout.py: num_steps x num_envs, time-major buffers; the env's own rewards) -> bootstrap values
-> GAE -> update_epochs x num_minibatches PPO steps (losses.py) -> reward-weight step. Around it
`train` calls its hooks: the log row (log_rows.py; the distributed gathers in `gather_for_log`),
the checkpoints due (checkpoint.names_due) and the progress report. The trainer knows no reward term: the env
computes its named terms and their weighted total (rewards.py); the learnable weights
(reward_weights.py) read the raw terms from info["reward_terms"] and set the env's weights
(env.set_reward_weights).
Run directory: config.json, scalars.csv, tb/ (TensorBoard), checkpoints/latest.pt.
Under torchrun each rank runs this same loop on its own env shard; the hooks into distributed.py
(parameters, normaliser, advantage statistics, gradients and reward weights kept in step) do nothing
in one process. Rank 0 alone writes the run directory (docs/distributed.md).
"""

from __future__ import annotations

import math
import os
import random
import sys
import time
import weakref
from pathlib import Path

import numpy as np
import torch

from taichi_insect.atomic import write_json
from taichi_insect.errors import DataFileError
from taichi_insect.progress import progress_bar
from taichi_insect.rl.ppo import allocator, distributed, log_rows, losses, rollout, run_lock
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo import warm_start as warm
from taichi_insect.rl.ppo.gae import gae, next_values
from taichi_insect.rl.ppo.learning_rate import learning_rate
from taichi_insect.rl.ppo.logger import ScalarLogger
from taichi_insect.rl.ppo.networks import NetworkConfig, action_bound_loss, convs_channels_last
from taichi_insect.rl.ppo.policy import Policy
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import RewardWeights, WeightLearning
from taichi_insect.rl.ppo.warm_start import WarmStart


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def torch_threads(setting: int | None, vision: bool, world_size: int = 1) -> tuple:
    """torch's CPU thread counts (rollout, update) for PPOConfig.threads (see there); None: leave
    torch's. Auto (0): 1 in the rollout, whose small batches are fastest on one thread and which
    leaves the cores to Taichi's physics and camera, and in the update the cores (over the
    ranks), at most 2 with a depth image. The cores are shared by the processes on this machine:
    LOCAL_WORLD_SIZE of them where it is set (torchrun, or several runs side by side, as Taichi's
    threads are: backend.default_threads), else the world_size ranks."""
    local = int(os.environ.get("LOCAL_WORLD_SIZE", "0") or 0)
    cores = max(1, (os.cpu_count() or 1) // max(1, local or world_size))
    if setting == 0:
        return (1, min(2, cores)) if vision else (1, cores)
    return setting, setting


def seed_everything(seed: int) -> None:
    """Seed python's `random`, numpy's and torch's global generators."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _use_threads(n: int | None) -> None:
    if n and torch.get_num_threads() != n:
        torch.set_num_threads(n)


def env_settings_for(settings: dict, seed: int) -> dict:
    """The env settings a run records: the given ones (with their task), the seed, and the
    physics version (so that a checkpoint is always evaluated on the physics it was trained on)."""
    from taichi_insect.rl.env.config import EnvConfig

    out = dict(settings)
    out.setdefault("task", EnvConfig.task)
    out.setdefault("seed", seed)
    out.setdefault("physics", EnvConfig.physics)
    return out


def make_env(settings: dict):
    from taichi_insect.rl import make

    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items() if k != "task"}
    return make(settings["task"], **kw)



def active_samples(batch: dict, ro) -> dict:
    """The flat batch without the transitions of insects waiting for their world's reset (the
    rollout's "active" (T, N) False: worlds.py); the batch itself when every one counts."""
    active = ro.get("active")
    if active is None or bool(active.all()):
        return batch
    keep = active.reshape(-1)
    return {k: ({o: x[keep] for o, x in v.items()} if isinstance(v, dict) else v[keep])
            for k, v in batch.items()}


def active_terms(ro) -> torch.Tensor:
    """The rollout's raw reward terms (T, N, K), or (M, K) of its M active transitions when some
    insects waited out of the scene (their terms are no rewards earned)."""
    active = ro.get("active")
    return ro["terms"] if active is None or bool(active.all()) else ro["terms"][active]

class Trainer:
    """`Trainer(run_dir, ppo, env)` starts a run; `Trainer.resume(run_dir)` continues one.

    env: the env settings (a dict of EnvConfig fields with its "task"), or a built
    FlightVectorEnv (a test double; then pass it again to `resume`). Under torchrun: one rank's
    trainer, over its own env shard of env["num_envs"] sub-envs."""

    def __init__(self, run_dir, ppo: PPOConfig, env=None, network: NetworkConfig | None = None,
                 weights: WeightLearning | None = None, warm_start: WarmStart | None = None,
                 progress: bool = True, _resume_data: dict | None = None,
                 allow_species_mismatch: bool = False):
        allocator.keep_freed_memory()  # no page faults for the update's reused tensors (allocator.py)
        self.run_dir = Path(run_dir)
        self.ppo = ppo
        self.network, self.weight_learning = network or NetworkConfig(), weights or WeightLearning()
        self.warm_start = warm_start or WarmStart()
        distributed.init()  # the process group torchrun describes; nothing in one process
        self.rank, self.world_size = distributed.rank(), distributed.world_size()
        self.progress = progress and distributed.is_main()
        if _resume_data is None:
            seed_everything(ppo.seed + self.rank)  # each rank its own action noise; the networks are rank 0's
        self._build_env(env)
        if self.world_size > 1 and getattr(self.env, "worlds", None) is not None:
            raise ValueError("insects that share worlds (env setting simulation.insects_per_world) train in "
                             "one process: their waiting insects make the ranks' batches differ in size")
        self.rollout_threads, self.update_threads = torch_threads(
            ppo.threads, "depth" in self.env.single_observation_space.spaces, self.world_size)
        _use_threads(self.rollout_threads)
        self.device = self.env.device
        self._build_learners()
        self._size_batches()
        self.minibatch_generator = distributed.shared_generator(ppo.seed, self.device)  # None: torch's RNG
        self.tracker = rollout.episode_tracker(self.env)
        self.iteration, self.global_step = 0, 0
        self.warm_started_from = None
        if distributed.is_main():  # before the first write into the run dir (run_lock.py)
            lock = run_lock.acquire(self.run_dir)
            weakref.finalize(self, run_lock.release, lock)
        if _resume_data is not None:
            self._continue(_resume_data, allow_species_mismatch)
        else:
            self._start()
        self.env.set_reward_weights(self.reward_weights.weights().detach())

    def _build_env(self, env) -> None:
        """self.env and self.env_settings of the env settings (a dict, None: the defaults) or a built env."""
        if isinstance(env, dict) or env is None:
            self.env_settings = env_settings_for(env or {}, self.ppo.seed)
            self.env = make_env(self.env_settings)
        else:
            self.env = env
            config = getattr(env, "config", None)
            self.env_settings = config.to_dict() if config is not None else {"task": env.task.name}

    def _build_learners(self) -> None:
        """The policy (networks and normaliser), the learnable reward weights, and their optimisers."""
        env, wl = self.env, self.weight_learning
        self.policy = Policy.build(env, self.network)
        self.model, self.norm = self.policy.model, self.policy.norm
        # the schedule's start value; set_learning_rate (learning_rate.py) alone moves it
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=self.ppo.learning_rate, eps=1e-5)
        self.reward_weights = RewardWeights(env.weights.detach().cpu(), env.reward_names,
                                            [float(x) for x in env.reward_signs], wl.learn,
                                            wl.reg).to(self.device)
        self.weights_optimizer = torch.optim.Adam([self.reward_weights.h], lr=wl.lr)

    def _size_batches(self) -> None:
        """The rollout's batch (this rank's and every rank's), the minibatch and the iteration count."""
        ppo, n, T = self.ppo, self.env.num_envs, self.ppo.num_steps
        self.local_batch_size = n * T  # this rank's rollout
        self.batch_size = self.local_batch_size * self.world_size  # every rank's
        if ppo.num_minibatches > self.local_batch_size:
            raise ValueError(f"PPO setting num_minibatches ({ppo.num_minibatches}) is more than the "
                             f"rollout's {self.local_batch_size} samples per process (num_steps {T} x {n} "
                             "envs): a minibatch holds at least one; lower it or raise num_steps or "
                             "env.num_envs")
        self.minibatch_size = self.local_batch_size // ppo.num_minibatches  # per rank
        self.num_iterations = max(1, ppo.total_timesteps // self.batch_size)

    def _start(self) -> None:
        """A new run: the actor's mean at the trim action, the warm start, rank 0's networks on every
        rank, config.json, the env's first reset and a fresh log."""
        env = self.env
        if env.trim_action is not None:  # start at the hover command: the mean's bias = trim action
            with torch.no_grad():
                self.model.actor.head.bias.copy_(env.trim_action.float().mean(0).to(self.device))
        if self.warm_start.init_from is not None:
            self.warm_started_from = warm.apply(self.policy, self.warm_start)
        distributed.broadcast_params(self.model, self.norm)  # every rank starts from rank 0's networks
        if distributed.is_main():
            self.run_dir.mkdir(parents=True, exist_ok=True)
            write_json(self.run_dir / "config.json", self.config_dict())
        env.reset(seed=distributed.env_seed(self.env_settings.get("seed", self.ppo.seed), env.num_envs))
        self.logger = ScalarLogger(self.run_dir) if distributed.is_main() else distributed.NullLogger()

    def _continue(self, data: dict, allow_species_mismatch: bool) -> None:
        """A resumed run: the checkpoint's state (its species checked), config.json repaired, the
        log cut back to the checkpoint's iteration."""
        ckpt.check_species(data, self.species_fingerprint(), ckpt.resolve(self.run_dir),
                           allow_species_mismatch)
        self._load_state(data)
        if distributed.is_main():
            ckpt.repair_config_json(self.run_dir, self.config_dict)
        self.logger = ScalarLogger(self.run_dir, self.iteration, self.global_step + 1) \
            if distributed.is_main() else distributed.NullLogger()

    # ------------------------------------------------------------------ config and state
    def species_fingerprint(self) -> dict:
        """{species: sha256 of its file} of the species the env flies (none for an env without a
        simulator): with the physics version, what a shipped policy's tests check against main."""
        return ckpt.species_fingerprint(self.env)

    def settings(self) -> dict:
        """Every setting of the run, JSON-ready (the checkpoint's and config.json's)."""
        from taichi_insect.rl.env import residual

        return {"task": self.env.task.name, "species_sha256": self.species_fingerprint(),
                "residual_base": residual.fingerprint(self.env),
                "ppo_config": _jsonable(self.ppo.to_dict()),
                "network": _jsonable(self.network.__dict__),
                "weight_learning": dict(self.weight_learning.__dict__),
                "warm_start": dict(self.warm_start.__dict__), "env": _jsonable(self.env_settings),
                "reward_names": list(self.env.reward_names)}

    def config_dict(self) -> dict:
        config = getattr(self.env, "config", None)
        full_env = _jsonable(config.to_dict()) if config is not None else dict(self.env_settings)
        return {**self.settings(), "env_resolved": full_env, "num_iterations": self.num_iterations,
                "batch_size": self.batch_size, "world_size": self.world_size,
                "warm_started_from": self.warm_started_from, "command": " ".join(sys.argv)}

    def state_payload(self) -> dict:
        """The checkpoint's content. With several ranks a collective: "shards" holds every rank's
        env state, tracker and RNG (rank order; the top-level ones are rank 0's), gathered to rank 0."""
        shard = {"rng": ckpt.rng_state(), "env_state": self.env.get_state(),
                 "tracker": self.tracker.state_dict()}
        payload = {**self.settings(), "iteration": self.iteration, "global_step": self.global_step,
                   "world_size": self.world_size, "model": self.model.state_dict(),
                   "normalizer": self.norm.state_dict(), "optimizer": self.optimizer.state_dict(),
                   "reward_weights": self.reward_weights.state_dict(),
                   "weights_optimizer": self.weights_optimizer.state_dict(), **shard,
                   "warm_started_from": self.warm_started_from}
        if self.world_size > 1:
            payload["shards"] = distributed.gather_to_main(shard)
            payload["minibatch_rng"] = self.minibatch_generator.get_state()
        return payload

    def _load_state(self, data: dict):
        """Restore everything from a checkpoint; content that does not fit this run (missing
        keys, wrong shapes, a bad RNG state) raises DataFileError naming the part."""
        part = "model"
        try:
            sharded = ("shards", "minibatch_rng") if self.world_size > 1 else ()
            for part in ("model", "normalizer", "optimizer", "reward_weights", "weights_optimizer",
                         "env_state", "tracker", "rng") + sharded:
                if part not in data:
                    raise KeyError(part)
            self._restore(data)
        except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as exc:
            first = (str(exc).splitlines() or [""])[0][:200]
            raise DataFileError(ckpt.resolve(self.run_dir), part, "does not fit this run: "
                                f"{type(exc).__name__}: {first}") from None

    def _restore(self, data: dict):
        self.model.load_state_dict(data["model"])
        self.norm.load_state_dict(data["normalizer"])
        self.optimizer.load_state_dict(data["optimizer"])
        self.reward_weights.load_state_dict(data["reward_weights"])
        self.weights_optimizer.load_state_dict(data["weights_optimizer"])
        shard = data["shards"][self.rank] if self.world_size > 1 else data  # this rank's env shard
        self.env.set_state(shard["env_state"])
        self.tracker.load_state_dict(shard["tracker"])
        ckpt.set_rng_state(shard["rng"])
        if self.minibatch_generator is not None:
            self.minibatch_generator.set_state(data["minibatch_rng"])
        self.iteration, self.global_step = int(data["iteration"]), int(data["global_step"])
        self.warm_started_from = data.get("warm_started_from")

    def save(self, *names):
        """Write the run's state to checkpoints/NAME for each name (default latest.pt), gathered once."""
        payload = self.state_payload()  # every rank takes part (its shard is gathered)
        if distributed.is_main():
            for name in names or ("latest.pt",):
                ckpt.save(self.run_dir / "checkpoints" / name, payload)
        distributed.barrier("the checkpoint's write")  # on disk before any rank goes on (a next stage)

    @classmethod
    def resume(cls, run_dir, progress: bool = True, total_timesteps: int | None = None, env=None,
               allow_species_mismatch: bool = False) -> Trainer:
        data = ckpt.load(run_dir)
        distributed.init()
        saved, now = int(data.get("world_size", 1)), distributed.world_size()
        if saved != now:
            raise DataFileError(ckpt.resolve(run_dir), "world_size",
                                f"the run was trained with world size {saved} (processes, each with its own "
                                f"env shard) and cannot resume with world size {now}: launch {saved} "
                                "process(es) (torchrun --nnodes x --nproc-per-node)")
        try:
            ppo = PPOConfig.from_dict(data["ppo_config"])
            if total_timesteps is not None:
                ppo = ppo.replace(total_timesteps=int(total_timesteps))
            network = NetworkConfig.from_saved(data.get("network", {}))
            weights = WeightLearning().replace(**data.get("weight_learning", {}))
            warm_start = WarmStart().replace(**data.get("warm_start", {}))
        except (ValueError, TypeError) as exc:
            raise DataFileError(ckpt.resolve(run_dir), "ppo_config", str(exc)) from None
        settings = dict(data["env"])
        settings.setdefault("task", data.get("task"))
        return cls(run_dir, ppo, env if env is not None else settings, network, weights, warm_start,
                   progress=progress, _resume_data=data, allow_species_mismatch=allow_species_mismatch)

    # ------------------------------------------------------------------ one iteration
    def rollout(self) -> dict:
        """One rollout of num_steps x num_envs steps from the env's current state (rollout.collect)."""
        _use_threads(self.rollout_threads)
        ro = rollout.collect(self.env, self.policy, self.ppo.num_steps, self.tracker, distributed.update_norm)
        self.global_step += self.ppo.num_steps * self.env.num_envs * self.world_size
        return ro

    def advantages(self, ro) -> tuple[torch.Tensor, torch.Tensor]:
        """(advantages (T, N), returns (T, N)) of a rollout by GAE. With the time left observed
        the limit ends the task's return (no bootstrap); otherwise it is a cut, bootstrapped."""
        ppo = self.ppo
        with torch.no_grad():
            limit_ends = ro["truncated"] & bool(self.env.observes_time)
            nv = next_values(ro["values"], ro["last_value"], ro["final_values"],
                             ro["terminated"] | limit_ends, ro["truncated"] & ~limit_ends)
            ends = ro["terminated"] | ro["truncated"] | ~ro.get("active", torch.ones_like(ro["truncated"]))
            return gae(ro["rewards"], ro["values"], nv, ends, ppo.gamma, ppo.gae_lambda)

    def update(self, ro) -> dict:
        _use_threads(self.update_threads)
        adv, returns = self.advantages(ro)
        B = self.local_batch_size
        batch = {k: ro[k].reshape((B,) + ro[k].shape[2:]) for k in ("actions", "logprobs", "values")}
        batch["obs"] = {k: v.reshape((B,) + v.shape[2:]) for k, v in ro["obs"].items()}
        batch["advantages"], batch["returns"] = adv.reshape(B), returns.reshape(B)
        batch = active_samples(batch, ro)
        with convs_channels_last(self.model):  # the update's conv passes only (networks.py)
            return self.update_batch(batch)

    def minibatches(self, B: int) -> list[torch.Tensor]:
        """One epoch's minibatch indices into this rank's B samples: a permutation cut into slices.
        Every rank draws the same permutation (a shared generator), so the global minibatch k is
        the union of every rank's k-th slice of its own shard."""
        perm = torch.randperm(B, device=self.device, generator=self.minibatch_generator)
        if B < self.local_batch_size:  # waiting insects' transitions dropped (worlds.py): equal pieces
            return list(perm.tensor_split(min(self.ppo.num_minibatches, B)))
        return [perm[start:start + self.minibatch_size] for start in range(0, B, self.minibatch_size)]

    def update_batch(self, batch: dict) -> dict:
        """The PPO epochs on a flat batch (this rank's shard): "obs" {k: (B, ...)}, "actions" (B, A),
        "logprobs", "advantages", "returns", "values" (B,). Returns the logged statistics (the last
        global minibatch's losses, averaged over ranks)."""
        ppo = self.ppo
        warmup = self.warm_start.critic_warmup_iterations
        critic_only = 0 < self.iteration <= warmup  # 1-based in train()
        clipfracs = []
        for _epoch in range(ppo.update_epochs):
            for mb in self.minibatches(len(batch["logprobs"])):
                last = self.minibatch_step(batch, mb, critic_only)
                clipfracs.append(last["clipfrac"])
            approx_kl = distributed.all_reduce_mean(last["approx_kl"])  # every rank stops and adapts alike
            if ppo.target_kl is not None and approx_kl > ppo.target_kl:
                break
        stats = {"charts/critic_only": float(critic_only)} if warmup else {}
        if ppo.action_bound_coef:
            stats["losses/action_bound"] = last["bound_loss"].item()
        explained = losses.explained_variance(distributed.var(batch["returns"]),
                                              distributed.var(batch["returns"] - batch["values"]))
        stats.update({"losses/value_loss": last["v_loss"].item(),
                      "losses/policy_loss": last["pg_loss"].item(), "losses/entropy": last["entropy"].item(),
                      "losses/old_approx_kl": last["old_approx_kl"].item(),
                      "losses/approx_kl": approx_kl.item(), "losses/clipfrac": float(np.mean(clipfracs)),
                      "losses/explained_variance": explained,
                      "charts/action_std": float(self.model.actor_logstd.detach().exp().mean())})
        self.set_learning_rate(approx_kl)  # adaptive_kl: the next iteration's
        return distributed.mean_of_stats(stats)

    def set_learning_rate(self, approx_kl: torch.Tensor | None = None) -> None:
        """Set the networks' learning rate by the schedule (learning_rate.py): before an iteration's
        rollout (approx_kl None) and after its update (approx_kl: that update's)."""
        group = self.optimizer.param_groups[0]
        group["lr"] = learning_rate(self.ppo, self.iteration, self.num_iterations, group["lr"], approx_kl)

    def minibatch_step(self, batch: dict, mb: torch.Tensor, critic_only: bool = False) -> dict:
        """One gradient step of the PPO loss (losses.py) on the samples `mb` of a flat batch; with
        critic_only the value loss alone (the actor's parameters get no gradient, so Adam leaves
        them). Returns the minibatch's losses (tensors), its approximate KLs and clip fraction."""
        ppo, model = self.ppo, self.model
        obs = {k: v[mb] for k, v in batch["obs"].items()}
        mean = model.action_mean(obs)  # one actor pass for the policy and the bound loss
        _, newlogp, entropy, newvalue = model.get_action_and_value(obs, batch["actions"][mb], mean=mean)
        logratio = newlogp - batch["logprobs"][mb]
        ratio = logratio.exp()
        with torch.no_grad():
            old_approx_kl, approx_kl = losses.approx_kl(logratio, ratio)
            clipfrac = losses.clip_fraction(ratio, ppo.clip_coef)
        adv = batch["advantages"][mb]
        if ppo.norm_adv and len(mb) > 1:
            adv = losses.normalised_advantages(adv, *distributed.mean_std(adv))  # of the global minibatch
        pg_loss = losses.policy_loss(adv, ratio, ppo.clip_coef)
        v_loss = losses.value_loss(newvalue, batch["returns"][mb], batch["values"][mb],
                                   ppo.clip_coef if ppo.clip_vloss else None)
        ent = entropy.mean()
        loss = losses.total_loss(pg_loss, v_loss, ent, ppo.ent_coef, ppo.vf_coef)
        out = {"pg_loss": pg_loss, "v_loss": v_loss, "entropy": ent, "old_approx_kl": old_approx_kl,
               "approx_kl": approx_kl, "clipfrac": clipfrac}
        if ppo.action_bound_coef:
            out["bound_loss"] = action_bound_loss(mean)
            loss = loss + ppo.action_bound_coef * out["bound_loss"]
        if critic_only:
            loss = v_loss * ppo.vf_coef
        self.optimizer.zero_grad()
        loss.backward()
        distributed.sync_grads(model)  # the global minibatch's gradient on every rank
        torch.nn.utils.clip_grad_norm_(model.parameters(), ppo.max_grad_norm)
        self.optimizer.step()
        return out

    def update_weights(self, terms) -> float:
        """One ascent step on J(w) of reward_weights.py; returns J before the step."""
        rw = self.reward_weights
        if not rw.learn:
            with torch.no_grad():
                return float(distributed.all_reduce_mean(rw.objective(terms)))
        self.weights_optimizer.zero_grad()
        obj = rw.objective(terms.detach())
        (-obj).backward()
        distributed.sync_grads(rw)  # the gradient of J over every rank's rollout
        self.weights_optimizer.step()
        self.env.set_reward_weights(rw.weights().detach())
        return float(distributed.all_reduce_mean(obj.detach()))

    # ------------------------------------------------------------------ the loop
    def iterate(self) -> tuple[dict, dict, dict, float]:
        """One PPO iteration: the schedule's learning rate, a rollout, the PPO update, the reward
        weights' step. Returns (the rollout, the update's statistics, the reward weights before
        their step, the objective J before it)."""
        self.iteration += 1
        self.set_learning_rate()  # anneal: this iteration's
        ro = self.rollout()
        stats = self.update(ro)
        weights_before = self.reward_weights.as_dict()
        objective = self.update_weights(active_terms(ro))
        return ro, stats, weights_before, objective

    def gather_for_log(self, ro) -> tuple[list, torch.Tensor]:
        """(every rank's records of the episodes that ended in rollout `ro`, the (R,) mean raw reward
        terms over every rank's rollout): collectives, after the parameters' sync check (DDP_CHECK=1)."""
        distributed.check_in_sync(self.model, self.norm, self.reward_weights,
                                  where=f"after iteration {self.iteration}")
        episodes = distributed.all_gather_list(ro["episodes"])
        terms = active_terms(ro)  # the transitions that count (not insects waiting for their world)
        mean_terms = distributed.all_reduce_mean(terms.reshape(-1, terms.shape[-1]).mean(0))
        return episodes, mean_terms

    def log_row(self, ro, stats: dict, weights_before: dict, objective: float, sps: float) -> dict:
        """The iteration's row of scalars.csv and TensorBoard (log_rows.py for the episode and reward
        columns)."""
        episodes, mean_terms = self.gather_for_log(ro)
        names = self.env.reward_names
        return {"iteration": self.iteration, "global_step": self.global_step,
                "charts/learning_rate": self.optimizer.param_groups[0]["lr"], "charts/SPS": sps,
                **log_rows.episode_columns(episodes, names),
                **log_rows.reward_columns(mean_terms, self.reward_weights.weights().detach(), names),
                **stats, **weights_before, "weights/objective": objective}

    def checkpoint(self, stop: int, snapshot_every: int | None) -> None:
        """Write the checkpoints due after this iteration (checkpoint.names_due)."""
        names = ckpt.names_due(self.iteration, stop, self.ppo.save_every, snapshot_every)
        if names:
            self.save(*names)

    def train(self, until_iteration: int | None = None, snapshot_every: int | None = None,
              label: str | None = None) -> dict:
        """Train to `until_iteration` (None: the schedule's end). snapshot_every: also keep the
        checkpoint of every iteration that is a multiple of it, as checkpoints/iteration_NNNNNN.pt
        (the candidates of a stage's checkpoint selection, recipes/selection.py); saving reads the
        state and changes no result. label: the progress bar's and log lines' name of the run
        (a preset's "stage 2/3 fine"; default "train TASK")."""
        stop = min(self.num_iterations, until_iteration or self.num_iterations)
        label = label or f"train {self.env.task.name}"
        bar = progress_bar(self.num_iterations, label, self.iteration, enabled=self.progress, unit="iter")
        t0, step0, row = time.perf_counter(), self.global_step, {}
        try:
            while self.iteration < stop:
                ro, stats, weights_before, objective = self.iterate()
                sps = (self.global_step - step0) / max(1e-9, time.perf_counter() - t0)
                row = self.log_row(ro, stats, weights_before, objective, sps)
                self.logger.log(row)
                self.checkpoint(stop, snapshot_every)
                self._report(bar, label, row)
        except distributed.RankFailure as exc:
            latest = self.run_dir / "checkpoints" / "latest.pt"
            raise distributed.RankFailure(f"{exc}. The last checkpoint ({latest}) is intact: continue with "
                                          f"--resume {self.run_dir}") from None
        except BaseException as exc:
            distributed.announce_failure(exc)  # lets the other ranks name this one
            raise
        finally:
            if bar is not None:
                bar.close()
            self.logger.close()
        return {"run_dir": str(self.run_dir), "iteration": self.iteration, "global_step": self.global_step,
                "num_iterations": self.num_iterations, "wall_s": time.perf_counter() - t0,
                "last": {k: v for k, v in row.items() if isinstance(v, (int, float))}}

    def _report(self, bar, label: str, row: dict) -> None:
        """The iteration on the progress bar, or as a log line on stderr without one (return and
        success read "no episode ended yet" until one has)."""
        sps, ret, success = row["charts/SPS"], row["charts/episodic_return"], row["charts/success_rate"]
        digits = 2 if bar is not None else 3
        episodes = ("no episode ended yet" if math.isnan(ret) and math.isnan(success)
                    else f"return {ret:.{digits}f} success {success:.{digits}f}")
        if bar is not None:
            bar.set_postfix_str(f"steps {self.global_step:,} SPS {sps:.0f} {episodes}", refresh=False)
            bar.update(1)
        elif self.progress:
            print(f"{label}: iter {self.iteration}/{self.num_iterations} step {self.global_step} "
                  f"SPS {sps:.0f} {episodes}", file=sys.stderr, flush=True)
