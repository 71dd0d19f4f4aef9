"""Particle swarm optimisation (Kennedy & Eberhart 1995; constriction constants of Clerc & Kennedy 2002).

Seeded, bounded, and batched: `loss` receives all particles of an iteration at once,
(P, k) -> (P,), so the objective can be one matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PSOResult:
    """best: (k,) best position; best_loss: its loss; history: (iterations,) best loss so far."""

    best: np.ndarray
    best_loss: float
    history: np.ndarray
    evaluations: int


def pso(loss, lo, hi, particles=100, iterations=500, seed=0, inertia=0.7298, c1=1.49618, c2=1.49618,
        init=None) -> PSOResult:
    """Minimise `loss` over the box [lo, hi] (each (k,)).

    Positions start uniform in the box (plus `init`, (k,), as particle 0 when given);
    velocities are clamped to half the box width; a particle leaving the box is put back
    on its face with that velocity component zeroed.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or np.any(hi <= lo):
        raise ValueError("pso: every bound must be finite and every upper bound must exceed its lower bound")
    if int(particles) != particles or particles < 1 or int(iterations) != iterations or iterations < 0:
        raise ValueError(f"pso: particles must be a whole number >= 1 and iterations >= 0, got {particles} "
                         f"and {iterations}")
    particles, iterations = int(particles), int(iterations)
    rng = np.random.default_rng(seed)
    k = len(lo)
    x = lo + rng.random((particles, k)) * (hi - lo)
    if init is not None:
        x[0] = np.clip(init, lo, hi)
    vmax = 0.5 * (hi - lo)
    v = (rng.random((particles, k)) * 2 - 1) * vmax * 0.2
    f = _finite_loss(loss, x, 0)
    pbest, pbest_f = x.copy(), f.copy()
    g = int(np.argmin(f))
    gbest, gbest_f = x[g].copy(), float(f[g])
    history = np.empty(iterations)
    for it in range(iterations):
        r1, r2 = rng.random((particles, k)), rng.random((particles, k))
        v = inertia * v + c1 * r1 * (pbest - x) + c2 * r2 * (gbest - x)
        v = np.clip(v, -vmax, vmax)
        x = x + v
        out = (x < lo) | (x > hi)
        x = np.clip(x, lo, hi)
        v[out] = 0.0
        f = _finite_loss(loss, x, it + 1)
        better = f < pbest_f
        pbest[better], pbest_f[better] = x[better], f[better]
        g = int(np.argmin(pbest_f))
        if pbest_f[g] < gbest_f:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
        history[it] = gbest_f
    return PSOResult(gbest, gbest_f, history, particles * (iterations + 1))


def _finite_loss(loss, x, iteration) -> np.ndarray:
    """loss(x) as a (P,) float array; ValueError when a value is NaN or inf (a swarm cannot rank
    those, so the starting point would come back as the "best" position)."""
    f = np.asarray(loss(x), float)
    if not np.isfinite(f).all():
        raise ValueError(f"pso: the loss is not finite at {int((~np.isfinite(f)).sum())} of {len(f)} "
                         f"particles (iteration {iteration})")
    return f
