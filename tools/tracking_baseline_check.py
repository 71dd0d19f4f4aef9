"""The hand-written tracking baseline against the constant trim action, as JSON on stdout.

(a) hover: the fruit fly's `hover` task for 0.4 s (decisions every wingbeat, `extended` actions),
    the RMS distance to the start point over the episode's control steps, per insect;
(b) track: the `track` task on held-out real flights (`flydra:test`, 2 s episodes), scored by the
    eval runner's records (rl/eval/runner.py; the figures `eval` reports: the mean distance over the
    episode's second half, `tracking_error_body_lengths`, its RMS, the success rate) and the time
    each insect flies before its distance to the reference first exceeds 10 mm (an episode that
    ends first, or never drifts, counts its length); and, since most real segments end before the
    2 s episode does (and are then held at their end point), the mean distance over the steps where
    the reference moves, and the largest distance.
Each controller flies the same episodes (the same seed, aligned clocks).

Usage: python tools/tracking_baseline_check.py [--insects 16] [--episodes 64] [--seed 12345]
       [--species drosophila] [--trajectory flydra:test] [--gain NAME=VALUE ...] [--skip-track]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import torch

from taichi_insect.jsonio import dumps
from taichi_insect.rl.baselines import CascadeGains, ConstantTrim, TrackingController
from taichi_insect.rl.baselines.effectiveness import ACTIONS, WRENCH, of_env
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.vector_env import InsectVectorEnv
from taichi_insect.rl.eval.runner import run_first_episodes

DRIFT_M = 0.010
MOVING_M_S = 0.01
"""A reference faster than this moves (the real segments last 0.35 to 1.3 s, most of them less than
the 2 s episode, and are held at their end point after it)."""


def make_env(species: str, task: str, n: int, seed: int, **settings) -> InsectVectorEnv:
    """n insects of one species on a task, deciding every wingbeat with the `extended` actions."""
    cfg = EnvConfig().replace(task=task, species=[species], num_envs=n, seed=seed,
                              action={"term": "extended"}, simulation={"control_wingbeats": {species: 1.0}},
                              **settings)
    return InsectVectorEnv(cfg)


def fly(env, controller, seed: int) -> dict:
    """Fly every insect's first episode: (T, N) distances to the target before each step (NaN once
    the episode is over) and the runner's records."""
    env.reset(seed=seed, options={"randomize_clocks": False})
    if hasattr(controller, "reset"):
        controller.reset()
    rows, speeds = [], []

    def on_step(k, action, flying):
        rows.append(torch.where(flying, env.distance_m().cpu(), torch.nan))
        speeds.append(env.target_velocity().norm(dim=-1).cpu())

    run = run_first_episodes(env, controller, int(env.max_steps.max()) + 2, seed=seed, on_step=on_step)
    return {"distance_m": torch.stack(rows), "reference_speed_m_s": torch.stack(speeds), "run": run}


def quantiles(x: torch.Tensor, scale: float = 1.0) -> dict:
    """10th, 50th, 90th percentiles and the mean of the finite per-insect values x (N,), times
    scale, and how many there are (an episode that ended before its second half has no
    second-half error: NaN, left out, never 0)."""
    x = x.double() * scale
    q = torch.nanquantile(x, torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)).tolist()
    return {"p10": q[0], "median": q[1], "p90": q[2], "mean": float(x.nanmean()),
            "count": int(torch.isfinite(x).sum())}


def hover_figures(flight: dict) -> dict:
    """Per insect: the RMS distance to the start point over the control steps of the episode
    (mm; the distance at t = 0, dt, ..., T - dt) and the last one; episodes that ended early."""
    d = flight["distance_m"]
    rms = torch.sqrt(torch.nanmean(d * d, 0))
    last = d[(~torch.isnan(d)).sum(0).clamp(min=1) - 1, torch.arange(d.shape[1])]
    return {"rms_error_mm": quantiles(rms, 1e3), "final_error_mm": quantiles(last, 1e3),
            "ended_early": int((flight["run"].records["terminated"] & flight["run"].ended).sum())}


def track_figures(env, flight: dict) -> dict:
    """The eval runner's figures of the first episodes; per insect the mean distance while the
    reference moves, the largest distance (mm) and the time to drift (s)."""
    d, run = flight["distance_m"], flight["run"]
    ended = run.ended
    rec = {k: v[ended] for k, v in run.records.items()}
    length_m = env.body_length_m().cpu()[ended]
    period = env.control_period_s().cpu()
    over = (d > DRIFT_M) & ~torch.isnan(d)
    flown = (~torch.isnan(d)).sum(0)
    first = torch.where(over.any(0), over.double().argmax(0), flown.double())
    moving = (flight["reference_speed_m_s"] > MOVING_M_S) & ~torch.isnan(d)
    moving_mean = torch.where(moving, d, 0.0).sum(0) / moving.sum(0).clamp(min=1)
    return {"episodes": int(ended.sum()),
            "tracking_error_body_lengths": quantiles(rec["track_error_m"] / length_m),
            "tracking_error_mm": quantiles(rec["track_error_m"], 1e3),
            "rms_error_body_lengths": quantiles(rec["rms_error_m"] / length_m),
            "success_rate": float(rec["success"].double().mean()),
            "termination_rate": float(rec["terminated"].double().mean()),
            "moving_error_mm": quantiles(moving_mean[moving.any(0)], 1e3),
            "moving_fraction": float(moving.sum() / (~torch.isnan(d)).sum()),
            "max_error_mm": quantiles(torch.nan_to_num(d, nan=0.0).max(0).values, 1e3),
            "time_to_drift_s": quantiles(first * period),
            "never_drifted_fraction": float((~over.any(0)).double().mean()),
            "episode_s": float(env.max_steps.max() * period.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--species", default="drosophila")
    ap.add_argument("--insects", type=int, default=16, help="insects of the hover check")
    ap.add_argument("--episodes", type=int, default=64, help="episodes of the track check")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--trajectory", default="flydra:test")
    ap.add_argument("--gain", action="append", default=[], help="a CascadeGains field, NAME=VALUE")
    ap.add_argument("--skip-track", action="store_true")
    args = ap.parse_args(argv)
    gains = CascadeGains(**{k: float(v) for k, v in (g.split("=", 1) for g in args.gain)})
    t0 = time.perf_counter()
    out = {"species": args.species, "seed": args.seed, "controller": "TrackingController",
           "gains": dataclasses.asdict(gains)}
    hover = make_env(args.species, "hover", args.insects, args.seed,
                     termination={"episode_seconds": {args.species: 0.4}})
    e = of_env(hover)
    out["effectiveness"] = {"actions": ACTIONS, "wrench": WRENCH, "trim_action": e.trim_action,
                            "trim_wrench": e.wrench, "matrix": e.matrix, "weight_N": e.weight_N}
    ctrl = TrackingController(hover, gains)
    out["physical_gains"] = {"position_N_m": float(ctrl.k_p[0]), "position_N_s_m": float(ctrl.c_p[0]),
                             "tilt_N_m_rad": ctrl.k_a[0].tolist(), "tilt_N_m_s_rad": ctrl.c_a[0].tolist()}
    out["hover"] = {"insects": args.insects, "seconds": 0.4,
                    "trim": hover_figures(fly(hover, ConstantTrim(hover), args.seed)),
                    "controller": hover_figures(fly(hover, ctrl, args.seed))}
    if not args.skip_track:
        track = make_env(args.species, "track", args.episodes, args.seed,
                         task_options={"trajectory": args.trajectory})
        trim, ctrl = ConstantTrim(track), TrackingController(track, gains)
        out["track"] = {"trajectory": args.trajectory, "drift_threshold_m": DRIFT_M,
                        "trim": track_figures(track, fly(track, trim, args.seed)),
                        "controller": track_figures(track, fly(track, ctrl, args.seed))}
    out["wall_s"] = time.perf_counter() - t0
    print(dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
