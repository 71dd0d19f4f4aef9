"""Print a chord table for a beta-distribution wing planform (Ellington 1984).

Ellington (1984, Phil Trans R Soc B 305:17) describes insect wing shape by the
non-dimensional radii of the first and second moments of area, r1 and r2, and models
chord distributions by a beta function c(r) ~ r^(p-1) (1-r)^(q-1) with
p = r1 (r1 (1 - r1) / (r2^2 - r1^2) - 1) and q = p (1 - r1) / r1. When only r2 is known,
r1 follows from Ellington's empirical relation r2 = 0.929 r1^0.732.

Usage: python tools/beta_planform.py LENGTH_M MEAN_CHORD_M R2 [N]
prints span_fraction and chord_m lists for a species file.
"""

import sys

import numpy as np


def beta_table(length_m, mean_chord_m, r2, n=11):
    r1 = (r2 / 0.929) ** (1.0 / 0.732)
    p = r1 * (r1 * (1.0 - r1) / (r2**2 - r1**2) - 1.0)
    q = p * (1.0 - r1) / r1
    s = np.linspace(0.0, 1.0, n)
    fine = np.linspace(0.0, 1.0, 20001)
    shape = fine ** (p - 1) * (1 - fine) ** (q - 1)
    scale = mean_chord_m / np.trapezoid(shape, fine)
    chord = scale * s ** (p - 1) * (1 - s) ** (q - 1)
    return s, chord, (r1, p, q)


if __name__ == "__main__":
    length, mean_chord, r2 = map(float, sys.argv[1:4])
    n = int(sys.argv[4]) if len(sys.argv) > 4 else 11
    s, c, (r1, p, q) = beta_table(length, mean_chord, r2, n)
    print(f"# r1 = {r1:.4f}, p = {p:.4f}, q = {q:.4f}")
    print("span_fraction = [" + ", ".join(f"{v:.2f}" for v in s) + "]")
    print("chord_m = [" + ", ".join(f"{v:.5g}" for v in c) + "]")
