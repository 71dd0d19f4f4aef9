"""`eval`: a trained policy's success rate, collision rate, time to goal, return and wing commands.

K episodes = K sub-environments each flying its first episode from an aligned clock, with
the deterministic policy (the Gaussian mean, clipped to [-1, 1]). Success as defined in
success.py; `closest_approach_m` gives the percentiles of each episode's nearest distance to
its target (m), how near the failures came. Returns are reported under the policy's learned
reward weights (the ones it was trained with at the checkpoint) and under the configured
initial weights. Commanded amplitude (deg, both sides) and frequency (Hz) are averaged over
every control step of every episode, per species, next to the species' measured mean and
SD; so is the body motion (body_motion.py: angular speed, roll, net heading turn rate), which
tells a policy that flies level from one that reaches its goals spinning.
"""

from __future__ import annotations

import time

import torch

from taichi_insect.errors import DataFileError
from taichi_insect.rl import checkpoint as ckpt
from taichi_insect.rl import envs
from taichi_insect.rl.body_motion import BodyMotion
from taichi_insect.rl.ppo_config import PPOConfig
from taichi_insect.rl.reward_weights import RewardWeights, weighted_reward
from taichi_insect.rl.success import EpisodeTracker


def load_policy(path, env, data=None):
    """(data, model, norm, reward_weights) of a checkpoint, built for `env`'s spaces; `data`:
    the checkpoint already loaded from `path` (by `checkpoint_env`), else it is read."""
    from taichi_insect.rl.trainer import build_policy

    data = ckpt.load(path) if data is None else data
    ckpt.check_finite(data, path)
    try:
        ppo = PPOConfig.from_dict(data["ppo_config"])
    except (ValueError, TypeError) as exc:
        raise DataFileError(ckpt.resolve(path), "ppo_config", str(exc)) from None
    model, norm = build_policy(env, ppo)
    part = "model"
    try:
        model.load_state_dict(data["model"])
        part = "normalizer"
        norm.load_state_dict(data["normalizer"])
        part = "reward_weights"
        rw = RewardWeights(data["reward_weights"]["w0"])
        rw.load_state_dict(data["reward_weights"])
    except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as exc:
        first = (str(exc).splitlines() or [""])[0][:200]
        raise DataFileError(ckpt.resolve(path), part, "does not fit this environment's spaces or is "
                            f"incomplete: {type(exc).__name__}: {first}") from None
    model.eval()
    return data, model, norm, rw


def checkpoint_env(path, task=None, **overrides):
    """(env, checkpoint) of a checkpoint's recorded env settings; settings the env refuses raise
    DataFileError naming the checkpoint's env section."""
    data = ckpt.load(path)
    env_kw = {k: tuple(v) if isinstance(v, list) else v for k, v in data["env"].items()}
    env_kw.update(overrides)
    task = task or data.get("task")
    if not isinstance(task, str):
        raise DataFileError(ckpt.resolve(path), "task", f"expected a task name, got {task!r}")
    try:
        return envs.make_env(task, **env_kw), data
    except (TypeError, ValueError, KeyError) as exc:
        first = (str(exc).splitlines() or [""])[0][:200]
        raise DataFileError(ckpt.resolve(path), "env", f"settings the env refuses: {first}") from None


def _mean_sd(x: torch.Tensor) -> tuple[float, float]:
    return (float(x.mean()), float(x.std())) if x.numel() > 1 else (float("nan"), float("nan"))


def _quantiles(x: torch.Tensor) -> dict:
    """10th, 50th and 90th percentiles of per-episode values (m)."""
    q = torch.quantile(x.double(), torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)).tolist()
    return {"p10": q[0], "median": q[1], "p90": q[2]}


def evaluate(path, episodes: int = 64, seed: int = 12345, task: str | None = None,
             stochastic: bool = False, **overrides) -> dict:
    """Metrics of K episodes. stochastic: sample the policy's Gaussian (as in training and in
    the training curve's success rate) instead of taking its mean."""
    t0 = time.perf_counter()
    env, data = checkpoint_env(path, task, num_envs=int(episodes), seed=int(seed), **overrides)
    data, model, norm, rw = load_policy(path, env, data)
    n = env.num_envs
    with torch.no_grad():
        env.weights.copy_(rw.weights().to(env.weights.dtype))
    obs, _ = env.reset(seed=int(seed), options={"randomize_clocks": False})
    gen = torch.Generator().manual_seed(int(seed))
    period = envs.control_period(env)
    tracker = EpisodeTracker(n, envs.task_of(env), envs.body_length(env), env.max_steps, period)
    active = torch.ones(n, dtype=torch.bool)
    results = {}
    names = envs.species_names(env)
    cmd_amp, cmd_freq = {s: [] for s in set(names)}, {s: [] for s in set(names)}
    kinds = sorted(set(names))
    species_of = torch.tensor([kinds.index(s) for s in names])
    period_s = period.cpu()
    motion = BodyMotion(n)
    w0 = rw.w0
    actions_seen = actions_nonfinite = actions_clipped = 0
    with torch.no_grad():
        for _ in range(int(env.max_steps.max()) + 2):
            o = {"state": norm(obs["state"].float())}
            if "depth" in obs:
                o["depth"] = obs["depth"]
            action = model.action_mean(o)
            if stochastic:
                std = model.actor_logstd.exp().expand_as(action)
                action = action + std * torch.randn(action.shape, generator=gen, dtype=action.dtype)
            actions_seen += int(active.sum())
            actions_nonfinite += int((~torch.isfinite(action).all(-1) & active).sum())
            actions_clipped += int(((action.abs() > 1.0).any(-1) & active).sum())
            action = action.clamp(-1.0, 1.0)
            if not envs.is_toy(env):
                amp, freq, _ = env.commands(action.double())
                amp, freq = torch.rad2deg(amp).cpu(), freq.cpu()
                for k, s in enumerate(kinds):
                    sel = active & (species_of == k)
                    cmd_amp[s].append(amp[sel].flatten())
                    cmd_freq[s].append(freq[sel].flatten())
                motion.observe(env.sim, active)
            obs, reward, term, trunc, info = env.step(action)
            rec = tracker.step(reward, info["reward_terms"], info["distance_m"],
                               info["collision"], term, trunc)
            if rec is not None:
                first = active[rec["index"]]
                for key, val in rec.items():
                    if key != "index":
                        results.setdefault(key, []).append(val[first])
                results.setdefault("index", []).append(rec["index"][first])
                if not envs.is_toy(env):
                    idx = rec["index"][first]
                    motion.end_episodes(idx, rec["length"][first], period_s[idx])
                active[rec["index"]] = False
            if not bool(active.any()):
                break
    cat = {k: torch.cat(v) for k, v in results.items()}
    ret0 = weighted_reward(cat["terms"], w0)
    ttg = cat["time_to_goal_s"][cat["success"]]
    out = {"checkpoint": str(ckpt.resolve(path)), "task": envs.task_of(env),
           "episodes": int(len(cat["return"])),
           "iteration": int(data["iteration"]), "global_step": int(data["global_step"]), "seed": int(seed),
           "stochastic": bool(stochastic),
           "success_rate": float(cat["success"].double().mean()),
           "collision_rate": float(cat["collision"].double().mean()),
           "termination_rate": float(cat["terminated"].double().mean()),
           "time_to_goal_s": float(ttg.mean()) if len(ttg) else float("nan"),
           "closest_approach_m": _quantiles(cat["closest_m"]),
           "mean_return": float(cat["return"].mean()), "mean_return_initial_weights": float(ret0.mean()),
           "mean_length_steps": float(cat["length"].double().mean()),
           "reward_weights": rw.as_dict(), "kinematics": {},
           "policy_actions": {"count": actions_seen, "nonfinite": actions_nonfinite,
                              "clipped": actions_clipped}}
    if not envs.is_toy(env):
        for sp in env.sim.species:
            if not cmd_amp.get(sp.name):
                continue
            a_m, a_sd = _mean_sd(torch.cat(cmd_amp[sp.name]))
            f_m, f_sd = _mean_sd(torch.cat(cmd_freq[sp.name]))
            st = sp.statistics
            out["kinematics"][sp.name] = {
                "amplitude_mean_deg": a_m, "amplitude_sd_deg": a_sd, "frequency_mean_hz": f_m,
                "frequency_sd_hz": f_sd, "measured_amplitude_mean_deg": st["amplitude_mean_deg"],
                "measured_amplitude_sd_deg": st["amplitude_sd_deg"],
                "measured_frequency_mean_hz": st["frequency_mean_hz"],
                "measured_frequency_sd_hz": st["frequency_sd_hz"]}
            out.setdefault("body_motion", {})[sp.name] = motion.summary(species_of == kinds.index(sp.name))
    out["wall_s"] = time.perf_counter() - t0
    return out
