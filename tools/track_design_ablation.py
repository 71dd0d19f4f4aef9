"""The short ablation of the `track` task's design choices (issue 39 item 1): each choice of the
`drosophila-track` preset undone alone, and all of them together (the task as it was before
the issue), each trained for the same short budget and flown on the TRAINING references
(`flydra:train`, every segment once from its beginning: design choices are not selected on the
held-out flights), scored with `eval`'s tracking figures at the preset's 4 body-length bound.

    python tools/track_design_ablation.py RUN_DIR [--steps 500000] [--variants a,b] [--seed 4242]

Resumable: a variant's finished training is not run again (curriculum.run_stages); its scores are
written to RUN_DIR/design_ablation.json after each variant (atomic). Prints the table as markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

OLD_REWARDS = ('env.rewards={"goal": 1.0, "kinematic": 0.02, "dynamics": 1e-4, "balance": 1e-8, '
               '"collision": 1.0, "alive": 1.0, "progress": 0.5}')
"""The rewards of the preset before the issue (Eq 12's terms, alive and progress)."""

VARIANTS = {
    "preset": ((), ()),
    "no_reference_ahead": (("env.task_options.track_observe_ahead=false",), ()),
    "four_wingbeats": (('env.simulation.control_wingbeats={"drosophila": 4.0}',), ()),
    "spawn_at_rest": (("env.task_options.track_spawn_moving=false",), ()),
    "no_bound": (("env.task_options.track_bound_body_lengths=100000",), ()),
    "goal_rewards": ((), (OLD_REWARDS,)),
    "beginnings_only": (("env.task_options.track_start=beginning",), ()),
    "no_hard_share": (("env.task_options.track_hard_share=0.0",), ()),
    "before_the_issue": (("env.task_options.track_hard_share=0.0",
                          "env.task_options.track_observe_ahead=false",
                          'env.simulation.control_wingbeats={"drosophila": 4.0}',
                          "env.task_options.track_spawn_moving=false",
                          "env.task_options.track_bound_body_lengths=100000",
                          "env.task_options.track_start=beginning"), (OLD_REWARDS,)),
}
"""{name: (--set items, --replace items)} over the preset."""


def run(run_dir: Path, steps: int, names, seed: int) -> dict:
    from taichi_insect.atomic import write_json
    from taichi_insect.rl.env.trajectories import real_flight_segments
    from taichi_insect.rl.eval.evaluate import evaluate
    from taichi_insect.rl.recipes import presets
    from taichi_insect.rl.recipes.curriculum import run_stages

    out_path = run_dir / "design_ablation.json"
    out = json.loads(out_path.read_text()) if out_path.exists() else {"variants": {}}
    out.update({"preset": "drosophila-track", "steps": steps, "eval_seed": seed,
                "eval_references": "flydra:train"})
    episodes = len(real_flight_segments("flydra:train"))
    for name in names:
        sets, replaces = VARIANTS[name]
        _, stages = presets.load("drosophila-track", (f"ppo.total_timesteps={steps}", *sets), replaces)
        trained = run_stages(run_dir / name, stages, progress=False)
        ev = evaluate(trained["final"], episodes=episodes, seed=seed, trajectory="flydra:train",
                      task_options={"track_bound_body_lengths": 4.0})
        tr = ev["tracking"]
        out["variants"][name] = {"sets": list(sets), "replaces": list(replaces),
                                 "flown": tr["reference_time_flown_fraction"],
                                 "completed_share": tr["completed_share"],
                                 "error_body_lengths": tr["error_body_lengths"],
                                 "success_rate": ev["success_rate"], "checkpoint": trained["final"]}
        write_json(out_path, out, indent=1)
    return out


def table(out: dict) -> str:
    rows = ["| variant | reference time flown | episodes completed | error median (BL) | error p90 (BL) |",
            "| --- | --- | --- | --- | --- |"]
    for name, v in out["variants"].items():
        e = v["error_body_lengths"]
        rows.append(f"| {name} | {v['flown']:.3f} | {v['completed_share']:.3f} | {e['median']:.2f} "
                    f"| {e['p90']:.2f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--seed", type=int, default=4242, help="eval seed (never a training or selection seed)")
    args = ap.parse_args(argv)
    names = [n for n in args.variants.split(",") if n]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"variant {unknown[0]!r} unknown; allowed: {', '.join(VARIANTS)}")
    out = run(args.run_dir, args.steps, names, args.seed)
    print(table(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
