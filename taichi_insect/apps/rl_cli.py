"""`taichi-insect train | eval | export | ablation` (also `python -m taichi_insect.apps.rl_cli ...`).

`add_commands(subparsers)` registers the three commands on the main CLI's subparsers.
With --json a command prints exactly one JSON object on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from taichi_insect import jsonio
from taichi_insect.progress import NO_PROGRESS_HELP
from taichi_insect.rl.env.tasks import TASKS


def _value(text: str):
    """A KEY=VALUE pair's value as `--set` parses it (presets.parse_value), lists as tuples."""
    from taichi_insect.rl.recipes.presets import parse_value

    v = parse_value(text)
    return tuple(v) if isinstance(v, list) else v


def _pairs(items, what) -> dict:
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ValueError(f"--{what} expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip().replace("-", "_")] = _value(v)
    return out


def _print(args, result: dict, text: str):
    from taichi_insect.rl.ppo import distributed

    if not distributed.is_main():  # under torchrun, rank 0 alone reports
        return
    if args.json:
        print(jsonio.dumps(result))
    else:
        print(text)


def _adhoc_preset(args) -> dict:
    """A one-stage (or, with --curriculum, a ladder) preset table from train's flags: the --env
    and --ppo pairs (a table value merged over the setting's default table, as `--set` merges),
    then the explicit flags (--num-envs, --seed, ...), which win over the pairs; `--set` items
    apply after both."""
    from taichi_insect.rl.recipes.presets import default_tables, merge_tables

    tables = default_tables()
    data = {"env": {}, "ppo": {}}
    for what in ("env", "ppo"):
        for k, v in _pairs(getattr(args, what, None), what).items():
            default = tables.get(f"{what}.{k}")
            data[what][k] = merge_tables(default, v) if isinstance(v, dict) and default is not None else v
    env, ppo = data["env"], data["ppo"]
    env["task"] = args.task
    for flag, key in (("num_envs", "num_envs"), ("image_size", "image_size"), ("stage", "stage")):
        if getattr(args, flag) is not None:
            env[key] = getattr(args, flag)
    if args.species:
        env["species"] = [s.strip() for s in args.species.split(",")]
    for name in ("seed", "total_timesteps", "num_steps"):
        if getattr(args, name) is not None:
            ppo[name] = getattr(args, name)
    if args.fixed_weights:
        data["weight_learning"] = {"learn": False}
    if args.curriculum:
        from taichi_insect.rl.env import tasks as task_registry

        levels = [t.strip() for t in args.levels.split(",")] if args.levels else ["goal", "track", "avoid"]
        data["stages"] = [{"name": f"{task_registry.get(t).level}_{t}", "env": {"task": t}} for t in levels]
    else:
        data["stages"] = [{"name": args.task}]
    return data


class _Override(argparse.Action):
    """--set / --replace: one list of (kind, KEY=VALUE) in command-line order."""

    def __call__(self, parser, namespace, values, option_string=None):
        items = list(getattr(namespace, self.dest, None) or [])
        items.append(("replace" if option_string == "--replace" else "set", values))
        setattr(namespace, self.dest, items)


def cmd_train(args) -> int:
    """Train; under torchrun every rank runs this. A lost rank exits 3 with the message naming it."""
    from taichi_insect.rl.ppo import distributed

    try:
        code = _train(args)
    except distributed.RankFailure as exc:
        print(f"error: {exc}", file=sys.stderr)
        several = distributed.world_size() > 1
        distributed.finish(ok=False)
        if several:  # end before the interpreter's teardown of torch's threads can abort (end_process)
            distributed.end_process(3)
        return 3
    except BaseException as exc:
        distributed.announce_failure(exc)  # the other ranks quote it
        distributed.finish(ok=False)
        raise
    several = distributed.world_size() > 1
    distributed.finish()
    if several:
        distributed.end_process(code)
    return code


def _train(args) -> int:
    from taichi_insect.rl.ppo.trainer import Trainer
    from taichi_insect.rl.recipes import presets
    from taichi_insect.rl.recipes.curriculum import STAGE_RECORD, resume_stage, run_stages

    progress = not args.no_progress
    if args.resume and (Path(args.resume) / STAGE_RECORD).exists():  # one stage of a preset's run
        res = resume_stage(args.resume, progress=progress, until_iteration=args.until_iteration,
                           allow_species_mismatch=args.allow_species_mismatch)
        _print(args, res, f"resumed stage {args.resume}: " + (res.get("skipped") or
                          f"iteration {res['iteration']}, step {res['global_step']}"))
        return 0
    if args.resume:
        trainer = Trainer.resume(args.resume, progress=progress,
                                 allow_species_mismatch=args.allow_species_mismatch)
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
        if args.env or args.ppo:
            raise ValueError("--env and --ppo belong to a run from flags; with --preset use "
                             "--set env.KEY=VALUE")
        _, stages = presets.load(args.preset, args.overrides or ())
        label = Path(args.preset).stem
    else:
        stages = presets.stages_of(_adhoc_preset(args), "the train command's settings", args.overrides or (),
                                   origin="flags")
        label = None
    if args.dry_run:
        view = {"preset": args.preset, "stages": [{**s.to_dict(), "sources": s.sources} for s in stages]}
        print(jsonio.dumps(view, indent=2))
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
                     start_stage=args.start_stage, on_change=args.on_change,
                     allow_species_mismatch=args.allow_species_mismatch)
    _print(args, res, f"{len(stages)} stage(s) done: final checkpoint {res['final']}")
    return 0


def cmd_eval(args) -> int:
    from taichi_insect.rl.eval.evaluate import evaluate

    recorder = None
    if args.video:
        from taichi_insect.rl.eval.episode_video import EpisodeRecorder, check_options

        check_options(args.video, args.video_width, args.video_height, args.video_fps)
        count = min(3, args.episodes) if args.video_episodes is None else args.video_episodes
        if not 1 <= count <= args.episodes:
            raise ValueError(f"--video-episodes must lie in [1, --episodes = {args.episodes}]; got {count}")
        recorder = EpisodeRecorder(count)
    res = evaluate(args.checkpoint, episodes=args.episodes, seed=args.seed, task=args.task,
                   stochastic=args.stochastic, tracks_out=args.tracks_out, progress=not args.no_progress,
                   allow_species_mismatch=args.allow_species_mismatch, recorder=recorder,
                   controller=args.controller, **_pairs(args.env, "env"))
    if recorder is not None:
        from taichi_insect.rl.eval.episode_video import write_video

        res["video"] = write_video(recorder, args.video, width=args.video_width, height=args.video_height,
                                   fps=args.video_fps, progress=not (args.json or args.no_progress))
    text = "\n".join(f"{k:30s} {v}" for k, v in res.items() if not isinstance(v, dict))
    if "tracking" in res:
        t, e = res["tracking"], res["tracking"]["error_body_lengths"]
        text += (f"\n{'reference time flown':30s} {t['reference_time_flown_fraction']:.3f} of "
                 f"{t['reference_time_s']:.2f} s ({t['episodes_scored']} episodes, "
                 f"{t['completed_share']:.3f} "
                 f"flown to their end)\n{'tracking error (body lengths)':30s} p10 {e['p10']:.2f}, median "
                 f"{e['median']:.2f}, p90 {e['p90']:.2f} over the time flown")
    if recorder is not None:
        v = res["video"]
        text += (f"\n{'video':30s} {v['video']}: {v['episodes']} episode(s), {v['frames']} frames, inset: "
                 f"{v['inset']}")
    _print(args, res, text)
    return 0


def cmd_export(args) -> int:
    from taichi_insect.rl.eval.export import export

    res = export(args.checkpoint, args.out)
    _print(args, res, "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


def cmd_ablation(args) -> int:
    from taichi_insect.rl.recipes.ablation import run_ablation, table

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
    tr.add_argument("--set", action=_Override, dest="overrides", metavar="KEY=VALUE",
                    help="override one setting by dotted key, in every stage (over the stage's own value): "
                         "env.num_envs=128, ppo.learning_rate=1e-4, env.rewards.alive=1 (tables merge); "
                         "stages.2.ppo.total_timesteps=1000000 for one stage (JSON value)")
    tr.add_argument("--replace", action=_Override, dest="overrides", metavar="KEY=VALUE",
                    help="set a table whole instead of merging into it: 'env.rewards={\"goal\": 1.0}'")
    tr.add_argument("--dry-run", action="store_true",
                    help="print the resolved stages as JSON, with where each value came from (sources), "
                         "and stop")
    tr.add_argument("--on-change", choices=("refuse", "continue", "restart"), default="refuse",
                    help="a preset rerun into a --run-dir whose recorded stage settings differ: "
                         "refuse (default, listing the differences), continue (keep the finished stages, "
                         "run the rest with the new settings) or restart (move the old run aside to "
                         "RUN_DIR.replaced-<time> and start anew)")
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
    tr.add_argument("--allow-species-mismatch", action="store_true",
                    help="resume (--resume, or a preset's begun stages) although the species files changed "
                         "since the run began (a warning instead of a refusal)")
    tr.add_argument("--init-from", metavar="CHECKPOINT", help="warm start from a checkpoint or run dir")
    tr.add_argument("--start-stage", type=int, default=1, metavar="K",
                    help="run a preset's stages K.. only, stage K warm-started from --init-from (what "
                         "stages 1..K-1 produce, for example the shipped goal policy)")
    tr.add_argument("--curriculum", action="store_true",
                    help="run the beginner -> intermediate -> expert ladder")
    tr.add_argument("--levels", help="curriculum tasks, comma-separated (default goal,track,avoid)")
    tr.add_argument("--until-iteration", type=int,
                    help="stop a run from flags or a --resume after this iteration (it stays resumable)")
    tr.add_argument("--no-progress", action="store_true",
                    help="no progress bar and no per-iteration log (without a terminal on stderr the bar is "
                         "off anyway and each iteration logs one line: stage, steps, SPS, return, success)")
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(func=cmd_train)

    ev = subparsers.add_parser("eval", help="success, collision rate, time to goal, return of a policy")
    ev.add_argument("checkpoint", help="checkpoint file or run directory")
    ev.add_argument("--episodes", type=int, default=64, help="K episodes (one per sub-environment)")
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--task", help="evaluate on another task than the one trained")
    ev.add_argument("--tracks-out", metavar="CSV",
                    help="write the flights as a track CSV (for fidelity --candidate); on the track task "
                         "also CSV's .reference.csv, the references the episodes followed")
    ev.add_argument("--controller", choices=("tracking", "hold", "trim"),
                    help="fly a non-learned baseline in the checkpoint's env instead of its policy "
                         "(tracking: the hand-written cascade, rl/baselines; hold: the cascade holding "
                         "the reference heading too, for recover; trim: the constant trim)")
    ev.add_argument("--env", action="append", metavar="KEY=VALUE")
    ev.add_argument("--stochastic", action="store_true",
                    help="sample the policy's Gaussian (default: its mean)")
    ev.add_argument("--allow-species-mismatch", action="store_true",
                    help="fly the policy on species (or species files) other than the ones it was trained "
                         "on, with a warning; without it such an eval is refused")
    ev.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)
    ev.add_argument("--video", metavar="MP4", help="also write a video of the first --video-episodes "
                    "episodes, one after another, the insect's depth view inset (the figures do not change)")
    ev.add_argument("--video-episodes", type=int, default=None, metavar="N",
                    help="episodes in the video (default 3, or --episodes when fewer)")
    ev.add_argument("--video-width", type=int, default=640)
    ev.add_argument("--video-height", type=int, default=360)
    ev.add_argument("--video-fps", type=float, default=30.0, help="frames per second of simulated time")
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
    ab.add_argument("--episodes", type=int, default=None,
                    help="eval episodes per variant (default: one per held-out flight segment)")
    ab.add_argument("--seed", type=int, default=777, help="eval seed (never a training seed)")
    ab.add_argument("--bootstrap", type=int, default=200, help="bootstrap resamples of E")
    ab.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)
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
    from taichi_insect.apps.cli import parse_args

    args = parse_args(p, argv)
    try:
        return int(args.func(args) or 0)
    except (DataFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
