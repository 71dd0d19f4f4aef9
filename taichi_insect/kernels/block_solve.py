"""The coupled step's 6x6 linear system, solved by 3x3 blocks (kernels/coupled.py): the mass
matrix M, or the Rosenbrock matrix M - gamma dt D, as [[a11, a12], [a21, a22]] with a11 the
insect's translational block and the Schur complement a22 - a21 a11^-1 a12 its rotational one.
"""

import taichi as ti

SCHUR_SCALE = 2.0 ** 64
"""The power of two factor_blocks scales the Schur complement by, with `rescale`."""


@ti.func
def factor_blocks(a11, a12, a21, a22, rescale: ti.template()):
    """The inverses of a11 and of its Schur complement a22 - a21 a11^-1 a12, which solve
    [[a11, a12], [a21, a22]] (x, y) = (f, g) with 3x3 blocks (`solve_factored`; a11 = the
    insect's mass plus its added mass: well conditioned).

    The Schur complement is the body's inertia about its centre of mass in kg m^2: for a fruit fly
    its determinant is about 1.6e-38, just above float32's smallest normal number (1.2e-38), and a
    lighter, smaller body takes it below: the determinant is flushed to zero and the inverse is
    infinite. With `rescale` (compile time) the complement is inverted times SCHUR_SCALE, a power of
    two (exact), so that its determinant stays normal; Simulator.advance reruns with it only the
    intervals in which an insect went non-finite (rescale off compiles to the plain inverse, whose
    results are bit for bit those of before)."""
    a11_inv = a11.inverse()
    scale = ti.static(SCHUR_SCALE if rescale else 1.0)  # x 1.0 is exact: the plain inverse
    return a11_inv, (scale * (a22 - a21 @ a11_inv @ a12)).inverse() * scale


@ti.func
def solve_factored(a11_inv, s_inv, a12, a21, f, g):
    """(x, y) of the block system factored by `factor_blocks`: vec6."""
    y = s_inv @ (g - a21 @ (a11_inv @ f))
    x = a11_inv @ (f - a12 @ y)
    return ti.Vector([x[0], x[1], x[2], y[0], y[1], y[2]])
