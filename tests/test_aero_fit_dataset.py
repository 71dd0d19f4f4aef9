"""Fit on the public bumblebee CFD (wingbeat 2), check on wingbeat 3 (skips without ../shared).

Two checks of the issue fail with the model as it stands and are kept as strict xfails
so that they flip the day the model changes: with the Sedov added-mass term at
coefficient 1, `full` (held-out normalised error 0.43) is worse than `qs` (0.34), and its
cycle-mean vertical force is 40 % above the CFD's (1.18 vs 0.845 per wing). The
diagnostic fit with a free added-mass coefficient (C_am about 0.34) reaches 0.23.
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
    assert np.allclose(rows["qs"]["test"]["nerr"], 0.345, atol=0.01)
    assert np.allclose(rows["full"]["test"]["nerr"], 0.43, atol=0.01)
    assert np.allclose(rows["full_am_fitted"]["test"]["nerr"], 0.23, atol=0.01)
    c = rows["full"]["coefficients"]
    assert c["C_Pa"] == pytest.approx(3.12, abs=0.05) and c["C_r"] == pytest.approx(0.49, abs=0.05)
    # left and right wings agree (symmetric case)
    for r in rows.values():
        assert abs(r["test"]["nerr"][0] - r["test"]["nerr"][1]) < 0.01
    # qs: the cycle-mean vertical force is within 10 % of the CFD
    te = rows["qs"]["test"]
    assert np.mean(te["mean_fz_model"]) == pytest.approx(np.mean(te["mean_fz_ref"]), rel=0.10)


@pytest.mark.xfail(strict=True, reason="model finding: added mass at coefficient 1 makes `full` (0.43) "
                   "worse than `qs` (0.34) on held-out wingbeat 3; see module docstring")
def test_full_beats_qs_on_held_out_wingbeat(rows):
    assert max(rows["full"]["test"]["nerr"]) < min(rows["qs"]["test"]["nerr"])


@pytest.mark.xfail(strict=True, reason="model finding: the normal-only added-mass term has a nonzero "
                   "cycle mean (+0.37 in Fz per wing); `full` mean Fz is 1.18 vs CFD 0.845")
def test_full_cycle_mean_vertical_force_within_10_percent(rows):
    te = rows["full"]["test"]
    assert np.mean(te["mean_fz_model"]) == pytest.approx(np.mean(te["mean_fz_ref"]), rel=0.10)
