"""Control allocation: the six `extended` actions that produce a wanted thrust and tilt torque,
through the measured effectiveness (effectiveness.py).

The inputs are five, not six: the two wings beat at one frequency. The model could beat them at
two, but then the sides' phases drift apart at the difference (each side's phase advances at its
own frequency, physics/kinematics.py), and the torque of wingbeats out of phase is not the
held-body mean that effectiveness.py measures: a frequency difference used a moment ago leaves a
phase offset, and its torques, behind. (A fly's two wings beat at one frequency, driven by one
thorax; Dickinson & Tu 1997, Comp Biochem Physiol 116A:223.) So u = (A_l, A_r, f, o_l, o_r) and
a = a0 + S u, S (6, 5) copying f to both sides.

The cascade asks for three numbers: the thrust T along the trim's thrust axis t3 (N) and the
torque about the tilt axes t1, t2 of the thrust frame (N m; attitude.py). Their rows of the
effectiveness, A = [t3^T B_F; t1^T B_M; t2^T B_M] S (3, 5), and the trim's own wrench w0 give
a = a0 + S A^+ (w - w0), A^+ the Moore-Penrose inverse (the least change of the inputs, in action
units, that gives the wanted change exactly). The torque about t3 (the heading) is left free:
with one frequency the extended actions have no yaw torque of their own (the amplitude difference
rolls and yaws the body in a fixed ratio, the offset difference yaws it some 30 times more weakly
than the amplitude difference rolls it), and allocations that held the heading flew worse than
the trim (docs/training.md). The side and fore-aft force are left to the position loop.

The hold controller (hold_controller.py) asks for the torque about t3 as well, a fourth row
t3^T B_M, and flies the `steering` actions for it: its inputs are the extended five and the
feathering biases' difference (HEADING_INPUTS), which twists the body about t3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_insect.rl.baselines.attitude import thrust_frame_np
from taichi_insect.rl.baselines.effectiveness import Effectiveness

SHARED_FREQUENCY = np.array([[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 1, 0, 0],
                             [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]], float)
"""S (6, 5): the five inputs (A_l, A_r, f, o_l, o_r) as the six `extended` actions."""

HEADING_INPUTS = np.zeros((10, 6))
"""S (10, 6): the hold controller's six inputs (A_l, A_r, f, o_l, o_r, r) as the ten `steering`
actions: the extended five, and r the feathering biases' antisymmetric part (r_l = r, r_r = -r),
which twists the body about the thrust axis and leaves the lift and the drag as they are to first
order. The stroke plane is left at its trim, and the feathering's symmetric part too: allocating
them (through the pseudo-inverse over all nine inputs) made the fruit fly's pitch oscillate by
+-50 deg in hover, measured."""
HEADING_INPUTS[:6, :5] = SHARED_FREQUENCY
HEADING_INPUTS[8, 5], HEADING_INPUTS[9, 5] = 1.0, -1.0


@dataclass(frozen=True)
class Allocation:
    """The allocation of one species, float64 NumPy (A actions: 6 extended, 10 steering; R rows:
    thrust and the torques about t1, t2, and about t3 too when the heading is held)."""

    trim_action: np.ndarray
    """(A,) a0."""
    wrench0: np.ndarray
    """(R,) w0: the trim's thrust (N) and its torques (N m)."""
    rows: np.ndarray
    """(R, A) A without S: d (thrust N, torques N m) / d action."""
    inverse: np.ndarray
    """(A, R) S A^+: actions per unit of (thrust N, torques N m)."""
    frame: np.ndarray
    """(3, 3) the thrust frame (columns t1, t2, t3, body frame)."""


def allocation(e: Effectiveness, heading: bool = False) -> Allocation:
    """The allocation of a measured effectiveness; heading: also the torque about t3 (the hold
    controller's heading loop, hold_controller.py), through HEADING_INPUTS (the `steering`
    actions only: with the extended ones the heading has no input of its own). Without it, the
    extended five inputs of any action term with them (the further steering biases held at the
    trim)."""
    frame = thrust_frame_np(e.thrust_axis)
    t1, t2, t3 = frame.T
    axes = (t1, t2, t3) if heading else (t1, t2)
    rows = np.vstack([t3 @ e.matrix[:3]] + [t @ e.matrix[3:] for t in axes])
    w0 = np.array([t3 @ e.wrench[:3]] + [t @ e.wrench[3:] for t in axes])
    n = len(e.trim_action)
    if heading and n != HEADING_INPUTS.shape[0]:
        raise ValueError("holding the heading needs the 'steering' actions (its feathering biases); "
                         f"got {n} actions")
    s = HEADING_INPUTS if heading else np.zeros((n, 5))
    if not heading:
        s[:6] = SHARED_FREQUENCY
    inverse = s @ np.linalg.pinv(rows @ s)
    return Allocation(np.asarray(e.trim_action), w0, rows, inverse, frame)
