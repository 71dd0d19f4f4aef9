"""The Table III analog (Lu et al. Sec. VII-D): one preset trained as model variants with the same
stages, seeds and budget, each flown on held-out real flights and scored by the flight-fidelity
metric (fidelity.py, Eqs 18-20) against those flights.

Variants (VARIANTS, each a set of `--set` overrides of the preset):
- full: the preset as it is (Fourier wingbeat, the full quasi-steady model);
- cosine: without the kinematic model, cosine wingbeats (`env.kinematics = "cosine"`);
- qs: without the unsteady forces, translational lift and drag only (`env.model = "qs"`).
`run_ablation` trains each variant in RUN_DIR/<variant>/ (resumable: finished stages are
skipped), evaluates its last stage with `eval` on `eval_trajectory` (the held-out split; by default
one episode per flight segment, each from its beginning, with `eval`'s tracking figures) and
writes its flights as tracks, computes the error of each metric (seed paper Eq 19) and the score E
(Eq 18) with a bootstrap interval against
the real held-out flights, and writes RUN_DIR/ablation.json, ablation.md and one Fig 14-style
picture per variant. Beside the variants, `reference` (the real flights of the training ids)
is scored against the same held-out flights: what a model that flew exactly as the real flies
do would reach with these sample sizes. The paper reports E = 0.71 for its model (Morpho) against 0.54 for
Chen et al. 2022; its Table III lists the variants' E. Numbers are published as measured.
"""

from __future__ import annotations

from pathlib import Path

from taichi_insect.atomic import write_json, write_text

VARIANTS = {"full": (), "cosine": ("env.kinematics=cosine",), "qs": ("env.model=qs",)}
PAPER = {"E_full_morpho": 0.71, "E_chen_2022": 0.54,
         "source": "Lu et al., Table III and Sec. VII-D (their Morpho data, not public)"}


def run_ablation(preset: str, run_dir, variants=tuple(VARIANTS), overrides=(), eval_trajectory="flydra:test",
                 real="flydra:test", episodes: int | None = None, seed: int = 777,
                 bootstrap_samples: int = 200,
                 progress: bool = True, reference: str | None = "flydra:train") -> dict:
    from taichi_insect.analysis import fidelity
    from taichi_insect.rl.eval.evaluate import evaluate
    from taichi_insect.rl.recipes import presets
    from taichi_insect.rl.recipes.curriculum import run_stages

    if isinstance(bootstrap_samples, bool) or not isinstance(bootstrap_samples, int) or bootstrap_samples < 1:
        raise ValueError(f"--bootstrap must be an integer >= 1 (resamples of E); got {bootstrap_samples!r}")
    root = Path(run_dir)
    rows = {}
    for name in variants:
        if name not in VARIANTS:
            raise ValueError(f"ablation variant {name!r} unknown; allowed: {', '.join(VARIANTS)}")
        _, stages = presets.load(preset, tuple(overrides) + tuple(f"stages.*.{o}" for o in VARIANTS[name]))
        trained = run_stages(root / name, stages, progress=progress)
        tracks = root / name / "eval_tracks.csv"
        if episodes is None:  # each held-out flight segment once, from its beginning (evaluate's order)
            from taichi_insect.rl.env.trajectories import real_flight_segments

            episodes = len(real_flight_segments(eval_trajectory))
        ev = evaluate(trained["final"], episodes=episodes, seed=seed, tracks_out=tracks,
                      trajectory=eval_trajectory, progress=progress)
        result, r, s = fidelity.compare(real, str(tracks), bootstrap_samples=bootstrap_samples, seed=seed,
                                        progress=progress)
        fidelity.write_figure(root / f"fidelity_{name}.png", r, s, result)
        rows[name] = {"overrides": list(VARIANTS[name]), "checkpoint": trained["final"],
                      "E": result["E"], "errors": result["errors"], "bootstrap": result["bootstrap"],
                      "candidate_wall_cut": result["candidate_wall_cut"],
                      "flight_samples": result["flight_samples"], "tracks": result["tracks"],
                      "eval": {k: ev[k] for k in ("success_rate", "termination_rate", "collision_rate",
                                                  "tracking_error_body_lengths", "mean_length_steps")},
                      "tracking": {k: v for k, v in ev.get("tracking", {}).items() if k != "episodes"}}
    out = {"preset": preset, "real": real, "eval_trajectory": eval_trajectory, "eval_seed": seed,
           "episodes": episodes, "variants": rows, "paper": PAPER}
    if reference:
        result, _, _ = fidelity.compare(real, reference, bootstrap_samples=bootstrap_samples, seed=seed,
                                        progress=progress)
        out["reference"] = {"tracks": reference, "E": result["E"], "errors": result["errors"],
                            "bootstrap": result["bootstrap"], "flight_samples": result["flight_samples"],
                            "tracks_count": result["tracks"]}
    write_json(root / "ablation.json", out, indent=1)
    write_text(root / "ablation.md", table(out))
    return out


def table(out: dict) -> str:
    """A markdown table of the variants' score E (seed paper Eq 18) and per-metric errors (Eq 19)."""
    from taichi_insect.analysis.fidelity import table_header, table_row

    rows = out["variants"]
    metrics = sorted({m for r in rows.values() for m in r["errors"]})
    lines = [f"Fidelity against {out['real']} (eval seed {out['eval_seed']}, {out['episodes']} episodes)", "",
             *table_header("candidate", metrics, "eval success")]
    lines += [table_row(name, r["E"], r["bootstrap"], r["errors"], metrics,
                        f"{r['eval']['success_rate']:.3f}") for name, r in rows.items()]
    ref = out.get("reference")
    if ref:
        lines.append(table_row(f"real flights ({ref['tracks']})", ref["E"], ref["bootstrap"], ref["errors"],
                               metrics, "-"))
    lines += ["", f"Paper: E = {PAPER['E_full_morpho']} (its model, Morpho) vs {PAPER['E_chen_2022']} "
              f"(Chen et al. 2022); {PAPER['source']}."]
    return "\n".join(lines) + "\n"

