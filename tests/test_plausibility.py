"""Cheap physical-plausibility checks (the `trim` command's building blocks)."""

import pytest

from taichi_insect import plausibility


def test_hoverfly_trims_inside_its_measured_frequency_range(ti64):
    f, force, weight = plausibility.trim_frequency("hoverfly")
    # Le Roy et al. 2025: 186 +/- 43 Hz; a quasi-steady estimate lands near 190-200 Hz
    assert 186 - 43 <= f <= 186 + 43
    assert force[2] == pytest.approx(weight, rel=5e-3)


def test_no_ascent_without_flapping(ti64):
    v, t = plausibility.glide("hoverfly", seconds=0.2)
    assert t >= 0.2 and v[2] < -0.5


def test_faster_wingbeats_give_more_lift(ti64):
    f_b = 186.0
    lift = [plausibility._mean_lift("hoverfly", f, "full", "fourier")[2] for f in (f_b, 1.1 * f_b)]
    assert lift[1] == pytest.approx(1.21 * lift[0], rel=0.02)  # forces scale with f^2 tethered
