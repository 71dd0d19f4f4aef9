"""`taichi-insect train | eval | export | presets` (also `python -m taichi_insect.apps.rl_cli ...`).

`add_commands(subparsers)` registers the three commands on the main CLI's subparsers.
With --json a command prints exactly one JSON object on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from taichi_insect.rl.env.tasks import TASKS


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
    from taichi_insect.rl.ppo import distributed

    if not distributed.is_main():  # under torchrun, rank 0 alone reports
        return
    if args.json:
        print(json.dumps(_finite(result), default=float, allow_nan=False))
    else:
        print(text)


def _adhoc_preset(args) -> dict:
    """A one-stage (or, with --curriculum, a ladder) preset table from train's flags."""
    env = dict(_pairs(args.env, "env"))
    env["task"] = args.task
    for flag, key in (("num_envs", "num_envs"), ("image_size", "image_size"), ("stage", "stage")):
        if getattr(args, flag) is not None:
            env[key] = getattr(args, flag)
    if args.species:
        env["species"] = [s.strip() for s in args.species.split(",")]
    ppo = dict(_pairs(args.ppo, "ppo"))
    for name in ("seed", "total_timesteps", "num_steps"):
        if getattr(args, name) is not None:
            ppo[name] = getattr(args, name)
    data = {"env": env, "ppo": ppo}
    if args.fixed_weights:
        data["weight_learning"] = {"learn": False}
    if args.curriculum:
        from taichi_insect.rl.env import tasks as task_registry

        levels = [t.strip() for t in args.levels.split(",")] if args.levels else ["goal", "track", "avoid"]
        data["stages"] = [{"name": f"{task_registry.get(t).level}_{t}", "env": {"task": t}} for t in levels]
    else:
        data["stages"] = [{"name": args.task}]
    return data


def cmd_train(args) -> int:
    """Train; under torchrun every rank runs this. A lost rank exits 3 with the message naming it."""
    from taichi_insect.rl.ppo import distributed

    try:
        code = _train(args)
    except distributed.RankFailure as exc:
        print(f"error: {exc}", file=sys.stderr)
        distributed.finish(ok=False)
        return 3
    except BaseException as exc:
        distributed.announce_failure(exc)  # the other ranks quote it
        distributed.finish(ok=False)
        raise
    distributed.finish()
    return code


def _train(args) -> int:
    from taichi_insect.rl.ppo import presets
    from taichi_insect.rl.ppo.curriculum import STAGE_RECORD, resume_stage, run_stages
    from taichi_insect.rl.ppo.trainer import Trainer

    progress = not args.no_progress
    if args.resume and (Path(args.resume) / STAGE_RECORD).exists():  # one stage of a preset's run
        res = resume_stage(args.resume, progress=progress, until_iteration=args.until_iteration)
        _print(args, res, f"resumed stage {args.resume}: " + (res.get("skipped") or
                          f"iteration {res['iteration']}, step {res['global_step']}"))
        return 0
    if args.resume:
        trainer = Trainer.resume(args.resume, progress=progress)
        res = trainer.train(until_iteration=args.until_iteration)
        _print(args, res, f"resumed {args.resume}: iteration {res['iteration']}/{res['num_iterations']}, "
                          f"step {res['global_step']}")
        return 0
    if args.start_stage != 1 and not (args.preset or args.curriculum):
        raise ValueError("--start-stage picks a stage of a --preset (or --curriculum); a run from flags "
                         "has one stage")
    if args.until_iteration is not None and (args.preset or args.curriculum):
        raise ValueError("--until-iteration stops a run from flags or a --resume; a --preset or --curriculum "
                         "runs each stage to its end (shorten one with --set stages.K.ppo.total_timesteps=N)")
    if args.preset:
        _, stages = presets.load(args.preset, args.set or ())
        label = Path(args.preset).stem
    else:
        stages = presets.stages_of(_adhoc_preset(args), "the train command's settings", args.set or ())
        label = None
    if args.dry_run:
        print(json.dumps(_finite({"preset": args.preset, "stages": [s.to_dict() for s in stages]}), indent=2))
        return 0
    seed = stages[0].ppo.seed
    if label is not None:
        run_dir = args.run_dir or f"runs/{label}_s{seed}"
    else:
        species = stages[0].env.get("species", ("hoverfly",))
        run_dir = args.run_dir or f"runs/{args.task}_{'+'.join(species)}_s{seed}"
    if len(stages) == 1 and not args.preset and not args.curriculum:
        if (Path(run_dir) / "checkpoints" / "latest.pt").exists():
            raise ValueError(f"{run_dir} already holds a run; continue it with --resume {run_dir} "
                             f"or choose another --run-dir")
        st = stages[0]
        warm = st.warm_start.replace(init_from=args.init_from) if args.init_from else st.warm_start
        trainer = Trainer(run_dir, st.ppo, st.env, st.network, st.weights, warm, progress=progress)
        res = trainer.train(until_iteration=args.until_iteration)
        _print(args, res, f"{run_dir}: iteration {res['iteration']}/{res['num_iterations']}, "
                          f"step {res['global_step']}, {res['wall_s']:.0f} s")
        return 0
    res = run_stages(run_dir, stages, progress=progress, init_from=args.init_from,
                     start_stage=args.start_stage)
    _print(args, res, f"{len(stages)} stage(s) done: final checkpoint {res['final']}")
    return 0


def cmd_eval(args) -> int:
    from taichi_insect.rl.eval.evaluate import evaluate

    res = evaluate(args.checkpoint, episodes=args.episodes, seed=args.seed, task=args.task,
                   stochastic=args.stochastic, tracks_out=args.tracks_out, **_pairs(args.env, "env"))
    text = "\n".join(f"{k:30s} {v}" for k, v in res.items() if not isinstance(v, dict))
    _print(args, res, text)
    return 0


def cmd_export(args) -> int:
    from taichi_insect.rl.eval.export import export

    res = export(args.checkpoint, args.out)
    _print(args, res, "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


def cmd_ablation(args) -> int:
    from taichi_insect.rl.eval.ablation import run_ablation, table

    res = run_ablation(args.preset, args.run_dir, tuple(v.strip() for v in args.variants.split(",")),
                       tuple(args.set or ()), eval_trajectory=args.eval_trajectory, real=args.real,
                       episodes=args.episodes, seed=args.seed, bootstrap_samples=args.bootstrap,
                       progress=not args.no_progress, reference=args.reference or None)
    _print(args, res, table(res))
    return 0


def add_commands(subparsers):
    tr = subparsers.add_parser("train", help="train a PPO policy: a --preset's stages, one run from flags, "
                                             "--resume a run, or --curriculum")
    tr.add_argument("--preset", metavar="NAME",
                    help="run every stage of data/presets/NAME.toml (or a .toml path) from scratch")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override one setting by dotted key: env.num_envs=128, ppo.learning_rate=1e-4, "
                         "network.init_log_std=-1, stages.2.ppo.total_timesteps=1000000 (JSON value)")
    tr.add_argument("--dry-run", action="store_true", help="print the resolved stages as JSON and stop")
    tr.add_argument("--task", default="goal", help=f"task of a run from flags: {', '.join(TASKS)} (or an env "
                    "registered with taichi_insect.rl.register)")
    tr.add_argument("--species", help="comma-separated species (env i flies species[i %% n])")
    tr.add_argument("--num-envs", type=int)
    tr.add_argument("--total-timesteps", type=int)
    tr.add_argument("--num-steps", type=int, help="rollout length per env")
    tr.add_argument("--seed", type=int)
    tr.add_argument("--image-size", type=int, help="depth image H = W (vision tasks)")
    tr.add_argument("--stage", type=int, choices=(1, 2), help="avoid stage")
    tr.add_argument("--ppo", action="append", metavar="KEY=VALUE", help="any PPOConfig field (JSON value); "
                    "the same as --set ppo.KEY=VALUE")
    tr.add_argument("--env", action="append", metavar="KEY=VALUE", help="any EnvConfig field (JSON value); "
                    "the same as --set env.KEY=VALUE")
    tr.add_argument("--fixed-weights", action="store_true", help="do not learn the Eq 12 reward weights")
    tr.add_argument("--run-dir", help="default runs/<task>_<species>_s<seed>")
    tr.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR exactly (a preset "
                    "stage's folder: to that stage's stop, keeping and selecting its checkpoints)")
    tr.add_argument("--init-from", metavar="CHECKPOINT", help="warm start from a checkpoint or run dir")
    tr.add_argument("--start-stage", type=int, default=1, metavar="K",
                    help="run a preset's stages K.. only, stage K warm-started from --init-from (what "
                         "stages 1..K-1 produce, for example the shipped goal policy)")
    tr.add_argument("--curriculum", action="store_true",
                    help="run the beginner -> intermediate -> expert ladder")
    tr.add_argument("--levels", help="curriculum tasks, comma-separated (default goal,track,avoid)")
    tr.add_argument("--until-iteration", type=int,
                    help="stop a run from flags or a --resume after this iteration (it stays resumable)")
    tr.add_argument("--no-progress", action="store_true")
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(func=cmd_train)

    ev = subparsers.add_parser("eval", help="success, collision rate, time to goal, return of a policy")
    ev.add_argument("checkpoint", help="checkpoint file or run directory")
    ev.add_argument("--episodes", type=int, default=64, help="K episodes (one per sub-environment)")
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--task", help="evaluate on another task than the one trained")
    ev.add_argument("--tracks-out", metavar="CSV",
                    help="write the flights as a track CSV (for fidelity --sim)")
    ev.add_argument("--env", action="append", metavar="KEY=VALUE")
    ev.add_argument("--stochastic", action="store_true",
                    help="sample the policy's Gaussian (default: its mean)")
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=cmd_eval)

    ab = subparsers.add_parser("ablation", help="the Table III analog: a preset trained as model variants, "
                                                "each scored by flight fidelity on held-out real flights")
    ab.add_argument("--preset", default="drosophila-track")
    ab.add_argument("--variants", default="full,cosine,qs", help="comma-separated: full, cosine, qs")
    ab.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a preset setting (all variants)")
    ab.add_argument("--run-dir", default="runs/ablation")
    ab.add_argument("--eval-trajectory", default="flydra:test", help="the track task's references for eval")
    ab.add_argument("--real", default="flydra:test", help="the real flights to score against")
    ab.add_argument("--reference", default="flydra:train",
                    help="real flights scored beside the variants against --real ('' for none)")
    ab.add_argument("--episodes", type=int, default=128)
    ab.add_argument("--seed", type=int, default=777, help="eval seed (never a training seed)")
    ab.add_argument("--bootstrap", type=int, default=200, help="bootstrap resamples of E")
    ab.add_argument("--no-progress", action="store_true")
    ab.add_argument("--json", action="store_true")
    ab.set_defaults(func=cmd_ablation)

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
