"""`make demo` / `taichi-insect demo`: the main job on built-in defaults, headless.

A swarm of both species (256 insects by default, half hoverflies, half Morphos) in the
`pillars` obstacle scene, each species flown by its shipped policy (`avoid` when shipped,
else `goal`; see taichi_insect/data/policies/README.md). Writes under OUT (default out/demo):
- video.mp4 (H.264) and frames/frame_*.png (25 frames/s, real time, 16 s): a camera that
  follows the swarm, insects drawn 6x enlarged with their last 1.5 s of trail, the goal
  sphere outlined;
- flight.npz and flight.glb: the flight as data and as an animated glTF 2.0 file;
- depth_mosaic.png: the insects' own depth images at the last frame;
- metrics.json: per species the policy, how many reached the goal, collided or are still
  flying, time to goal, and the commanded amplitude and frequency against the species'
  measured ones; wall times.
With `extras`: also wingbeats/ (Eqs 1-2 plots), trim/ (trim checks), aero_fit/ (Table II
analog on the bumblebee CFD data) and fidelity/ (the scale of the flight-fidelity metric on the
real fly and mosquito tracks: table and Fig 14-style pictures; a simulated fly's table is
`taichi-insect ablation`'s), the last two when ../shared is present.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from taichi_insect.atomic import write_json

DEMO_SECONDS = 16.0
"""Long enough for the shipped avoid policies' crossings of `pillars`: measured on the demo's
own swarm (seed 0), the hoverflies reach the goal after 10.0-11.8 s and the Morphos after
12.9-15.0 s, so the 10 s the demo flew before saw 12 of 128 and 0 of 128 arrive."""
DEMO_INSECTS = 256
DEMO_SCENE = "pillars"
DEMO_SEED = 0
FIGURES = Path(__file__).resolve().parents[1] / "data" / "demo_figures.json"
"""The demo's figures as last measured (`tools/record_demo_figures.py` from a run's
metrics.json), with the settings and the policies' sha256 they were measured with;
tests/test_demo_figures.py fails when either changes without the figures being remeasured."""


def run_swarm(out="out/demo", insects=DEMO_INSECTS, seconds=DEMO_SECONDS, scene=DEMO_SCENE, seed=DEMO_SEED,
              width=640,
              height=360,
              insect_scale=6.0, fps=25.0, progress=True) -> dict:
    from taichi_insect.render.render import render_trajectory
    from taichi_insect.rl.eval.policies import demo_policy
    from taichi_insect.rl.eval.swarm import fly_swarm, swarm_trajectory
    from taichi_insect.scenes.scene import load_scene

    policies = {sp: demo_policy(sp) for sp in ("hoverfly", "morpho")}
    missing = [sp for sp, p in policies.items() if p is None]
    if missing:
        raise ValueError(f"no shipped policy for {', '.join(missing)} in taichi_insect/data/policies")
    t0 = time.perf_counter()
    res = fly_swarm(policies, scene=scene, insects=insects, seconds=seconds, seed=seed,
                    frame_period_s=1.0 / fps, progress=progress)
    shapes, traj = swarm_trajectory(res)
    t1 = time.perf_counter()
    rendered = render_trajectory(load_scene(scene), shapes, traj, out, width=width, height=height,
                                 view="swarm_follow", trails=True, trail_s=1.5, goals=True,
                                 insect_scale=insect_scale, camera_resolution=64, progress=progress)
    from taichi_insect.render.gltf import write_glb
    from taichi_insect.render.poses import save_flight

    flight = save_flight(Path(out) / "flight.npz", shapes, traj, scene)
    glb = write_glb(Path(out) / "flight.glb", shapes, traj, load_scene(scene), name=f"swarm in {scene}")
    metrics = dict(res["metrics"])
    metrics.update({"flight": flight, "glb": glb["glb"],
                    "video": rendered["video"], "frames": rendered["n_frames"], "fps": rendered["fps"],
                    "depth_mosaic": rendered["depth_mosaic"], "render_wall_s": time.perf_counter() - t1,
                    "total_wall_s": time.perf_counter() - t0,
                    "display_note": "poses between a species' control steps are interpolated for display"})
    write_json(Path(out) / "metrics.json", metrics)
    return metrics



def run(out="out/demo", insects=DEMO_INSECTS, seconds=DEMO_SECONDS, extras=False, progress=True) -> dict:
    out = Path(out)
    log = lambda msg: print(f"demo: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    log(f"swarm: {insects} insects (hoverfly + morpho) in the pillars scene for {seconds} s")
    summary = {"swarm": run_swarm(out, insects=insects, seconds=seconds, progress=progress)}
    if extras:
        summary.update(run_extras(out))
    log(f"wrote {out / 'metrics.json'}")
    return summary


def run_extras(out, species=("hoverfly", "morpho")) -> dict:
    from taichi_insect import backend
    from taichi_insect.analysis import fidelity
    from taichi_insect.apps.fit_aero_cli import fit_aero
    from taichi_insect.apps.wingbeat_demo import plot_species_wingbeats
    from taichi_insect.errors import DataFileError
    from taichi_insect.physics import plausibility
    from taichi_insect.physics.species import builtin_species_names

    out = Path(out)
    summary = {"wingbeats": plot_species_wingbeats(builtin_species_names(), out / "wingbeats"), "trim": {}}
    backend.ensure(precision="f64")
    for sp in species:
        res = plausibility.run(sp)
        write_json(out / "trim" / f"{sp}.json", res)
        keys = ("trim_frequency_hz", "trim_body_pitch_deg", "pitch_swing_deg", "power_W_kg", "glide_vz_m_s",
                "climb_vz_m_s")
        summary["trim"][sp] = {k: res[k] for k in keys}
    try:
        fit, _, _ = fit_aero("bumblebee-cfd", out / "aero_fit")
        summary["aero_fit"] = {name: {"coefficients": v.get("coefficients"),
                                      "heldout_normalised_error": v.get("test", {}).get("nerr")}
                               for name, v in fit["variants"].items()}
    except Exception as exc:  # ../shared absent: the rest of the demo still runs
        summary["aero_fit"] = {"skipped": str(exc)}
    try:
        summary["fidelity_scale"] = {name: {"sides": v["sides"], "E": v["E"], "errors": v["errors"]}
                                     for name, v in fidelity.scale_report(out / "fidelity").items()}
    except DataFileError as exc:  # ../shared absent
        summary["fidelity_scale"] = {"skipped": str(exc)}
    write_json(out / "extras.json", summary)
    return summary
