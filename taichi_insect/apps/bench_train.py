"""`bench train`: where a PPO training iteration spends its time, next to the bare env's speed.

Per batch size, one warm-up iteration, then `iterations` timed ones of the real trainer on a
throw-away run directory. The time is split by wrapping, on these instances only, the calls
that do the work: physics (`env.sim.advance`), the depth camera (`env.camera.render_pose`),
the policy's forward passes during the rollout (`model.get_action_and_value`,
`model.get_value`), the PPO update and the reward-weight step; what is left of the env's
step is its bookkeeping (rewards, observations, resets), what is left of the iteration the
trainer's (rollout buffers, normalisation, episode tracking). An iteration here is the core
of `Trainer.train`'s loop: rollout, update, reward-weight step (no logging or checkpoints).
In the same run the bare env is stepped with random actions for the same number of steps
(env-steps/s), one rollout's worth after each timed iteration, on the rollout's torch threads.

Any task (`goal`, `avoid`, ...) and species; with `compare`, each size trains the settings of
COMPARE_SETTINGS (before the vision speed work, today's defaults, the defaults with the cheaper
encoder) in turns, in the same process, and reports their SPS ratios (these 2-core machines
drift by tens of percent within minutes: only the figures of one run compare).
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict

import torch

from taichi_insect.progress import track

SIZES = (64, 1024)
VISION_SIZES = (64,)
"""The default sizes of a task with a depth camera (the vision presets train 64-128 envs)."""
BEFORE_SETTINGS = {"ppo": {"threads": 2}}
"""`compare`'s "before": torch on 2 threads in the rollout and the update, what the auto threads
gave a vision run on 2 or more cores before its rollout took 1."""
COMPARE_SETTINGS = {"before": BEFORE_SETTINGS, "after": {},
                    "after_fast_encoder": {"network": {"conv_strides": [4, 2, 1]}}}
"""`compare`'s settings by name: before, the defaults, and the defaults with the opt-in cheaper
depth encoder (networks.FAST_CONV_STRIDES)."""


def _timed(store: dict, key: str, fn, inside: str | None = None):
    """fn, adding its wall time to store[key]; with `inside`, also marks store[inside] while it
    runs, and a call made while another part's mark is set counts for that part only."""
    def wrapper(*args, **kwargs):
        if store["_active"]:  # called from within another timed part (the update's forward passes)
            return fn(*args, **kwargs)
        t0 = time.perf_counter()
        if inside:
            store["_active"] = 1
        try:
            return fn(*args, **kwargs)
        finally:
            if inside:
                store["_active"] = 0
            store[key] += time.perf_counter() - t0
    return wrapper


def train_breakdown(num_envs: int, task: str = "goal", species=("hoverfly",), num_steps: int = 64,
                    iterations: int = 2, seed: int = 0, settings: dict | None = None) -> dict:
    """Seconds per iteration by part, training SPS and the bare env's env-steps/s (one size).
    settings: {"network": {...}, "ppo": {...}} overrides of NetworkConfig and PPOConfig (None: the
    defaults)."""
    from taichi_insect.rl.ppo.networks import NetworkConfig
    from taichi_insect.rl.ppo.ppo_config import PPOConfig
    from taichi_insect.rl.ppo.trainer import Trainer

    settings = settings or {}
    ppo = PPOConfig(total_timesteps=num_envs * num_steps * (iterations + 1), num_steps=num_steps,
                    seed=seed).replace(**settings.get("ppo", {}))
    network = NetworkConfig().replace(**settings.get("network", {}))
    env_cfg = {"num_envs": num_envs, "species": tuple(species), "seed": seed}
    with tempfile.TemporaryDirectory() as run:
        trainer = Trainer(f"{run}/r", ppo, {"task": task, **env_cfg}, network, progress=False)
        env, model = trainer.env, trainer.model
        def iteration():  # the core of Trainer.train's loop (no logging or checkpoints)
            ro = trainer.rollout()
            trainer.update(ro)
            trainer.update_weights(ro["terms"])

        iteration()  # warm-up: compiles, first buffers
        spent = defaultdict(float)
        env.sim.advance = _timed(spent, "physics", env.sim.advance)
        if env.camera is not None:
            env.camera.render_pose = _timed(spent, "camera", env.camera.render_pose)
        env.step = _timed(spent, "env_step", env.step)
        # get_action_and_value calls get_value: marked, so the inner call is not counted twice
        model.get_action_and_value = _timed(spent, "policy_forward", model.get_action_and_value,
                                            inside="policy_forward")
        model.get_value = _timed(spent, "policy_forward", model.get_value, inside="policy_forward")
        trainer.update = _timed(spent, "update", trainer.update, inside="update")
        trainer.update_weights = _timed(spent, "update", trainer.update_weights, inside="update")
        # the bare env on the same machine and process, the same steps with random actions, timed
        # in turns with the training iterations: this machine's speed drifts by tens of percent
        # over a minute, and the turns give both sides the same drift
        gen = torch.Generator().manual_seed(seed)
        actions = [torch.rand((num_envs, env.n_actions), generator=gen) * 2 - 1 for _ in range(8)]
        bare_step = type(env).step.__get__(env)
        bare_threads = trainer.rollout_threads  # the bare env steps as the rollout does
        wall = bare = 0.0
        for _ in range(iterations):
            t0 = time.perf_counter()
            iteration()
            wall += time.perf_counter() - t0
            before = spent["physics"], spent["camera"]  # the bare steps' own are not the iteration's
            if bare_threads and torch.get_num_threads() != bare_threads:
                torch.set_num_threads(bare_threads)
            b0 = time.perf_counter()
            for k in range(num_steps):
                bare_step(actions[k % len(actions)])
            bare += time.perf_counter() - b0
            spent["physics"], spent["camera"] = before
        steps = iterations * num_envs * num_steps
    per_iter = {
        "physics": spent["physics"] / iterations,
        "camera": spent["camera"] / iterations,
        "env_bookkeeping": (spent["env_step"] - spent["physics"] - spent["camera"]) / iterations,
        "policy_forward": spent["policy_forward"] / iterations,
        "update": spent["update"] / iterations,
    }
    per_iter["trainer_bookkeeping"] = wall / iterations - sum(per_iter.values())
    return {"num_envs": num_envs, "num_steps": num_steps, "iterations_timed": iterations,
            "training_sps": steps / wall, "bare_env_steps_per_s": steps / bare,
            "training_over_bare_env": (steps / wall) / (steps / bare),
            "seconds_per_iteration": per_iter,
            "fraction_of_iteration": {k: v / (wall / iterations) for k, v in per_iter.items()}}


def world_size_rows(world_sizes, num_envs: int = 1024, task: str = "goal", species=("hoverfly",),
                    num_steps: int = 64, iterations: int = 3, log=None, progress: bool = False) -> list:
    """Training SPS of the `train` command with the same total envs over 1 or K processes
    (torchrun: num_envs / K per rank), each a fresh subprocess on this machine; the SPS is the
    run's last logged one (every rank's steps over rank 0's wall time, compiles excluded by
    taking the last iteration's running average after a warm-up iteration)."""
    import json
    import os
    import socket
    import subprocess
    import sys

    rows = []
    for k in track(world_sizes, "bench train", enabled=progress, unit="run"):
        if num_envs % k:
            raise ValueError(f"bench train: {num_envs} envs do not split over {k} processes")
        with tempfile.TemporaryDirectory() as run:
            args = ["train", "--task", task, "--species", ",".join(species), "--num-envs", str(num_envs // k),
                    "--num-steps", str(num_steps),
                    "--total-timesteps", str(num_envs * num_steps * iterations),
                    "--ppo", "save_every=1000", "--run-dir", f"{run}/r", "--no-progress", "--json"]
            if k == 1:
                cmd = [sys.executable, "-m", "taichi_insect", *args]
            else:
                with socket.socket() as s:
                    s.bind(("127.0.0.1", 0))
                    port = s.getsockname()[1]
                cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "1", "--nproc-per-node",
                       str(k),
                       "--master-addr", "127.0.0.1", "--master-port", str(port), "-m", "taichi_insect", *args]
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ,
                                                                            "OMP_NUM_THREADS": "1"})
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise RuntimeError(f"bench train --world-size {k}: exited {proc.returncode}: "
                                   f"{proc.stderr[-2000:]}")
            res = json.loads(proc.stdout.strip().splitlines()[-1])
        row = {"world_size": k, "num_envs_total": num_envs, "num_envs_per_rank": num_envs // k,
               "training_sps": res["last"]["charts/SPS"], "iterations": res["iteration"],
               "process_wall_s": wall}
        rows.append(row)
        if log:
            log(f"bench train: world size {k}, {num_envs} envs: {row['training_sps']:.0f} training SPS")
    return rows


def default_sizes(task: str) -> tuple:
    """VISION_SIZES for a task whose env has a depth camera, else SIZES."""
    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.tasks import TASKS

    return VISION_SIZES if task in TASKS and EnvConfig(task=task).vision_on else SIZES


def _median(values: list) -> float:
    v = sorted(values)
    return (v[(len(v) - 1) // 2] + v[len(v) // 2]) / 2


def comparison(rows: list) -> list:
    """Per size, each setting's median training SPS and bare env-steps/s over its rounds, and
    the ratio of its median to the before setting's (the median, because another process on
    these 2 cores can slow one round several times over)."""
    out = []
    for n in dict.fromkeys(r["num_envs"] for r in rows):
        entry = {"num_envs": n}
        for label in COMPARE_SETTINGS:
            rs = [r for r in rows if r["num_envs"] == n and r["setting"] == label]
            entry[label] = {"rounds": len(rs), "training_sps": _median([r["training_sps"] for r in rs]),
                            "bare_env_steps_per_s": _median([r["bare_env_steps_per_s"] for r in rs])}
        for label in COMPARE_SETTINGS:
            entry[label]["over_before"] = entry[label]["training_sps"] / entry["before"]["training_sps"]
        out.append(entry)
    return out


def run(sizes=None, task: str = "goal", species=("hoverfly",), num_steps: int = 64, iterations: int = 3,
        log=None, progress: bool = False, compare: bool = False, rounds: int = 2) -> dict:
    """The breakdown of each size (None: default_sizes(task)); with compare, `rounds` turns of
    each of COMPARE_SETTINGS per size, each row marked with its "setting", and their ratios
    under "comparison"."""
    from taichi_insect import backend

    cfg = backend.ensure(precision="f32")
    sizes = default_sizes(task) if sizes is None else tuple(sizes)
    plan = [(n, label, rnd) for n in sizes for rnd in range(rounds) for label in COMPARE_SETTINGS] \
        if compare else [(n, None, 0) for n in sizes]
    rows = []
    for n, label, rnd in track(plan, "bench train", enabled=progress, unit="run"):
        row = train_breakdown(n, task, tuple(species), num_steps=num_steps, iterations=iterations,
                              settings=COMPARE_SETTINGS[label] if label else None)
        if label:
            row = {"setting": label, "round": rnd, **row}
        rows.append(row)
        if log:
            log(f"bench train {task}: {n} envs{' ' + label if label else ''}: {row['training_sps']:.0f} "
                f"training SPS, bare env {row['bare_env_steps_per_s']:.0f} env-steps/s")
    result = {"benchmark": "train", "task": task, "species": list(species), "arch": cfg.arch,
              "threads": cfg.threads, "rows": rows}
    if compare:
        result["settings"] = COMPARE_SETTINGS
        result["comparison"] = comparison(rows)
    return result
