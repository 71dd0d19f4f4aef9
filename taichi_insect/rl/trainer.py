"""PPO trainer (clipped surrogate, GAE(lambda)) on the environment's device, with run directory,
checkpoints and exact resume.

One iteration = rollout (num_steps x num_envs, time-major buffers) -> bootstrap values ->
rewards from the raw terms with the current weights -> GAE -> update_epochs x num_minibatches
PPO steps -> reward-weight step -> log -> checkpoint every save_every iterations.
Run directory: config.json, scalars.csv, tb/ (TensorBoard), checkpoints/latest.pt.
"""

from __future__ import annotations

import json
import os
import random
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from taichi_insect.errors import DataFileError
from taichi_insect.progress import progress_bar
from taichi_insect.rl import checkpoint as ckpt
from taichi_insect.rl import envs
from taichi_insect.rl.gae import gae, next_values
from taichi_insect.rl.logger import ScalarLogger
from taichi_insect.rl.networks import ActorCritic, RunningNorm, action_bound_loss, warm_start
from taichi_insect.rl.ppo_config import PPOConfig
from taichi_insect.rl.reward_weights import RewardWeights
from taichi_insect.rl.rewards import approach_reward, progress_reward, turn_cost
from taichi_insect.rl.success import REACH_TASKS, EpisodeTracker
from taichi_insect.rl.vector_env import TERM_NAMES


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def torch_threads(setting: int | None, vision: bool) -> int | None:
    """torch's CPU thread count for PPOConfig.threads (see there); None: leave torch's."""
    if setting == 0:
        return min(2, os.cpu_count() or 1) if vision else 1
    return setting


def build_policy(env, ppo: PPOConfig):
    """(ActorCritic, RunningNorm) for the env's spaces."""
    space = env.single_observation_space
    state_dim = space["state"].shape[0]
    image = space["depth"].shape[-1] if "depth" in space.spaces else None
    model = ActorCritic(state_dim, env.single_action_space.shape[0], ppo.hidden, image, ppo.conv_channels,
                        ppo.encoder_dim, ppo.init_log_std).to(env.device)
    return model, RunningNorm(state_dim, ppo.obs_clip).to(env.device)


def env_overrides_for(task: str, overrides: dict, seed: int) -> dict:
    """The env settings a run records: the given ones, the seed, and the physics version (so
    that a checkpoint is always evaluated on the physics it was trained on)."""
    from taichi_insect.rl.config import EnvConfig

    out = dict(overrides)
    out.setdefault("seed", seed)
    out.setdefault("physics", EnvConfig.physics)
    return out


class Trainer:
    """`Trainer(run_dir, ppo, task, env_overrides)` starts a run; `Trainer.resume(run_dir)` continues one."""

    def __init__(self, run_dir, ppo: PPOConfig, task: str = "goal", env_overrides: dict | None = None,
                 init_from=None, progress: bool = True, _resume_data: dict | None = None):
        self.run_dir = Path(run_dir)
        self.ppo, self.task = ppo, task
        self.env_overrides = env_overrides_for(task, env_overrides or {}, ppo.seed)
        self.progress = progress
        if _resume_data is None:
            random.seed(ppo.seed)
            np.random.seed(ppo.seed)
            torch.manual_seed(ppo.seed)
        self.env = envs.make_env(task, **self.env_overrides)
        env = self.env
        threads = torch_threads(ppo.threads, "depth" in env.single_observation_space.spaces)
        if threads:
            torch.set_num_threads(threads)
        if ppo.turn_penalty and envs.is_toy(env):
            raise ValueError(f"turn_penalty needs an insect environment (task {task!r} has no body)")
        if ppo.turn_penalty > ppo.alive_bonus:
            warnings.warn(f"ppo.turn_penalty {ppo.turn_penalty} is above ppo.alive_bonus {ppo.alive_bonus}: "
                          "a step can then cost more than staying alive earns, and crashing early can pay "
                          "(measured: a Morpho fine-tune at 3.0 against 1.0, policies README)", stacklevel=2)
        if ppo.progress_bonus and not hasattr(env, "top_speed_step_m"):
            raise ValueError(f"progress_bonus needs an insect environment (task {task!r} has no "
                             "species speeds)")
        for name in ("reach_bonus", "approach_bonus"):
            if getattr(ppo, name) and envs.task_of(env) not in REACH_TASKS:
                raise ValueError(f"{name} needs a task with a target to reach ({', '.join(REACH_TASKS)}), "
                                 f"not {envs.task_of(env)!r}")
        self.time_aware = not envs.is_toy(env) and env.config.observe_time
        self.device = env.device
        self.model, self.norm = build_policy(env, ppo)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=ppo.learning_rate, eps=1e-5)
        self.reward_weights = RewardWeights(env.weights.detach().cpu(), ppo.learn_reward_weights,
                                            ppo.weights_reg).to(self.device)
        self.weights_optimizer = torch.optim.Adam([self.reward_weights.h], lr=ppo.weights_lr)
        n, T = env.num_envs, ppo.num_steps
        self.batch_size = n * T
        self.minibatch_size = max(1, self.batch_size // ppo.num_minibatches)
        self.num_iterations = max(1, ppo.total_timesteps // self.batch_size)
        self.tracker = EpisodeTracker(n, envs.task_of(env), envs.body_length(env), env.max_steps,
                                      envs.control_period(env))
        self.iteration, self.global_step = 0, 0
        self.warm_started_from = None
        if _resume_data is not None:
            self._load_state(_resume_data)
            self._repair_config_json()
            self.logger = ScalarLogger(self.run_dir, self.iteration, self.global_step + 1)
        else:
            trim = getattr(env, "trim_action", None)
            if trim is not None:  # start at the hover command: the Gaussian mean's bias = trim action
                with torch.no_grad():
                    self.model.actor.head.bias.copy_(trim.float().mean(0).to(self.device))
            if init_from is not None:
                self._warm_start(init_from)
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "config.json").write_text(json.dumps(self.config_dict(), indent=2))
            env.reset(seed=self.env_overrides["seed"])
            self.logger = ScalarLogger(self.run_dir)
        env.weights.copy_(self.reward_weights.weights().detach().to(env.weights.dtype))

    # ------------------------------------------------------------------ config and state
    def config_dict(self) -> dict:
        env_cfg = getattr(self.env, "config", None)
        full_env = _jsonable(env_cfg.__dict__) if env_cfg is not None else {"task": self.task,
                                                                              **self.env_overrides}
        return {"task": self.task, "ppo": _jsonable(self.ppo.to_dict()),
                "env_overrides": _jsonable(self.env_overrides), "env": full_env,
                "num_iterations": self.num_iterations, "batch_size": self.batch_size,
                "warm_started_from": self.warm_started_from,
                "command": " ".join(sys.argv)}

    def _repair_config_json(self):
        """On resume, a missing or unreadable config.json is rewritten from the checkpoint."""
        path = self.run_dir / "config.json"
        try:
            json.loads(path.read_text())
            return
        except (OSError, ValueError, UnicodeDecodeError):
            pass
        tmp = path.with_name(".config.json.tmp")
        tmp.write_text(json.dumps(self.config_dict(), indent=2))
        os.replace(tmp, path)
        print(f"resume: {path} was missing or corrupt; rewritten from the checkpoint", file=sys.stderr)

    def _warm_start(self, path):
        data = ckpt.load(path)
        old_dim, dim = int(data["normalizer"]["mean"].shape[0]), int(self.norm.mean.shape[0])
        fresh = warm_start(self.model, data["model"], state_dims=(old_dim, dim) if old_dim < dim else None)
        if self.ppo.warm_start_log_std is not None:
            with torch.no_grad():
                self.model.actor_logstd.fill_(float(self.ppo.warm_start_log_std))
        if old_dim <= dim:  # values appended to the state (observe_phase, observe_time) or none
            self.norm.load_widened(data["normalizer"])
        self.warm_started_from = str(ckpt.resolve(path))
        print(f"warm start from {self.warm_started_from}; fresh: {fresh or 'none'}", file=sys.stderr)

    def state_payload(self) -> dict:
        return {"iteration": self.iteration, "global_step": self.global_step,
                "ppo_config": _jsonable(self.ppo.to_dict()), "task": self.task,
                "env": _jsonable(self.env_overrides), "model": self.model.state_dict(),
                "normalizer": self.norm.state_dict(), "optimizer": self.optimizer.state_dict(),
                "reward_weights": self.reward_weights.state_dict(),
                "weights_optimizer": self.weights_optimizer.state_dict(), "rng": ckpt.rng_state(),
                "env_state": envs.get_state(self.env), "tracker": self.tracker.state_dict(),
                "warm_started_from": self.warm_started_from}

    def _load_state(self, data: dict):
        """Restore everything from a checkpoint; content that does not fit this run (missing
        keys, wrong shapes, a bad RNG state) raises DataFileError naming the part."""
        part = "model"
        try:
            for part in ("model", "normalizer", "optimizer", "reward_weights", "weights_optimizer",
                         "env_state", "tracker", "rng"):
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
        envs.set_state(self.env, data["env_state"])
        self.tracker.load_state_dict(data["tracker"])
        ckpt.set_rng_state(data["rng"])
        self.iteration, self.global_step = int(data["iteration"]), int(data["global_step"])
        self.warm_started_from = data.get("warm_started_from")

    def save(self, name="latest.pt"):
        ckpt.save(self.run_dir / "checkpoints" / name, self.state_payload())

    @classmethod
    def resume(cls, run_dir, progress: bool = True, total_timesteps: int | None = None) -> Trainer:
        data = ckpt.load(run_dir)
        ppo = PPOConfig.from_dict(data["ppo_config"])
        if total_timesteps is not None:
            ppo = ppo.replace(total_timesteps=int(total_timesteps))
        env = {k: tuple(v) if isinstance(v, list) else v for k, v in data["env"].items()}
        return cls(run_dir, ppo, data["task"], env, progress=progress, _resume_data=data)

    # ------------------------------------------------------------------ one iteration
    def _normalised(self, obs, update: bool):
        if update:
            self.norm.update(obs["state"])
        out = {"state": self.norm(obs["state"].float())}
        if "depth" in obs:
            out["depth"] = obs["depth"]
        return out

    def rollout(self):
        env, ppo, model = self.env, self.ppo, self.model
        T, n, dev = ppo.num_steps, env.num_envs, self.device
        space = env.single_observation_space
        buf = {k: torch.zeros((T, n) + space[k].shape, device=dev) for k in space.spaces}
        actions = torch.zeros((T, n) + env.single_action_space.shape, device=dev)
        logprobs, values, final_values = (torch.zeros(T, n, device=dev) for _ in range(3))
        terms = torch.zeros(T, n, 5, device=dev)
        terminated, truncated = (torch.zeros(T, n, dtype=torch.bool, device=dev) for _ in range(2))
        dist = torch.zeros(T, n, 2, dtype=torch.float64, device=dev) \
            if ppo.progress_bonus or ppo.approach_bonus else None
        attitude = torch.zeros(T, n, 2, 4, dtype=torch.float64, device=dev) if ppo.turn_penalty else None
        reached = torch.zeros(T, n, dtype=torch.bool, device=dev) if ppo.reach_bonus else None
        episodes = []
        obs = env.obs
        with torch.no_grad():
            for t in range(T):
                self.global_step += n
                o = self._normalised(obs, update=True)
                for k in buf:
                    buf[k][t] = o[k]
                action, logp, _, value = model.get_action_and_value(o)
                actions[t], logprobs[t], values[t] = action, logp, value
                if dist is not None:
                    dist[t, :, 0] = env.distance_m()
                if attitude is not None:
                    attitude[t, :, 0] = env.sim.quaternion.double()
                obs, reward, term, trunc, info = env.step(action)
                if attitude is not None:  # after an auto-reset this is the next episode's: not charged
                    attitude[t, :, 1] = env.sim.quaternion.double()
                if dist is not None:
                    dist[t, :, 1] = info["distance_m"].double()  # before any reset
                terms[t], terminated[t], truncated[t] = info["reward_terms"], term, trunc
                if "final_obs" in info:
                    mask = info["_final_obs"].to(dev)
                    fo = self._normalised({k: v[mask] for k, v in info["final_obs"].items()}, update=False)
                    final_values[t, mask] = model.get_value(fo)
                rec = self.tracker.step(reward, info["reward_terms"], info["distance_m"],
                                        info["collision"], term, trunc)
                if reached is not None:
                    reached[t] = self.tracker.just_reached.to(dev)
                if rec is not None:
                    episodes.append(rec)
            last_value = model.get_value(self._normalised(obs, update=False))
        return dict(obs=buf, actions=actions, logprobs=logprobs, values=values, final_values=final_values,
                    terms=terms, terminated=terminated, truncated=truncated, last_value=last_value,
                    episodes=episodes, distances=dist, attitudes=attitude, reached=reached)

    def advantages(self, ro) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """(advantages (T, N), returns (T, N), shaping stats) of a rollout: the weighted Eq 12
        reward plus the PPO options' shaping terms, clipped, then GAE."""
        ppo, stats = self.ppo, {}
        with torch.no_grad():
            rewards = self.reward_weights.rewards(ro["terms"])
            if ppo.alive_bonus:
                rewards = rewards + ppo.alive_bonus * (~ro["terminated"]).to(rewards.dtype)
            if ppo.progress_bonus:
                shaping = ppo.progress_bonus * progress_reward(
                    ro["distances"][..., 0], ro["distances"][..., 1], self.env.top_speed_step_m())
                rewards = rewards + shaping.to(rewards.dtype)
                stats["rewards/progress"] = float(shaping.mean())
            if ppo.turn_penalty:
                ended = ro["terminated"] | ro["truncated"]
                turning = ppo.turn_penalty * torch.where(
                    ended, 0.0, turn_cost(ro["attitudes"][..., 0, :], ro["attitudes"][..., 1, :]))
                rewards = rewards - turning.to(rewards.dtype)
                stats["rewards/turn"] = float(turning.mean())
            if ppo.approach_bonus:
                radius = 2 * self.tracker.body_length.to(self.device)  # the reach radius (success.py)
                approach = ppo.approach_bonus * approach_reward(
                    ro["distances"][..., 0], ro["distances"][..., 1], radius)
                rewards = rewards + approach.to(rewards.dtype)
                stats["rewards/approach"] = float(approach.mean())
            if ppo.reach_bonus:
                rewards = rewards + ppo.reach_bonus * ro["reached"].to(rewards.dtype)
                stats["rewards/reach"] = float(ppo.reach_bonus * ro["reached"].double().mean())
            if ppo.reward_clip is not None:
                rewards = rewards.clamp(-ppo.reward_clip, ppo.reward_clip)
            # time observed: the limit ends the task's return (no bootstrap); else it is a cut
            limit_ends = ro["truncated"] & self.time_aware
            nv = next_values(ro["values"], ro["last_value"], ro["final_values"],
                             ro["terminated"] | limit_ends, ro["truncated"] & ~limit_ends)
            adv, returns = gae(rewards, ro["values"], nv, ro["terminated"] | ro["truncated"],
                               ppo.gamma, ppo.gae_lambda)
        return adv, returns, stats

    def update(self, ro) -> dict:
        ppo, model = self.ppo, self.model
        adv, returns, shaping_stats = self.advantages(ro)
        B = self.batch_size
        b_obs = {k: v.reshape((B,) + v.shape[2:]) for k, v in ro["obs"].items()}
        b_act = ro["actions"].reshape((B,) + ro["actions"].shape[2:])
        b_logp, b_adv = ro["logprobs"].reshape(B), adv.reshape(B)
        b_ret, b_val = returns.reshape(B), ro["values"].reshape(B)
        clipfracs, stats = [], dict(shaping_stats)
        critic_only = 0 < self.iteration <= ppo.critic_warmup_iterations  # 1-based in train()
        if ppo.critic_warmup_iterations:
            stats["charts/critic_only"] = float(critic_only)
        for _epoch in range(ppo.update_epochs):
            perm = torch.randperm(B, device=self.device)
            for start in range(0, B, self.minibatch_size):
                mb = perm[start:start + self.minibatch_size]
                mb_obs = {k: v[mb] for k, v in b_obs.items()}
                mean = model.action_mean(mb_obs)  # one actor pass for the policy and the bound loss
                _, newlogp, entropy, newvalue = model.get_action_and_value(mb_obs, b_act[mb], mean=mean)
                logratio = newlogp - b_logp[mb]
                ratio = logratio.exp()
                with torch.no_grad():
                    old_approx_kl = (-logratio).mean()
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs.append(((ratio - 1.0).abs() > ppo.clip_coef).float().mean().item())
                mb_adv = b_adv[mb]
                if ppo.norm_adv and len(mb) > 1:
                    mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg_loss = torch.max(-mb_adv * ratio,
                                    -mb_adv * torch.clamp(ratio, 1 - ppo.clip_coef, 1 + ppo.clip_coef)).mean()
                if ppo.clip_vloss:
                    v_unclipped = (newvalue - b_ret[mb]) ** 2
                    v_clipped = b_val[mb] + torch.clamp(newvalue - b_val[mb], -ppo.clip_coef, ppo.clip_coef)
                    v_loss = 0.5 * torch.max(v_unclipped, (v_clipped - b_ret[mb]) ** 2).mean()
                else:
                    v_loss = 0.5 * ((newvalue - b_ret[mb]) ** 2).mean()
                ent = entropy.mean()
                loss = pg_loss - ppo.ent_coef * ent + v_loss * ppo.vf_coef
                if ppo.action_bound_coef:
                    bound_loss = action_bound_loss(mean)
                    loss = loss + ppo.action_bound_coef * bound_loss
                if critic_only:  # the actor's parameters get no gradient, so Adam leaves them
                    loss = v_loss * ppo.vf_coef
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), ppo.max_grad_norm)
                self.optimizer.step()
            if ppo.target_kl is not None and approx_kl > ppo.target_kl:
                break
        var_y = b_ret.var()
        explained = float("nan") if var_y == 0 else float(1 - (b_ret - b_val).var() / var_y)
        if ppo.action_bound_coef:
            stats["losses/action_bound"] = bound_loss.item()
        stats.update({"losses/value_loss": v_loss.item(), "losses/policy_loss": pg_loss.item(),
                      "losses/entropy": ent.item(), "losses/old_approx_kl": old_approx_kl.item(),
                      "losses/approx_kl": approx_kl.item(), "losses/clipfrac": float(np.mean(clipfracs)),
                      "losses/explained_variance": explained,
                      "charts/action_std": float(model.actor_logstd.detach().exp().mean())})
        if ppo.lr_schedule == "adaptive_kl":
            lr = self.optimizer.param_groups[0]["lr"]
            if approx_kl > 2 * ppo.desired_kl:
                lr = max(1e-6, lr / 1.5)
            elif approx_kl < 0.5 * ppo.desired_kl:
                lr = min(1e-2, lr * 1.5)
            self.optimizer.param_groups[0]["lr"] = lr
        return stats

    def update_weights(self, terms) -> float:
        """One ascent step on J(w) of reward_weights.py; returns J before the step."""
        rw = self.reward_weights
        if not rw.learn:
            with torch.no_grad():
                return float(rw.objective(terms))
        self.weights_optimizer.zero_grad()
        obj = rw.objective(terms.detach())
        (-obj).backward()
        self.weights_optimizer.step()
        self.env.weights.copy_(rw.weights().detach().to(self.env.weights.dtype))
        return float(obj.detach())

    def _episode_row(self, episodes, ro) -> dict:
        row = {}
        if episodes:
            cat = {k: torch.cat([e[k] for e in episodes]) for k in episodes[0] if k != "index"}
            ttg = cat["time_to_goal_s"][~torch.isnan(cat["time_to_goal_s"])]
            row.update({"charts/episodic_return": float(cat["return"].mean()),
                        "charts/episodic_length": float(cat["length"].double().mean()),
                        "charts/success_rate": float(cat["success"].double().mean()),
                        "charts/collision_rate": float(cat["collision"].double().mean()),
                        "charts/termination_rate": float(cat["terminated"].double().mean()),
                        "charts/time_to_goal_s": float(ttg.mean()) if len(ttg) else float("nan"),
                        "charts/episodes": int(len(cat["return"]))})
            for i, name in enumerate(TERM_NAMES):
                row[f"episodic/{name}"] = float(cat["terms"][:, i].mean())
        else:
            row.update({k: float("nan") for k in ("charts/episodic_return", "charts/episodic_length",
                                                   "charts/success_rate", "charts/collision_rate",
                                                   "charts/termination_rate", "charts/time_to_goal_s")})
            row["charts/episodes"] = 0
            for name in TERM_NAMES:
                row[f"episodic/{name}"] = float("nan")
        w = self.reward_weights.weights().detach()
        mean_terms = ro["terms"].reshape(-1, 5).mean(0)
        for i, name in enumerate(TERM_NAMES):
            row[f"rewards/{name}"] = float(mean_terms[i])
            row[f"rewards/weighted_{name}"] = float(mean_terms[i] * w[i])
        return row

    # ------------------------------------------------------------------ the loop
    def train(self, until_iteration: int | None = None) -> dict:
        stop = min(self.num_iterations, until_iteration or self.num_iterations)
        bar = progress_bar(self.num_iterations, f"train {self.task}", self.iteration) if self.progress \
            else None
        t0, step0, row = time.perf_counter(), self.global_step, {}
        try:
            while self.iteration < stop:
                self.iteration += 1
                if self.ppo.lr_schedule == "anneal":
                    frac = 1.0 - (self.iteration - 1.0) / self.num_iterations
                    self.optimizer.param_groups[0]["lr"] = frac * self.ppo.learning_rate
                ro = self.rollout()
                stats = self.update(ro)
                weights_before = self.reward_weights.as_dict()
                objective = self.update_weights(ro["terms"])
                sps = (self.global_step - step0) / max(1e-9, time.perf_counter() - t0)
                row = {"iteration": self.iteration, "global_step": self.global_step,
                       "charts/learning_rate": self.optimizer.param_groups[0]["lr"], "charts/SPS": sps,
                       **self._episode_row(ro["episodes"], ro), **stats, **weights_before,
                       "weights/objective": objective}
                self.logger.log(row)
                if self.iteration % self.ppo.save_every == 0 or self.iteration == stop:
                    self.save()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(SPS=f"{sps:.0f}", ret=f"{row['charts/episodic_return']:.2f}",
                                    succ=f"{row['charts/success_rate']:.2f}")
                elif self.progress:
                    print(f"iter {self.iteration}/{self.num_iterations} step {self.global_step} "
                          f"SPS {sps:.0f} "
                          f"return {row['charts/episodic_return']:.3f}", file=sys.stderr)
        finally:
            if bar is not None:
                bar.close()
            self.logger.close()
        return {"run_dir": str(self.run_dir), "iteration": self.iteration, "global_step": self.global_step,
                "num_iterations": self.num_iterations, "wall_s": time.perf_counter() - t0,
                "last": {k: v for k, v in row.items() if isinstance(v, (int, float))}}
