"""The least-squares linear fit of a Fourier mode over a ball: what a first-order air model can
carry of waves shorter than the insect.

The simulator carries the air over an insect to first order, u(x0) + G (x - x0) (kernels/coupled.py).
For waves much longer than the wings the exact value and gradient at the centre x0 are the right
u and G. For a wave about as long as a wing the gradient times the span is no longer the air at
the wing tips: at 2 cm waves and a 5 cm Morpho wing it reaches several times the wave's own
amplitude there (docs/disturbances.md). The best first-order air is instead the least-squares
linear fit over the insect's extent. Over a ball of radius R with uniform weight, one mode
a cos(k . x) + b sin(k . x) fits with

    value    A(kR) x (the mode at x0),   A(x) = 3 (sin x - x cos x) / x^3 = 3 j1(x) / x
    gradient B(kR) x (its gradient at x0), B(x) = -5 A'(x) / x = 15 ((3 - x^2) sin x - 3 x cos x) / x^5

(the fit's intercept is the ball mean, E[e^{i k.r}] = A(kR), and its slope E[r u] / E[r_i^2] with
E[r_i^2] = R^2 / 5; both are 1 at k = 0 and fall off past kR ~ 2). Derived here, not from a source.
Below x = 1 both are summed from their series (the closed forms cancel there): A = sum_{n>=1}
(-1)^(n+1) 6n / (2n+1)! x^(2n-2) and B = sum_{m>=2} (-1)^m 60 m (m-1) / (2m+1)! x^(2m-4).
"""

from __future__ import annotations

import math

import torch

SERIES_BELOW = 1.0
SERIES_TERMS = 10


def _series(x2: torch.Tensor, coefficients: list) -> torch.Tensor:
    out = torch.zeros_like(x2)
    for c in reversed(coefficients):
        out = out * x2 + c
    return out


_A = [(-1) ** (n + 1) * 6 * n / math.factorial(2 * n + 1) for n in range(1, SERIES_TERMS + 1)]
_B = [(-1) ** m * 60 * m * (m - 1) / math.factorial(2 * m + 1) for m in range(2, SERIES_TERMS + 2)]


def ball_fit_factors(x: torch.Tensor) -> tuple:
    """(A, B) of k R = x (any shape, >= 0, float64): the factors of a mode's value and gradient in
    its least-squares linear fit over a ball of radius R."""
    small = x < SERIES_BELOW
    xs = torch.where(small, torch.ones_like(x), x)  # keeps the closed forms finite where unused
    s, c = torch.sin(xs), torch.cos(xs)
    a_closed = 3.0 * (s - xs * c) / xs ** 3
    b_closed = 15.0 * ((3.0 - xs ** 2) * s - 3.0 * xs * c) / xs ** 5
    x2 = x * x
    return torch.where(small, _series(x2, _A), a_closed), torch.where(small, _series(x2, _B), b_closed)
