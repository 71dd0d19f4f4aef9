"""Frozen, advected von Karman turbulence by random Fourier modes, per insect.

    u(x, t) = U + u'(x - U t)          (Taylor 1938, Proc R Soc Lond A 164:476: frozen turbulence)

u' is a sum of M random Fourier modes (`fourier_modes`; Kraichnan 1970, Phys Fluids 13:22; the
same construction as Smirnov, Shi & Celik 2001, J Fluids Eng 123:359): per mode a wavenumber |k_n|
drawn from E(k) by inverse CDF on a fine table (`von_karman_spectrum`), so all modes carry equal
energy and the ensemble spectrum is the model's; a direction uniform on the sphere; amplitudes
a_n = s zeta_n x khat_n, b_n = s eta_n x khat_n with zeta, eta standard normal 3-vectors and
s = sigma sqrt(3 / (2 M)), so that each mode is perpendicular to k_n (divergence free) and the
ensemble variance of each component is M s^2 (2/3) = sigma^2.

Rescaling to insect scales: the aircraft forms of MIL-F-8785C (1980) and MIL-HDBK-1797 (1997) fix
the von Karman length scales at hundreds of metres (533 m above 1000 ft) and tie the intensities
to altitude and severity; near an insect the energetic eddies are set by the plants and obstacles
around it, so here the integral length scale L11 and the intensity sigma / U are parameters, with
defaults length_scale_m = 0.1 and intensity = 0.3 at mean_speed_m_s = 0.5 (the issue's choice, an
estimate, not a measurement). The spectrum is cut off at min_wavelength_m (default 0.02 m, a few
centimetres: the simulator linearises the field over the wing span, so shorter waves could not be
represented, and the von Karman gradient variance diverges without a cutoff).

Gradient analytic (`modes_velocity_and_gradient`); the local rate is du/dt = -U . grad u' since
the field is advected unchanged. Cost per insect and sample: M sin/cos pairs and ~30 M flops.
"""

from __future__ import annotations

import math

import torch

from taichi_insect.wind import config_values as cv
from taichi_insect.wind import von_karman_spectrum as spectrum
from taichi_insect.wind.ball_average import ball_fit_factors
from taichi_insect.wind.counter_random import (
    field_streams,
    horizontal_directions,
    normals,
    sphere_directions,
    uniforms,
)
from taichi_insect.wind.field import F64, WindField, WindSample, as_points
from taichi_insect.wind.fourier_modes import modes_velocity_and_gradient
from taichi_insect.wind.uniform import MAX_SPEED_M_S

KEYS = {"length_scale_m", "intensity", "mean_speed_m_s", "mean_direction", "modes", "min_wavelength_m",
        "air_fit", "strength_range"}
DEFAULTS = {
    "length_scale_m": 0.1,  # the default (an insect-scale estimate, see the module docstring)
    "intensity": 0.3,  # sigma / mean speed, the default
    "mean_speed_m_s": 0.5,  # the default
    "mean_direction": "random_horizontal",
    "modes": 64,
    "min_wavelength_m": 0.02,  # a choice: of the order of an insect's wing span
    "air_fit": "centre",
    "strength_range": (1.0, 1.0),
}
AIR_FITS = ("centre", "wing")
"""What `sample` hands the first-order air model: "centre", the field's value and gradient at the
insect's centre; "wing", their least-squares linear fit over a ball of the insect's wing length
(ball_average.py; the env sets each insect's radius, `set_fit_radius`)."""
STRENGTH_STREAM = 5
"""The field stream of the per-episode strength draw (streams 0-4 draw the direction and the modes)."""
MAX_MODES = 4096


class Turbulence(WindField):
    """Von Karman turbulence by random Fourier modes. Per insect (N first): `mean_velocity`
    (N, 3) m/s; `wavevector` (N, M, 3) rad/m; `cos_amplitude`, `sin_amplitude` (N, M, 3) m/s;
    all in the world frame."""

    state_names = ("mean_velocity", "wavevector", "cos_amplitude", "sin_amplitude")

    def __init__(self, num_insects: int, length_scale_m: float, intensity: float, mean_speed_m_s: float,
                 mean_direction=None, modes: int = 64, min_wavelength_m: float = 0.02, stream: int = 0,
                 air_fit: str = "centre", strength_range=(1.0, 1.0)):
        """mean_direction: None for a direction per insect uniform in the horizontal plane, else a
        (3,) unit vector, world. air_fit: one of AIR_FITS. strength_range (lo, hi): per episode the
        whole field, its mean and its fluctuations, times a factor uniform in [lo, hi] (domain
        randomisation of the wind's strength, the intensity kept; (1, 1): the field as configured)."""
        super().__init__(num_insects, stream)
        self.air_fit = air_fit
        self.strength_range = tuple(float(x) for x in strength_range)
        self.fit_radius_m = torch.zeros(num_insects, dtype=F64)
        """(N,) m: each insect's least-squares ball (0: the value and gradient at the centre)."""
        self.length_scale_m = length_scale_m
        self.mean_speed_m_s = mean_speed_m_s
        self.sigma_m_s = intensity * mean_speed_m_s
        self.modes = modes
        self.max_wavenumber_rad_m = 2.0 * math.pi / min_wavelength_m
        self.shape_length_m = spectrum.solve_shape_length(length_scale_m, self.max_wavenumber_rad_m)
        self.table = spectrum.wavenumber_table(self.shape_length_m, self.max_wavenumber_rad_m)
        self.mean_direction = None if mean_direction is None else torch.as_tensor(mean_direction, dtype=F64)
        self.nonzero = mean_speed_m_s > 0.0
        self._initial_draw()

    def _draw(self, seed: torch.Tensor, episode: torch.Tensor) -> dict:
        streams = field_streams(self.stream)
        count, m = seed.shape[0], self.modes
        if self.mean_direction is None:
            direction = horizontal_directions(seed, episode, streams[0])
        else:
            direction = self.mean_direction.expand(count, 3)
        magnitude = spectrum.draw_wavenumbers(uniforms(seed, episode, streams[1], m), self.table)
        unit = sphere_directions(seed, episode, streams[2], m)
        scale = self.sigma_m_s * math.sqrt(3.0 / (2.0 * m))
        zeta = normals(seed, episode, streams[3], 3 * m).reshape(count, m, 3)
        eta = normals(seed, episode, streams[4], 3 * m).reshape(count, m, 3)
        out = {"mean_velocity": self.mean_speed_m_s * direction.clone(),
               "wavevector": magnitude[..., None] * unit,
               "cos_amplitude": scale * torch.linalg.cross(zeta, unit),
               "sin_amplitude": scale * torch.linalg.cross(eta, unit)}
        lo, hi = self.strength_range
        if (lo, hi) != (1.0, 1.0):
            strength = lo + (hi - lo) * uniforms(seed, episode, streams[STRENGTH_STREAM], 1)
            for name in ("mean_velocity", "cos_amplitude", "sin_amplitude"):
                out[name] = out[name] * strength.reshape(-1, *([1] * (out[name].ndim - 1)))
        return out

    def fluctuation_points(self, position: torch.Tensor, time_s: torch.Tensor) -> torch.Tensor:
        """(N, P, 3) m: points x - U t of the frozen pattern for positions (N, P, 3) m, times (N,) s."""
        return position - self.mean_velocity[:, None, :] * time_s[:, None, None]

    def set_fit_radius(self, radius_m) -> None:
        """Each insect's least-squares ball: radius_m a number or (N,) m, finite and >= 0 (0: the
        value and gradient at the centre). Not part of the state: the env sets it from the species."""
        r = torch.as_tensor(radius_m, dtype=F64).expand(self.num_insects).clone()
        if not bool(torch.isfinite(r).all()) or bool((r < 0).any()):
            raise ValueError(f"turbulence fit radius must be finite and >= 0 m; got {radius_m!r:.80}")
        self.fit_radius_m = r

    def sample(self, position: torch.Tensor, time_s: torch.Tensor) -> WindSample:
        position, time_s = as_points(position, time_s, self.num_insects)
        points = self.fluctuation_points(position[:, None, :], time_s)
        k, a, b = self.wavevector, self.cos_amplitude, self.sin_amplitude
        if not bool((self.fit_radius_m > 0).any()):
            velocity, gradient = modes_velocity_and_gradient(points, k, a, b)
            velocity, gradient = velocity[:, 0], gradient[:, 0]
            rate = -torch.einsum("nij,nj->ni", gradient, self.mean_velocity)
            return WindSample(self.mean_velocity + velocity, gradient, rate)
        # the ball fit: value (and so the rate, its time derivative) x A(kR), gradient x B(kR)
        fa, fb = ball_fit_factors(k.norm(dim=-1) * self.fit_radius_m[:, None])
        fa, fb = fa[..., None], fb[..., None]
        velocity, value_gradient = modes_velocity_and_gradient(points, k, a * fa, b * fa)
        _, gradient = modes_velocity_and_gradient(points, k, a * fb, b * fb)
        rate = -torch.einsum("nij,nj->ni", value_gradient[:, 0], self.mean_velocity)
        return WindSample(self.mean_velocity + velocity[:, 0], gradient[:, 0], rate)


def from_config(config: dict, num_insects: int, stream: int = 0) -> Turbulence:
    """{"kind": "turbulence", ...}: keys KEYS, defaults DEFAULTS."""
    kind = "turbulence"
    cv.check_keys(config, KEYS, kind)
    length = cv.number(config, "length_scale_m", DEFAULTS["length_scale_m"], 0.0, 1e3, kind, low_open=True,
                       unit="m")
    intensity = cv.number(config, "intensity", DEFAULTS["intensity"], 0.0, 2.0, kind)
    speed = cv.number(config, "mean_speed_m_s", DEFAULTS["mean_speed_m_s"], 0.0, MAX_SPEED_M_S, kind,
                      unit="m/s")
    modes = cv.integer(config, "modes", DEFAULTS["modes"], 1, MAX_MODES, kind)
    cutoff = cv.number(config, "min_wavelength_m", DEFAULTS["min_wavelength_m"], 0.0, length, kind,
                       low_open=True, unit="m (at most length_scale_m)")
    direction = config.get("mean_direction", DEFAULTS["mean_direction"])
    if isinstance(direction, str):
        cv.choice(config, "mean_direction", "random_horizontal", ("random_horizontal",), kind)
        unit = None
    else:
        unit = cv.vector(config, "mean_direction", None, 3, 1e6, kind, nonzero=True)
        unit = unit / float((unit ** 2).sum() ** 0.5)
    air_fit = cv.choice(config, "air_fit", DEFAULTS["air_fit"], AIR_FITS, kind)
    strength = cv.vector(config, "strength_range", DEFAULTS["strength_range"], 2, 1.0, kind)
    if not 0.0 <= strength[0] <= strength[1]:
        raise ValueError(f"wind field {kind!r}: strength_range must be [lo, hi] with 0 <= lo <= hi <= 1; "
                         f"got {config.get('strength_range')!r}")
    return Turbulence(num_insects, length, intensity, speed, unit, modes, cutoff, stream=stream,
                      air_fit=air_fit, strength_range=strength)
