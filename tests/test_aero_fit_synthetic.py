"""PSO and least squares recover coefficients from forces the model itself generated (Eq 9)."""

import numpy as np
import pytest

from taichi_insect import frames
from taichi_insect.aero_fit import fit, prescribed
from taichi_insect.aero_fit.dataset import ForceCase, WingRecord, differentiate
from taichi_insect.planform import Planform
from taichi_insect.reference import combine_terms
from taichi_insect.species import load_species

TRUE = {"C_Pa": 3.1, "C_D0": 0.25, "C_r": 0.6}


def synthetic_case(noise=0.0, seed=1):
    """Two wings, non-uniform time steps, forward flight; forces from the model itself."""
    rng = np.random.default_rng(seed)
    t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 798)]))
    ph = 2 * np.pi * t
    angles = np.stack([np.radians(20 + 60 * np.cos(ph)), np.radians(5 * np.sin(2 * ph)),
                       np.radians(10 + 55 * np.sin(ph) + 10 * np.sin(3 * ph))], -1)
    rates, accs = differentiate(t, angles)
    pf = load_species("bumblebee").wing_pairs[0].planform
    pf = Planform(pf.span / pf.length, pf.x_le / pf.length, pf.x_te / pf.length, 1.0)
    n = len(t)
    body = frames.rx(np.zeros(n)) @ frames.ry(np.full(n, -0.4)) @ frames.rz(np.full(n, np.pi))
    wings = [WingRecord(s, angles, rates, accs, np.array([0.3, 0.23 * (1 - 2 * s), 0.23]),
                        np.zeros((n, 3))) for s in (0, 1)]
    case = ForceCase("synthetic", t, np.full(n, np.radians(-37.5)), body, np.array([1.2, 0.0, 0.0]),
                     pf.blade_elements(16), 1.0, wings, (0.0, 1.0), (1.0, 2.0))
    bf, _ = prescribed.case_basis(case)
    for i, w in enumerate(case.wings):  # the forward model through reference.combine_terms
        f = combine_terms(bf[i], TRUE["C_Pa"], TRUE["C_D0"], TRUE["C_r"], 2)
        w.force = f + noise * np.abs(f).max() * rng.standard_normal(f.shape)
    return case, bf


def test_noise_free_recovery_ls_and_pso():
    case, bf = synthetic_case()
    v = fit.VARIANTS["full"]
    prob = fit.LinearProblem(bf, case, v, "train")
    truth = fit.coefficient_vector(v, TRUE)
    c_ls = prob.least_squares()
    assert np.allclose(c_ls, truth, rtol=1e-4, atol=0)
    row = fit.fit_variant(case, bf, bf, v)
    c_pso = np.array([row["coefficients"][k] for k in v.names])
    assert np.allclose(c_pso, truth, rtol=1e-4, atol=0)
    assert row["test"]["nerr"][0] < 1e-6


def test_noisy_pso_within_half_percent_of_least_squares():
    case, bf = synthetic_case(noise=0.05)
    for name in ("qs", "qs_am", "full"):
        row = fit.fit_variant(case, bf, bf, fit.VARIANTS[name], particles=100, iterations=500, seed=3)
        assert row["ls_inside_bounds"]
        assert row["train_mse_pso"] <= row["train_mse_ls"] * 1.005
        assert row["train_mse_pso"] >= row["train_mse_ls"] * (1 - 1e-9)  # LS is the minimum


def test_batched_mse_matches_direct_residuals():
    case, bf = synthetic_case(noise=0.05)
    prob = fit.LinearProblem(bf, case, fit.VARIANTS["full"], "train")
    c = np.random.default_rng(0).uniform([0, 0, -2], [6, 1, 2], (7, 3))
    assert np.allclose(prob.mse(c), prob.mse_direct(c), rtol=1e-10)
    # one sample by hand: Eq 9 = weighted mean over samples and wings of |F - F_ref|^2
    pred = fit.predict(bf, fit.VARIANTS["full"], c[0])
    mask = case.window("train")
    from taichi_insect.aero_fit.dataset import window_weights
    w = window_weights(case.t, mask)
    e = sum((w * ((pred[i] - wg.force) ** 2).sum(1)).sum() for i, wg in enumerate(case.wings))
    assert prob.mse(c[0]) == pytest.approx(e / (2 * w.sum()), rel=1e-10)


def test_pso_is_seeded():
    case, bf = synthetic_case(noise=0.05)
    prob = fit.LinearProblem(bf, case, fit.VARIANTS["full"], "train")
    from taichi_insect.aero_fit.pso import pso
    a = pso(prob.mse, [0, 0, -5], [10, 3, 5], particles=20, iterations=30, seed=5)
    b = pso(prob.mse, [0, 0, -5], [10, 3, 5], particles=20, iterations=30, seed=5)
    assert np.array_equal(a.best, b.best) and np.all(np.diff(a.history) <= 0)


def test_heldout_floor_is_a_bound_on_the_held_out_window():
    """The floor minimises Eq 9 on the held-out window: no coefficients (the training fit's,
    the truth's or a perturbed set) do better there, and noise-free model data has floor 0."""
    case, bf = synthetic_case()
    assert max(fit.heldout_floor(case, bf, bf, fit.VARIANTS["full"])["nerr"]) < 1e-6
    noisy, bfn = synthetic_case(noise=0.2, seed=4)
    v = fit.VARIANTS["full"]
    floor = fit.heldout_floor(noisy, bfn, bfn, v)
    held_out = fit.LinearProblem(bfn, noisy, v, "test")
    c_floor = fit.coefficient_vector(v, floor["coefficients"])
    assert floor["mse"] == pytest.approx(held_out.mse_direct(c_floor), rel=1e-9)
    for c in (fit.coefficient_vector(v, TRUE), fit.LinearProblem(bfn, noisy, v, "train").least_squares(),
              c_floor * 1.01):
        assert held_out.mse_direct(c) >= floor["mse"] * (1 - 1e-12)
    trained = fit.fit_variant(noisy, bfn, bfn, v, particles=20, iterations=50)
    assert all(f <= e + 1e-12 for f, e in zip(trained["heldout_floor"]["nerr"], trained["test"]["nerr"]))
