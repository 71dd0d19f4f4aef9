"""How much the kernel's first-order air (the wind, its gradient and its rate at the centre of mass)
differs from the air evaluated at every blade element, in a wind field (default: the disturbed
world's default turbulence, docs/wind.md), per species: one control interval of N insects from the
hover trim, both through the float64 reference (physics/reference_coupled.py, `element_air`).

Prints one JSON object: per species, the difference of the interval-mean aerodynamic force over the
weight and of its torque over (weight x body length), median and largest over the insects, and the
same figures for the wind's own effect (the linearised step less the still-air step), so the
linearisation's error reads against what the wind does.

    .venv/bin/python tools/air_linearisation.py [--insects 8] [--wind '{"kind": "turbulence"}']
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from taichi_insect.kernels import layout as L
from taichi_insect.physics import reference_coupled, trim
from taichi_insect.physics.simulator import GRAVITY, Simulator
from taichi_insect.physics.species import species_for_physics
from taichi_insect.rl.env.trim_commands import trim_command
from taichi_insect.wind import build_wind


def exact_air(field, time0):
    """reference_coupled's element_air callable: the field at every point, its rate along the path."""
    def air(points, velocities, t):
        n, k = points.shape[:2]
        u, du = np.zeros((n, k, 3)), np.zeros((n, k, 3))
        for j in range(k):
            s = field.sample(torch.as_tensor(points[:, j]), torch.as_tensor(time0 + t))
            u[:, j] = s.velocity.numpy()
            du[:, j] = s.rate.numpy() + np.einsum("nij,nj->ni", s.gradient.numpy(), velocities[:, j])
        return u, du
    return air


def fields(wind: dict, insects: int, fit_radius_m: float) -> tuple:
    """(the field the linear model is handed, the field itself): the same draws; with air_fit
    "wing" the first fits over a ball of fit_radius_m, the second is sampled exactly per element."""
    exact_wind = dict(wind, air_fit="centre") if wind.get("kind") == "turbulence" else wind
    out = []
    for w in (wind, exact_wind):
        f = build_wind(w, insects)
        f.redraw(torch.arange(insects), torch.arange(insects) + 101, torch.zeros(insects, dtype=torch.int64))
        if getattr(f, "air_fit", "centre") == "wing":
            f.set_fit_radius(fit_radius_m)
        out.append(f)
    return tuple(out)


def measure(name: str, wind: dict, insects: int, physics: str = "v2", fit_radius_factor: float = 1.0) -> dict:
    path = str(species_for_physics(name, physics))
    sim = Simulator([path], np.zeros(insects, int), control_wingbeats=1.0, precision="f64", arch="cpu")
    freq, offset, pitch = trim_command(path, "full", "fourier", physics)
    g = np.random.default_rng(0)
    sim.reset(pitch=np.full(insects, pitch if pitch is not None else sim.species[0].body_pitch_rad),
              frequency=np.full((insects, 2), freq), position=g.uniform(-0.5, 0.5, (insects, 3)),
              phase=np.zeros(insects))
    trim.set_stroke_offset(sim, np.full(insects, offset))
    field, exact_field = fields(wind, insects, fit_radius_factor * sim.species[0].wing_pairs[0].length_m)
    st, wb, diag = sim.numpy_state()
    s = field.sample(torch.as_tensor(st[:, :3]), sim.time)
    rows = np.concatenate([s.velocity.numpy(), s.gradient.numpy().reshape(insects, 9), s.rate.numpy()], 1)
    args = (st, wb, diag, sim.species_id.numpy(), sim.free.numpy(), sim.table)
    kw = dict(external=np.zeros((insects, 6)), variant=sim.variant, model=sim.model_id, gravity=sim.gravity)
    linear = reference_coupled.step(*args, rows, **kw)[2]
    exact = reference_coupled.step(*args, rows, element_air=exact_air(exact_field, sim.time.numpy()), **kw)[2]
    still = reference_coupled.step(*args, np.zeros(3), **kw)[2]
    sp = sim.species[0]
    weight = sp.mass_kg * GRAVITY
    f, t = slice(L.MFX, L.MFZ + 1), slice(L.MTX, L.MTZ + 1)

    def stats(a, b):
        df = np.linalg.norm(a[:, f] - b[:, f], axis=1) / weight
        dt = np.linalg.norm(a[:, t] - b[:, t], axis=1) / (weight * sp.body_length_m)
        return {"force_over_weight": {"median": float(np.median(df)), "max": float(df.max())},
                "torque_over_weight_length": {"median": float(np.median(dt)), "max": float(dt.max())}}

    return {"wing_length_m": sp.wing_pairs[0].length_m, "linearisation_error": stats(linear, exact),
            "wind_effect": stats(linear, still)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--insects", type=int, default=8)
    ap.add_argument("--wind", default='{"kind": "turbulence"}', help="a wind table as JSON (docs/wind.md)")
    ap.add_argument("--species", default="hoverfly,drosophila,bumblebee,morpho")
    ap.add_argument("--fit-radius-factor", type=float, default=1.0,
                    help='with a turbulence of air_fit "wing": the ball radius over the wing length')
    args = ap.parse_args()
    wind = json.loads(args.wind)
    out = {"wind": wind, "insects": args.insects, "fit_radius_factor": args.fit_radius_factor,
           "species": {s: measure(s, wind, args.insects, fit_radius_factor=args.fit_radius_factor)
                       for s in args.species.split(",")}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
