"""Fit on the public bumblebee CFD (wingbeat 2), check on wingbeat 3 (skips without ../shared).

With the wing outline in WABBIT's convention (planform.py) and the rotational force
rho V Gamma along the normal (kernels/aero.py), `full` (held-out normalised error 0.35)
beats `qs` (0.49). One check of the issue still fails and is kept as a strict xfail so
that it flips the day the model changes: with the Sedov added-mass term at coefficient 1,
the cycle-mean vertical force of `full` is 27 % above the CFD's (1.07 vs 0.845 per wing;
the normal-only added-mass term alone has a cycle mean of +0.28 per wing). The
diagnostic fit with a free added-mass coefficient (C_am about 0.42) reaches 0.23.
"""

import numpy as np
import pytest

from taichi_insect.aero_fit import dataset, fit, prescribed


@pytest.fixture(scope="module")
def rows(cfd_dir):
    case = dataset.load_wabbit_case(cfd_dir, n_elements=24)
    bf, bm = prescribed.case_basis(case)
    return fit.fit_all(case, bf, bm, particles=100, iterations=500, seed=0)


def test_pso_reaches_least_squares_on_the_cfd(rows):
    for name in ("qs", "qs_am", "full", "full_am_fitted"):
        r = rows[name]
        assert r["ls_inside_bounds"]
        assert r["train_mse_pso"] <= 1.005 * r["train_mse_ls"]


def test_fitted_numbers_as_reported(rows):
    """Regression guard on the Table II analog (see the module docstring)."""
    assert np.allclose(rows["qs"]["test"]["nerr"], 0.486, atol=0.01)
    assert np.allclose(rows["full"]["test"]["nerr"], 0.35, atol=0.01)
    assert np.allclose(rows["full_am_fitted"]["test"]["nerr"], 0.233, atol=0.01)
    c = rows["full"]["coefficients"]
    assert c["C_Pa"] == pytest.approx(2.28, abs=0.05) and c["C_r"] == pytest.approx(0.85, abs=0.05)
    # left and right wings agree (symmetric case)
    for r in rows.values():
        assert abs(r["test"]["nerr"][0] - r["test"]["nerr"][1]) < 0.01
    # qs: the cycle-mean vertical force is 12 % above the CFD's
    te = rows["qs"]["test"]
    assert np.mean(te["mean_fz_model"]) / np.mean(te["mean_fz_ref"]) == pytest.approx(1.12, abs=0.02)


def test_the_misfit_is_the_model_form_not_the_fit(rows):
    """Every variant's held-out error is within 2 % of its floor (the best any coefficients
    of that form reach on wingbeat 3), so no better fit can help. Recorded finding: the
    floor of `full` (the seed paper's form) is 0.35 per wing, above the issue's 0.20 target;
    even with the added-mass coefficient free it is 0.23."""
    for name in ("qs", "qs_am", "full", "full_am_fitted"):
        r = rows[name]
        for floor, err in zip(r["heldout_floor"]["nerr"], r["test"]["nerr"]):
            assert floor <= err + 1e-12 and err <= 1.02 * floor, name
    assert min(rows["full"]["heldout_floor"]["nerr"]) > 0.30
    assert min(rows["full_am_fitted"]["heldout_floor"]["nerr"]) > 0.20


def test_full_beats_qs_on_held_out_wingbeat(rows):
    assert max(rows["full"]["test"]["nerr"]) < min(rows["qs"]["test"]["nerr"])


@pytest.mark.xfail(strict=True, reason="model finding: the normal-only added-mass term has a nonzero "
                   "cycle mean (+0.28 in Fz per wing); `full` mean Fz is 1.07 vs CFD 0.845")
def test_full_cycle_mean_vertical_force_within_10_percent(rows):
    te = rows["full"]["test"]
    assert np.mean(te["mean_fz_model"]) == pytest.approx(np.mean(te["mean_fz_ref"]), rel=0.10)
