"""`taichi-insect train | eval | export` (also `python -m taichi_insect.rl.cli ...`).

`add_commands(subparsers)` registers the three commands on the main CLI's subparsers.
With --json a command prints exactly one JSON object on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from taichi_insect.rl.config import TASKS
from taichi_insect.rl.envs import TOY_TASK


def _value(text: str):
    try:
        v = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(v) if isinstance(v, list) else v


def _pairs(items, what) -> dict:
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ValueError(f"--{what} expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip().replace("-", "_")] = _value(v)
    return out


def _finite(x):
    """NaN and infinities become null: strict JSON."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _print(args, result: dict, text: str):
    if args.json:
        print(json.dumps(_finite(result), default=float, allow_nan=False))
    else:
        print(text)


def cmd_train(args) -> int:
    from taichi_insect.rl.ppo_config import PPOConfig
    from taichi_insect.rl.trainer import Trainer

    progress = not args.no_progress
    if args.resume:
        trainer = Trainer.resume(args.resume, progress=progress)
        res = trainer.train(until_iteration=args.until_iteration)
        _print(args, res, f"resumed {args.resume}: iteration {res['iteration']}/{res['num_iterations']}, "
                          f"step {res['global_step']}")
        return 0
    ppo_kw = _pairs(args.ppo, "ppo")
    for name in ("seed", "total_timesteps", "num_steps"):
        if getattr(args, name) is not None:
            ppo_kw[name] = getattr(args, name)
    if args.fixed_weights:
        ppo_kw["learn_reward_weights"] = False
    ppo = PPOConfig().replace(**ppo_kw)
    env_kw = _pairs(args.env, "env")
    if args.num_envs is not None:
        env_kw["num_envs"] = args.num_envs
    if args.task != TOY_TASK:
        if args.species:
            env_kw["species"] = tuple(s.strip() for s in args.species.split(","))
        if args.image_size is not None:
            env_kw["image_size"] = args.image_size
        if args.stage is not None:
            env_kw["stage"] = args.stage
    if args.curriculum:
        from taichi_insect.rl.curriculum import run_ladder

        run_dir = args.run_dir or f"runs/curriculum_s{ppo.seed}"
        tasks = [t.strip() for t in args.levels.split(",")] if args.levels else None
        res = run_ladder(run_dir, ppo, env_kw, tasks, progress=progress, init_from=args.init_from)
        _print(args, res, f"curriculum done: final checkpoint {res['final']}")
        return 0
    species = env_kw.get("species", ("hoverfly",)) if args.task != TOY_TASK else ("point_mass",)
    run_dir = args.run_dir or f"runs/{args.task}_{'+'.join(species)}_s{ppo.seed}"
    if (Path(run_dir) / "checkpoints" / "latest.pt").exists():
        raise ValueError(f"{run_dir} already holds a run; continue it with --resume {run_dir} "
                         f"or choose another --run-dir")
    trainer = Trainer(run_dir, ppo, args.task, env_kw, init_from=args.init_from, progress=progress)
    res = trainer.train(until_iteration=args.until_iteration)
    _print(args, res, f"{run_dir}: iteration {res['iteration']}/{res['num_iterations']}, "
                      f"step {res['global_step']}, {res['wall_s']:.0f} s")
    return 0


def cmd_eval(args) -> int:
    from taichi_insect.rl.evaluate import evaluate

    res = evaluate(args.checkpoint, episodes=args.episodes, seed=args.seed, task=args.task,
                   stochastic=args.stochastic, **_pairs(args.env, "env"))
    text = "\n".join(f"{k:30s} {v}" for k, v in res.items() if not isinstance(v, dict))
    _print(args, res, text)
    return 0


def cmd_export(args) -> int:
    from taichi_insect.rl.export import export

    res = export(args.checkpoint, args.out)
    _print(args, res, "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


def add_commands(subparsers):
    tr = subparsers.add_parser("train", help="train a PPO policy (or --resume a run, or --curriculum)")
    tr.add_argument("--task", default="goal", choices=TASKS + (TOY_TASK,),
                    help=f"task; {TOY_TASK} = the 1-D point-mass stand-in (no physics)")
    tr.add_argument("--species", help="comma-separated species (env i flies species[i %% n])")
    tr.add_argument("--num-envs", type=int)
    tr.add_argument("--total-timesteps", type=int)
    tr.add_argument("--num-steps", type=int, help="rollout length per env")
    tr.add_argument("--seed", type=int)
    tr.add_argument("--image-size", type=int, help="depth image H = W (vision tasks)")
    tr.add_argument("--stage", type=int, choices=(1, 2), help="avoid stage")
    tr.add_argument("--ppo", action="append", metavar="KEY=VALUE", help="any PPOConfig field (JSON value)")
    tr.add_argument("--env", action="append", metavar="KEY=VALUE", help="any EnvConfig field (JSON value)")
    tr.add_argument("--fixed-weights", action="store_true", help="do not learn the Eq 12 reward weights")
    tr.add_argument("--run-dir", help="default runs/<task>_<species>_s<seed>")
    tr.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly")
    tr.add_argument("--init-from", metavar="CHECKPOINT", help="warm start from a checkpoint or run dir")
    tr.add_argument("--curriculum", action="store_true",
                    help="run the beginner -> intermediate -> expert ladder")
    tr.add_argument("--levels", help="curriculum tasks, comma-separated (default goal,track,avoid)")
    tr.add_argument("--until-iteration", type=int, help="stop after this iteration (the run stays resumable)")
    tr.add_argument("--no-progress", action="store_true")
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(func=cmd_train)

    ev = subparsers.add_parser("eval", help="success, collision rate, time to goal, return of a policy")
    ev.add_argument("checkpoint", help="checkpoint file or run directory")
    ev.add_argument("--episodes", type=int, default=64, help="K episodes (one per sub-environment)")
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--task", help="evaluate on another task than the one trained")
    ev.add_argument("--env", action="append", metavar="KEY=VALUE")
    ev.add_argument("--stochastic", action="store_true",
                    help="sample the policy's Gaussian (default: its mean)")
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=cmd_eval)

    ex = subparsers.add_parser("export", help="torch.export program (and ONNX if onnx and onnxscript are "
                                   "installed), normalisation folded in")
    ex.add_argument("checkpoint", help="checkpoint file or run directory")
    ex.add_argument("--out", default="out/export")
    ex.add_argument("--json", action="store_true")
    ex.set_defaults(func=cmd_export)


def main(argv=None) -> int:
    from taichi_insect.errors import DataFileError

    p = argparse.ArgumentParser(prog="taichi-insect", description=__doc__.splitlines()[0])
    add_commands(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (DataFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
