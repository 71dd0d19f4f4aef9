"""The wind fields (taichi_insect.wind): the turbulence's statistics against the von Karman model
(variance, 1-D spectrum, integral length scale, zero divergence), every field's analytic gradient
and rate against finite differences, determinism of the counter-based draws, the gust's 1-cosine
profile, the vortex street's period, far field, circulation and self-induced speed (Lamb 1932,
Hydrodynamics, art. 156), and build_wind's refusals.

Statistical checks compare an estimate with the model within 4 standard errors, the standard error
taken from the spread over independent realisations (insects); each has a negative control (the
same statistic against a wrong model must be rejected), so the check can fail.
"""

import math

import pytest
import torch

from taichi_insect.wind import build_wind
from taichi_insect.wind import von_karman_spectrum as vk
from taichi_insect.wind.counter_random import uniforms
from taichi_insect.wind.fourier_modes import modes_velocity
from taichi_insect.wind.lamb_oseen import lamb_oseen

F64 = torch.float64
Z_LIMIT = 4.0
"""Sampling tolerance in standard errors: a false alarm rate of ~6e-5 per Gaussian comparison."""

CONFIGS = {
    "uniform": {"kind": "uniform", "speed_m_s": 0.7, "direction": "random_horizontal"},
    "gust": {"kind": "gust", "amplitude_m_s": 0.8, "direction": [0.3, 0.2, 1.0], "length_m": 0.15,
             "mean_m_s": [0.4, 0.1, 0.0], "start_time_s": [0.0, 0.2]},
    "turbulence": {"kind": "turbulence"},
    "vortex_street": {"kind": "vortex_street", "direction": [0.8, 0.6, 0.0], "cylinder_xy_m": [0.1, -0.2]},
    "sum": {"kind": "sum", "parts": [{"kind": "turbulence", "modes": 16}, {"kind": "gust"}]},
}


def keys(n, seed0=100, episode=3):
    return torch.arange(n), torch.arange(n) + seed0, torch.full((n,), episode)


def probe_uniforms(n, columns, stream):
    """(n, columns) float64 uniforms for probe points, counter-based like the fields' own draws
    (seed = row, episode 0, a stream of the test's own) rather than from a global RNG."""
    row = torch.arange(n)
    return uniforms(row, torch.zeros_like(row), 10_000 + stream, columns)


# ---------------------------------------------------------------- the spectrum model


def test_spectrum_model_integrals_and_untruncated_closed_form():
    """The solved shape length gives L11 = length_scale_m by an independent (linear-grid) quadrature;
    int E dk = 3/2 sigma^2 and int E11 dk1 = sigma^2; far above the cutoff E11 is the classic
    (2 sigma^2 L / pi) (1 + (1.339 k L)^2)^(-5/6) (MIL-HDBK-1797's von Karman longitudinal form)."""
    sigma, length, k_max = 0.15, 0.1, 2 * math.pi / 0.02
    shape = vk.solve_shape_length(length, k_max)
    k = torch.linspace(1e-6, k_max, 400001, dtype=F64)
    e = vk.energy_spectrum(k, sigma, shape, k_max)
    assert torch.trapezoid(e, k).item() == pytest.approx(1.5 * sigma**2, rel=1e-4)
    l11 = 0.75 * math.pi * torch.trapezoid(e / k, k) / torch.trapezoid(e, k)
    assert l11.item() == pytest.approx(length, rel=1e-4)
    k1 = torch.linspace(0.0, k_max, 3001, dtype=F64)
    assert torch.trapezoid(vk.longitudinal_spectrum(k1, sigma, shape, k_max), k1).item() == pytest.approx(
        sigma**2, rel=1e-3)
    free = length / vk.UNTRUNCATED_L11_PER_SHAPE_LENGTH
    probe = torch.tensor([0.0, 3.0, 10.0, 30.0, 100.0], dtype=F64)
    closed = 2 * sigma**2 * length / math.pi / (1 + (1.339 * probe * length) ** 2) ** (5 / 6)
    torch.testing.assert_close(vk.longitudinal_spectrum(probe, sigma, free, 1e8), closed, rtol=2e-3, atol=0)


# ---------------------------------------------------------------- turbulence statistics


def test_turbulence_variance_per_component_is_sigma_squared():
    n, times = 1024, 8
    field = build_wind({"kind": "turbulence"}, n)
    field.redraw(*keys(n))
    squares = []
    for t in range(times):  # 2 s apart: the frozen pattern moves 1 m = 10 L between samples
        sample = field.sample(torch.zeros(n, 3, dtype=F64), torch.full((n,), 2.0 * t, dtype=F64))
        squares.append((sample.velocity - field.mean_velocity) ** 2)
    per_insect = torch.stack(squares).mean(0)  # (n, 3): independent realisations
    estimate = per_insect.mean(0)
    error = per_insect.std(0) / math.sqrt(n)
    z = (estimate - field.sigma_m_s**2) / error
    assert torch.all(z.abs() < Z_LIMIT), (estimate, field.sigma_m_s**2, z)
    wrong = (estimate - (1.1 * field.sigma_m_s) ** 2) / error  # a 10 % wrong sigma is rejected
    assert torch.any(wrong.abs() > Z_LIMIT)


@pytest.fixture(scope="module")
def line_statistics():
    """Longitudinal spectra and integral scales of 3 x 384 lines (u_i along axis i, 2048 points
    5 mm apart) through 384 realisations: per line the Hann-windowed periodogram, one-sided in
    rad/m, and int_0^0.6m R11 dr / sigma^2 (R11 by the unbiased circular autocorrelation)."""
    n, points, dx = 384, 2048, 0.005
    field = build_wind({"kind": "turbulence"}, n)
    field.redraw(*keys(n, seed0=5000, episode=11))
    s = torch.arange(points, dtype=F64) * dx
    window = torch.hann_window(points, periodic=False, dtype=F64)
    spectra, scales = [], []
    for axis in range(3):
        for chunk in range(0, n, 32):
            part = slice(chunk, chunk + 32)
            line = torch.zeros(32, points, 3, dtype=F64)
            line[:, :, axis] = s
            u = modes_velocity(line, field.wavevector[part], field.cos_amplitude[part],
                               field.sin_amplitude[part])[..., axis]
            spectra.append(dx * torch.fft.rfft(u * window).abs() ** 2 / (math.pi * (window**2).sum()))
            padded = torch.fft.rfft(u, n=2 * points)
            overlap = points - torch.arange(points)
            acf = torch.fft.irfft(padded.abs() ** 2, n=2 * points)[:, :points] / overlap
            reach = int(round(0.6 / dx))
            scales.append(torch.trapezoid(acf[:, :reach + 1], dx=dx) / field.sigma_m_s**2)
    k1 = torch.arange(points // 2 + 1, dtype=F64) * 2 * math.pi / (points * dx)
    return field, k1, torch.cat(spectra), torch.cat(scales)


def band_z_scores(k1, spectra, model):
    """z-scores of the band means of the periodograms against the model's, 8 bands 3..150 rad/m."""
    edges = torch.logspace(math.log10(3.0), math.log10(150.0), 9, dtype=F64)
    z = []
    for low, high in zip(edges[:-1], edges[1:]):
        band = (k1 >= low) & (k1 < high)
        per_line = spectra[:, band].mean(1)
        z.append((per_line.mean() - model[band].mean()) / (per_line.std() / math.sqrt(len(per_line))))
    return torch.stack(z)


def test_turbulence_longitudinal_spectrum_matches_e11(line_statistics):
    """E11(k1) = int_{k1} E(k)/k (1 - k1^2/k^2) dk (Pope 2000, Turbulent Flows, ch. 6) in every band;
    the bands lie where the Hann window's leakage is below the sampling error (E11 smooth over dk)."""
    field, k1, spectra, _ = line_statistics
    k_max = 2 * math.pi / 0.02  # the default min_wavelength_m
    shape = vk.solve_shape_length(0.1, k_max)  # the default length_scale_m
    model = vk.longitudinal_spectrum(k1, 0.3 * 0.5, shape, k_max)  # sigma = intensity * mean speed
    z = band_z_scores(k1, spectra, model)
    assert torch.all(z.abs() < Z_LIMIT), z
    wrong = vk.longitudinal_spectrum(k1, 0.15, vk.solve_shape_length(0.13, k_max), k_max)
    assert torch.any(band_z_scores(k1, spectra, wrong).abs() > Z_LIMIT)


def test_turbulence_integral_length_scale(line_statistics):
    """int_0^0.6m f(r) dr = L11 = 0.1 m, the default (f decays as exp(-r / l), l = 0.117 m: the tail
    beyond 0.6 m is ~4e-3 L, below the sampling error)."""
    _, _, _, scales = line_statistics
    error = scales.std() / math.sqrt(len(scales))
    assert abs(scales.mean() - 0.1) < Z_LIMIT * error, (scales.mean(), error)
    assert abs(scales.mean() - 0.115) > Z_LIMIT * error


def test_turbulence_divergence_is_zero_to_rounding():
    n = 256
    field = build_wind({"kind": "turbulence", "modes": 32}, n)
    sample = field.sample(probe_uniforms(n, 3, 1),
                          torch.linspace(0, 3, n, dtype=F64))
    scale = sample.gradient.abs().amax(dim=(1, 2))
    trace = sample.gradient.diagonal(dim1=1, dim2=2).sum(-1)
    assert torch.all(trace.abs() <= 1e-13 * 32 * scale + 1e-300)


# ---------------------------------------------------------------- every field: gradient and rate


def probe_points(kind, n):
    """(positions (n, 3) m, times (n,) s) inside the interesting part of each field: the gust
    passing (xi well inside (0, L)), the street's full-strength vortices, near one centre too."""
    u = probe_uniforms(n, 7, 7)
    position = 0.2 * u[:, :3]
    time = 0.3 + 0.2 * u[:, 3]
    if kind == "vortex_street":
        field = build_wind(CONFIGS[kind], n)
        e = torch.tensor([0.8, 0.6], dtype=F64)
        lateral = torch.tensor([-0.6, 0.8], dtype=F64)
        along = (2.0 + 4.0 * u[:, 4]) * field.spacing_m
        across = (u[:, 5] - 0.5) * 2.0 * field.row_distance_m
        position[:, :2] = field.cylinder_xy + along[:, None] * e + across[:, None] * lateral
        centres, _, _ = field.vortices(time)
        position[0, :2] = centres[0, 3] + 1e-5  # inside the core's series branch
    if kind in ("gust", "sum"):
        position[:, 0] = 0.0  # the default gusts reach x = 0 at the start time plus xi / |c|
        time = 0.25 + 0.1 * u[:, 6]
    return position, time


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_analytic_gradient_and_rate_match_central_differences(kind):
    """Central differences, step h = 1e-6 m and 1e-6 s: truncation (k h)^2 / 6 < 1e-7 of the
    gradient for the shortest wave (k_max = 314 rad/m) and the cores (r_c = 5 mm); rounding
    1e-16 |u| / h ~ 1e-10 1/s; tolerance 1e-6 of the largest gradient plus 1e-8."""
    n = 24
    field = build_wind(CONFIGS[kind], n)
    field.redraw(*keys(n))
    position, time = probe_points(kind, n)
    sample = field.sample(position, time)
    h = 1e-6
    columns = []
    for j in range(3):
        step = torch.zeros(3, dtype=F64)
        step[j] = h
        columns.append((field.sample(position + step, time).velocity
                        - field.sample(position - step, time).velocity) / (2 * h))
    numeric_gradient = torch.stack(columns, dim=-1)
    later, earlier = field.sample(position, time + h), field.sample(position, time - h)
    numeric_rate = (later.velocity - earlier.velocity) / (2 * h)
    scale = sample.gradient.abs().max().item() + sample.rate.abs().max().item()
    if kind != "uniform":
        assert scale > 0.1, "the probe points must see a nonzero gradient"
    torch.testing.assert_close(sample.gradient, numeric_gradient, rtol=0, atol=1e-6 * scale + 1e-8)
    torch.testing.assert_close(sample.rate, numeric_rate, rtol=0, atol=1e-6 * scale + 1e-8)


def test_frozen_fields_rate_is_minus_convection_dot_gradient():
    n = 16
    for config, convection in (({"kind": "turbulence"}, None),
                               (CONFIGS["gust"], torch.tensor([0.4, 0.1, 0.0], dtype=F64))):
        field = build_wind(config, n)
        position, time = probe_points("gust", n)
        sample = field.sample(position, time)
        c = field.mean_velocity if convection is None else convection.expand(n, 3)
        torch.testing.assert_close(sample.rate, -torch.einsum("nij,nj->ni", sample.gradient, c))


# ---------------------------------------------------------------- determinism and state


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_draws_depend_on_seed_and_episode_only(kind):
    small, large = build_wind(CONFIGS[kind], 4), build_wind(CONFIGS[kind], 64)
    twin = build_wind(CONFIGS[kind], 4)
    small.redraw(*keys(4))
    twin.redraw(*keys(4))
    large.redraw(*keys(64))
    position, time = probe_points(kind, 64)
    for name, value in small.state_dict().items():
        assert torch.equal(value, twin.state_dict()[name])
        assert torch.equal(value, large.state_dict()[name][:4])
    first = position[:4], time[:4]
    assert torch.equal(small.sample(*first).velocity, large.sample(position, time).velocity[:4])
    before = small.state_dict()
    small.redraw(torch.tensor([3]), torch.tensor([999]), torch.tensor([5]))
    after = small.state_dict()
    randomised = False
    for name in before:
        assert torch.equal(before[name][:3], after[name][:3]), name
        randomised |= not torch.equal(before[name][3], after[name][3])
    assert randomised or kind == "uniform" and "velocity_m_s" in CONFIGS[kind]
    twin.load_state_dict(after)
    assert torch.equal(twin.sample(*first).velocity, small.sample(*first).velocity)


def test_sum_parts_draw_independent_numbers():
    field = build_wind({"kind": "sum", "parts": [{"kind": "turbulence"}, {"kind": "turbulence"}]}, 2)
    first, second = field.parts
    assert not torch.equal(first.wavevector, second.wavevector)
    assert not torch.equal(first.mean_velocity, second.mean_velocity)


# ---------------------------------------------------------------- the gust


def test_gust_is_one_minus_cosine_peaking_at_the_amplitude():
    """At a point d downstream of the origin plane the gust's excess over the mean is zero until
    t_s + d/c, rises and falls symmetrically through A/2 at the quarter points to A at the middle,
    is zero again after the gust's length has passed, and its time integral is A L / (2 c)."""
    amplitude, length, speed, d = 0.8, 0.15, 0.5, 0.07
    config = {"kind": "gust", "amplitude_m_s": amplitude, "length_m": length, "direction": [0, 1, 0],
              "mean_m_s": [speed, 0.0, 0.0], "start_time_s": [0.1, 0.4]}
    start = build_wind(config, 1).start_time_s[0].item()
    assert 0.1 <= start <= 0.4
    arrival, passage = start + d / speed, length / speed
    steps = 4000
    time = arrival + torch.linspace(-0.5, 1.5, 2 * steps + 1, dtype=F64) * passage
    field = build_wind({**config, "start_time_s": [start, start]}, len(time))
    position = torch.tensor([[d, 0.3, -0.1]], dtype=F64).expand(len(time), 3)
    velocity = field.sample(position, time).velocity
    torch.testing.assert_close(velocity[:, 0], torch.full_like(time, speed))
    excess = velocity[:, 1]
    inside = (time >= arrival) & (time <= arrival + passage)
    assert torch.all(excess[~inside] == 0.0)
    peak = int(torch.argmax(excess))
    assert excess[peak].item() == pytest.approx(amplitude, rel=1e-12)
    assert time[peak].item() == pytest.approx(arrival + passage / 2, abs=passage / steps)
    quarters = build_wind({**config, "start_time_s": [start, start]}, 2).sample(
        position[:2], arrival + torch.tensor([0.25, 0.75], dtype=F64) * passage).velocity[:, 1]
    torch.testing.assert_close(quarters, torch.full((2,), amplitude / 2, dtype=F64))
    torch.testing.assert_close(excess, excess.flip(0), atol=1e-12, rtol=0)  # symmetric about the middle
    assert torch.trapezoid(excess, time).item() == pytest.approx(amplitude * length / (2 * speed), rel=1e-6)


# ---------------------------------------------------------------- the vortex street


def street(n=1, **extra):
    return build_wind({"kind": "vortex_street", "random_phase": False, **extra}, n)


def test_vortex_street_repeats_with_the_shedding_period():
    n = 64
    field = build_wind({"kind": "vortex_street"}, n)
    field.redraw(*keys(n))
    u = probe_uniforms(n, 3, 3)
    position = torch.zeros(n, 3, dtype=F64)
    position[:, 0] = u[:, 0] * 8 * field.spacing_m
    position[:, 1] = (u[:, 1] - 0.5) * 4 * field.row_distance_m
    time = u[:, 2]
    period = 1.0 / field.frequency_hz
    assert field.frequency_hz == pytest.approx(0.2 * 1.0 / 0.025)
    now, later = field.sample(position, time), field.sample(position, time + 3 * period)
    torch.testing.assert_close(later.velocity, now.velocity, atol=1e-12, rtol=0)
    torch.testing.assert_close(later.gradient, now.gradient, atol=1e-9, rtol=0)
    half = field.sample(position, time + 0.37 * period).velocity
    assert (half - now.velocity).abs().max() > 0.01  # not trivially constant


def test_vortex_street_tends_to_the_free_stream_far_away():
    """|u - U| is below sum |Gamma_j| / (2 pi r_j) (a Lamb-Oseen vortex induces less than a point
    vortex) and, the rows' circulations cancelling, falls like a dipole's, as 1/d^2, upstream and
    to the side: from 1 m on (beyond the 0.85 m street), ten times farther is at least 30 times
    smaller (a net circulation's 1/d would give 10); at 0.3 m (12 D) it is below 1 % of U."""
    field = street()
    free = torch.tensor([1.0, 0.0, 0.0], dtype=F64)
    time = torch.tensor([0.123], dtype=F64)
    centres, gamma, _ = field.vortices(time)
    for side in (torch.tensor([-1.0, 0.0, 0.2], dtype=F64), torch.tensor([0.0, 1.0, 0.0], dtype=F64)):
        deviation = []
        for distance in (0.3, 1.0, 10.0, 100.0):
            position = (distance * side + torch.tensor([0.4, 0.0, 0.0], dtype=F64) * side[1])[None]
            bound = (gamma.abs() / (2 * math.pi * (position[:, None, :2] - centres).norm(dim=-1))).sum()
            sample = field.sample(position, time)
            deviation.append((sample.velocity[0] - free).norm().item())
            assert deviation[-1] <= bound
            assert sample.velocity[0, 2] == 0 and not sample.gradient[0, 2].any()
        assert deviation[0] < 0.01
        assert deviation[2] < deviation[1] / 30 and deviation[3] < deviation[2] / 30


def test_vortex_street_circulation_around_a_core_is_gamma():
    """A circle of radius 4 r_c about a full-strength vortex (its neighbours >= 0.57 a = 12 r_c
    away) encloses its circulation to 1 - exp(-16) = 1 - 1e-7; 512-point trapezoid rule
    (spectrally accurate for a smooth periodic integrand)."""
    field = street()
    time = torch.tensor([0.05], dtype=F64)
    centres, gamma, _ = field.vortices(time)
    for which in (3, field.vortices_per_row + 3):  # one of each row, both at full strength
        assert abs(gamma[0, which].item()) == pytest.approx(field.circulation_m2_s)
        angle = torch.arange(512, dtype=F64) * 2 * math.pi / 512
        radius = 4 * field.core_radius_m
        ring = torch.zeros(512, 3, dtype=F64)
        ring[:, :2] = centres[0, which] + radius * torch.stack([torch.cos(angle), torch.sin(angle)], -1)
        velocity = street(512).sample(ring, time.expand(512)).velocity[:, :2]
        tangent = torch.stack([-torch.sin(angle), torch.cos(angle)], -1)
        circulation = (velocity * tangent).sum(-1).mean() * 2 * math.pi * radius
        assert circulation.item() == pytest.approx(gamma[0, which].item(), rel=1e-6)
    assert gamma[0, 3].item() > 0 > gamma[0, field.vortices_per_row + 3].item()


def test_long_street_moves_its_vortices_at_the_convection_speed():
    """In a long street (100 per row) the air at a central vortex moves at U - u_s, u_s = (Gamma/2a)
    tanh(pi h / a) (Lamb art. 156): the street is consistent with its own induced speed. The missing
    vortices beyond the ends, ~50 a away, act as dipoles: a few 1e-3 of u_s."""
    field = street(vortices_per_row=100)
    time = torch.tensor([0.0], dtype=F64)
    centres, _, _ = field.vortices(time)
    for which in (50, 150):
        at = torch.zeros(1, 3, dtype=F64)
        at[0, :2] = centres[0, which]
        velocity = field.sample(at, time).velocity[0]
        assert velocity[0].item() == pytest.approx(field.convection_m_s, abs=0.01 * field.self_induced_m_s)
        assert abs(velocity[1].item()) < 0.01 * field.self_induced_m_s


def test_lamb_oseen_core_is_solid_body_rotation_and_far_field_a_point_vortex():
    rc = 0.004
    near = torch.tensor([[1e-6, 0.0]], dtype=F64)
    velocity, gradient = lamb_oseen(near, rc)
    assert velocity[0, 1].item() == pytest.approx(1e-6 / (2 * math.pi * rc**2), rel=1e-6)
    torch.testing.assert_close(gradient[0], torch.tensor([[0.0, -1.0], [1.0, 0.0]], dtype=F64)
                               / (2 * math.pi * rc**2), rtol=1e-6, atol=0)
    far = torch.tensor([[0.0, 20 * rc]], dtype=F64)
    assert lamb_oseen(far, rc)[0][0, 0].item() == pytest.approx(-1 / (2 * math.pi * 20 * rc), rel=1e-12)


# ---------------------------------------------------------------- still, uniform, build_wind


def test_still_and_uniform():
    still = build_wind({"kind": "still"}, 3)
    assert not still.nonzero
    sample = still.sample(torch.zeros(3, 3, dtype=F64), torch.zeros(3, dtype=F64))
    assert not sample.velocity.any() and not sample.gradient.any() and not sample.rate.any()
    fixed = build_wind({"kind": "uniform", "velocity_m_s": [0.1, -0.2, 0.3]}, 2)
    torch.testing.assert_close(fixed.sample(torch.zeros(2, 3, dtype=F64), torch.zeros(2, dtype=F64)).velocity,
                               torch.tensor([[0.1, -0.2, 0.3]] * 2, dtype=F64))
    drawn = build_wind({"kind": "uniform", "speed_m_s": 0.7}, 512)
    drawn.redraw(*keys(512))
    torch.testing.assert_close(drawn.velocity.norm(dim=-1), torch.full((512,), 0.7, dtype=F64))
    assert not drawn.velocity[:, 2].any()
    azimuth = torch.atan2(drawn.velocity[:, 1], drawn.velocity[:, 0])
    counts = torch.histc(azimuth, bins=8, min=-math.pi, max=math.pi)
    assert counts.min() > 64 - Z_LIMIT * 8 and counts.max() < 64 + Z_LIMIT * 8  # binomial sd ~ 7.5


@pytest.mark.parametrize("config, words", [
    ({"kind": "hurricane"}, ["kind", "turbulence"]),
    ({"kind": "turbulence", "length_scale": 0.1}, ["unknown", "length_scale", "length_scale_m"]),
    ({"kind": "turbulence", "intensity": float("nan")}, ["intensity", "[0.0, 2.0]"]),
    ({"kind": "turbulence", "length_scale_m": -0.1}, ["length_scale_m", "(0.0"]),
    ({"kind": "turbulence", "modes": 2.5}, ["modes", "integer"]),
    ({"kind": "gust", "mean_m_s": [0, 0, 0]}, ["convection"]),
    ({"kind": "gust", "length_m": float("inf")}, ["length_m"]),
    ({"kind": "uniform", "velocity_m_s": [1, 2]}, ["velocity_m_s", "3 finite numbers"]),
    ({"kind": "vortex_street", "direction": [0, 0, 1]}, ["direction", "horizontal"]),
    ({"kind": "vortex_street", "core_radius_m": 0.0}, ["core_radius_m"]),
    ({"kind": "sum", "parts": []}, ["parts"]),
    ({"kind": "sum", "parts": [{"kind": "gust", "amplitude": 1}]}, ["amplitude", "amplitude_m_s"]),
    ({"kind": "still", "speed_m_s": 1}, ["speed_m_s"]),
])
def test_build_wind_refuses_bad_configs(config, words):
    with pytest.raises(ValueError) as caught:
        build_wind(config, 2)
    for word in words:
        assert word in str(caught.value)


def test_a_turbulence_strength_range_scales_each_episodes_whole_field_by_its_own_draw():
    """strength_range [lo, hi]: each insect-episode's mean velocity and mode amplitudes are the
    default field's times one factor s in [lo, hi] (the same direction and modes: other streams),
    s differs between insects and is redrawn per episode; [1, 1] is the field as configured, and a
    range outside [0, 1] or reversed is refused naming the key."""
    n = 64
    plain = build_wind({"kind": "turbulence"}, n)
    scaled = build_wind({"kind": "turbulence", "strength_range": [0.2, 0.9]}, n)
    for field in (plain, scaled):
        field.redraw(*keys(n))
    s = scaled.mean_velocity.norm(dim=-1) / plain.mean_velocity.norm(dim=-1)
    assert bool(((s >= 0.2) & (s <= 0.9)).all()) and float(s.std()) > 0.1
    torch.testing.assert_close(scaled.wavevector, plain.wavevector, rtol=0, atol=0)
    for name in ("cos_amplitude", "sin_amplitude"):
        torch.testing.assert_close(getattr(scaled, name), getattr(plain, name) * s[:, None, None])
    before = s.clone()
    scaled.redraw(*keys(n, episode=4))
    plain.redraw(*keys(n, episode=4))
    assert not torch.allclose(scaled.mean_velocity.norm(dim=-1) / plain.mean_velocity.norm(dim=-1), before)
    same = build_wind({"kind": "turbulence", "strength_range": [1.0, 1.0]}, n)
    same.redraw(*keys(n, episode=4))
    assert torch.equal(same.cos_amplitude, plain.cos_amplitude)
    for bad in ([0.5, 0.2], [0.0, 1.5], [-0.1, 0.5]):
        with pytest.raises(ValueError, match="strength_range"):
            build_wind({"kind": "turbulence", "strength_range": bad}, n)
