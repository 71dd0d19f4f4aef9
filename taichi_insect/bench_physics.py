"""Benchmark of the physics step: insect-substeps per second, Taichi vs NumPy reference.

Prints one JSON object. Compile time (first launch) is reported apart from run time.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from taichi_insect import backend
from taichi_insect.kernels import layout as L
from taichi_insect.simulator import Simulator

SIZES = (1, 64, 1024, 4096, 16384, 65536)
REFERENCE_MAX = 4096


def _timed(fn, min_seconds=0.5, max_reps=200):
    reps, start = 0, time.perf_counter()
    while True:
        fn()
        reps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds or reps >= max_reps:
            return elapsed / reps


def run(species="hoverfly", sizes=SIZES, reference_max=REFERENCE_MAX, precision="f32") -> dict:
    cfg = backend.ensure(precision=precision)
    t0 = time.perf_counter()
    warm = Simulator([species], [0])
    warm.advance()
    compile_s = time.perf_counter() - t0
    steps = warm.table.steps(0)
    rows = []
    for n in sizes:
        sim = Simulator([species], np.zeros(n, int))
        g = np.random.default_rng(0)
        sim.reset(phase=g.uniform(0, 1, n), velocity=g.normal(0, 0.1, (n, 3)))
        sim.advance()
        if cfg.arch == "cuda":
            torch.cuda.synchronize()
        t_ti = _timed(sim.advance)
        row = {"n": n, "taichi_s_per_step": t_ti, "taichi_insect_substeps_per_s": n * steps / t_ti,
               "taichi_ns_per_insect_substep": 1e9 * t_ti / (n * steps)}
        if n <= reference_max:
            t_np = _timed(sim.reference_step, min_seconds=0.3, max_reps=3)
            row.update({"numpy_s_per_step": t_np, "numpy_insect_substeps_per_s": n * steps / t_np,
                        "speedup": t_np / t_ti})
        rows.append(row)
    per = {r["n"]: r["taichi_ns_per_insect_substep"] for r in rows}
    flat = [per[n] for n in per if n >= 1024]
    sim = Simulator([species], [0])
    state_bytes = sum(t.element_size() * t[0].numel() for t in
                      (sim.state, sim.wingbeat, sim.diag, sim.species_id, sim.free, sim.time, sim.external))
    return {
        "benchmark": "physics",
        "species": species,
        "arch": cfg.arch,
        "precision": cfg.precision,
        "threads": cfg.threads,
        "substeps_per_step": steps,
        "blade_elements_per_wing": int(sim.table.pair[0, 0, L.N_ELEMS]),
        "compile_and_first_step_s": compile_s,
        "bytes_of_state_per_insect": state_bytes,
        "rows": rows,
        "per_insect_cost_spread_1024_up": (max(flat) / min(flat)) if flat else None,
    }
