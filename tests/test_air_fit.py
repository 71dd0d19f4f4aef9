"""The turbulence's air fit over the wing (wind/ball_average.py): the factors against an independent
quadrature of the least-squares fit, the fitted sample against a least-squares fit of the field
itself over the ball, the centre sample unchanged, and the env setting each insect's radius."""

import numpy as np
import pytest
import torch

from taichi_insect.wind import build_wind
from taichi_insect.wind.ball_average import ball_fit_factors
from taichi_insect.wind.fourier_modes import modes_velocity

F64 = torch.float64


def quadrature_factors(x: float) -> tuple:
    """(A, B) of the least-squares fit of cos(x t) + sin(x t) over the unit ball, by quadrature: the
    coordinate t along the wavevector has density 3/4 (1 - t^2) on [-1, 1], E[t^2] = 1/5."""
    t = np.linspace(-1.0, 1.0, 200_001)
    w = 0.75 * (1 - t ** 2)
    mean = np.trapezoid(w * np.cos(x * t), t)
    slope = np.trapezoid(w * t * np.sin(x * t), t) / 0.2  # the fit's slope of sin(x t), x B
    return mean, slope / x if x > 0 else 1.0


@pytest.mark.parametrize("x", [1e-6, 0.3, 0.999, 1.0, 1.7, 4.0, 11.0])
def test_the_ball_fit_factors_match_a_quadrature_of_the_fit(x):
    a, b = ball_fit_factors(torch.tensor([x], dtype=F64))
    qa, qb = quadrature_factors(x)
    assert abs(float(a) - qa) < 1e-9 and abs(float(b) - qb) < 1e-9


def test_a_wrong_factor_is_caught_by_the_quadrature():
    """Negative control: the exact centre value (A = 1) is not the ball mean of a wave of kR = 2."""
    assert abs(1.0 - quadrature_factors(2.0)[0]) > 0.3


def drawn(config, n=1):
    field = build_wind(config, n)
    field.redraw(torch.arange(n), torch.arange(n) + 7, torch.zeros(n, dtype=torch.int64))
    return field


def test_the_wing_fit_is_the_least_squares_linear_fit_of_the_field_over_the_ball():
    """The fitted value and gradient equal an ordinary least-squares fit u0 + G r of the field's own
    velocity at 400k points uniform in the ball (to sampling error); the centre's do not."""
    radius, centre = 0.05, torch.tensor([[0.2, -0.1, 0.9]], dtype=F64)
    fitted = drawn({"kind": "turbulence", "air_fit": "wing"})
    exact = drawn({"kind": "turbulence"})
    fitted.set_fit_radius(radius)
    g = np.random.default_rng(3)
    r = g.normal(size=(400_000, 3))
    r *= (g.uniform(size=(len(r), 1)) ** (1 / 3) * radius) / np.linalg.norm(r, axis=1, keepdims=True)
    points = centre[:, None] + torch.as_tensor(r)[None]
    u = (modes_velocity(points, exact.wavevector, exact.cos_amplitude, exact.sin_amplitude)[0]
         + exact.mean_velocity[0]).numpy()
    design = np.c_[np.ones(len(r)), r]
    coef, *_ = np.linalg.lstsq(design, u, rcond=None)  # (4, 3): intercept, then d u_i / d x_j rows
    lsq_value, lsq_gradient = coef[0], coef[1:].T
    time0 = torch.zeros(1, dtype=F64)
    fit, centre_sample = fitted.sample(centre, time0), exact.sample(centre, time0)
    sigma = float(np.std(u - design @ coef))
    tol_value = 6 * sigma / np.sqrt(len(r))
    tol_gradient = 6 * sigma / (radius / np.sqrt(5)) / np.sqrt(len(r))
    assert np.abs(fit.velocity[0].numpy() - lsq_value).max() < tol_value
    assert np.abs(fit.gradient[0].numpy() - lsq_gradient).max() < tol_gradient
    assert np.abs(centre_sample.gradient[0].numpy() - lsq_gradient).max() > 10 * tol_gradient
    # the rate stays the time derivative of the fitted value: -U . grad of the fitted value
    later = fitted.sample(centre, time0 + 1e-6)
    assert torch.allclose((later.velocity - fit.velocity) / 1e-6, fit.rate, atol=1e-4)


def test_at_radius_zero_the_wing_fit_is_the_centre_sample_bit_for_bit():
    a, b = drawn({"kind": "turbulence", "air_fit": "wing"}, 4), drawn({"kind": "turbulence"}, 4)
    x, t = torch.rand(4, 3, dtype=F64), torch.rand(4, dtype=F64)
    sa, sb = a.sample(x, t), b.sample(x, t)
    assert all(torch.equal(p, q) for p, q in zip((sa.velocity, sa.gradient, sa.rate),
                                                 (sb.velocity, sb.gradient, sb.rate)))
    with pytest.raises(ValueError, match="fit radius"):
        a.set_fit_radius(float("nan"))
    with pytest.raises(ValueError, match="air_fit"):
        build_wind({"kind": "turbulence", "air_fit": "span"}, 1)


def test_the_env_fits_each_insects_air_over_its_own_wing(f32):
    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.vector_env import InsectVectorEnv

    wind = {"kind": "sum", "parts": [{"kind": "turbulence", "air_fit": "wing"}, {"kind": "gust"}]}
    cfg = EnvConfig(task="goal", num_envs=4, species=("hoverfly", "morpho"))
    cfg = cfg.replace(simulation={"wind": wind})
    env = InsectVectorEnv(cfg)
    wings = np.array([s.wing_pairs[0].length_m for s in env.sim.species])
    lengths = wings[env.sim.species_id.numpy()]
    assert np.array_equal(env.wind.parts[0].fit_radius_m.numpy(), lengths) and len(set(lengths)) == 2
