"""`HoldController`: the tracking cascade (tracking_controller.py) that also holds a heading, the
hand-written baseline of the `recover` task (hold a point and the attitude before a push) and the
base its residual policies correct (rl/env/residual.py, `action.residual = "hold"`).

The tracking cascade leaves the heading free: with the `extended` actions and one frequency there
is no torque about the thrust axis t3 of their own (allocation.py). `recover` counts the whole
rotation from the reference attitude (the heading within 2 deg after a yaw push, the rotation
angle within 10 deg after a roll or pitch one; rl/env/pushes.py), so this controller adds a third
loop, and flies the `steering` actions, whose feathering biases give that torque: a feathering
difference between the sides twists the body about t3 (measured for the fruit fly at its trim:
-3.1e-10 N m per degree on one side about t3, 0.2e-10 about t1; the wing-rotation asymmetry real
flies turn with, Bergou et al. 2010, Phys Rev Lett 104:148101).

Per control step, as the tracking cascade (position loop, desired attitude, tilt loop), but:
1. the desired attitude's heading is the reference attitude's (env.attitude_ref, the task's
   reference: the spawn's, then the one just before the push), not the current one;
2. the heading loop (PD) asks for the torque about t3
   I_3 (w_h^2 e_3 - 2 zeta_h w_h omega_3), e_3 the attitude error's and omega_3 the body rates'
   components along t3, I_3 = t3^T I t3 (kg m^2);
3. the allocation solves for the thrust and the three torques (allocation(e, heading=True))
   through the extended inputs and the feathering difference (allocation.HEADING_INPUTS).
It needs the `steering` actions (allocation refuses others: with the extended ones the heading
row clipped a third of the actions and the fruit fly swung by tens of degrees, measured). In a
task without pushes the reference is the spawn's attitude (pushes.draw), so the controller holds
the spawn's heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from taichi_insect.rl.baselines import attitude
from taichi_insect.rl.baselines.gains import CascadeGains
from taichi_insect.rl.baselines.tracking_controller import TrackingController
from taichi_insect.rl.env.body_frame import rotation_matrices


@dataclass(frozen=True)
class HoldGains(CascadeGains):
    """The tracking cascade's settings (gains.py) with the hold's defaults, and the heading loop's.
    The defaults were chosen for decisions every half wingbeat (simulation.control_wingbeats 0.5
    with latches_per_wingbeat 2), by recovery of the fruit fly's pushes in still air with the 0-5 ms
    muscle delay of the recover presets, for both recover species (docs/disturbances.md, "A
    hand-written hold baseline"): stiffer loops recover faster without the delay and ring with it."""

    attitude_hz: float = 10.0
    """Natural frequency of the tilt loop about t2 (the pitch-like tilt axis)."""
    max_tilt_deg: float = 5.0
    """Largest tilt the position loop may ask for: the attitude is held within 10 deg of the
    reference after a push, so the position is won back slowly (50 deg, tracking's, measured slower)."""
    heading_hz: float = 10.0
    """Natural frequency of the heading loop (error about the thrust axis -> torque)."""
    heading_damping: float = 0.7
    """Its damping ratio (the flapping counter-torque damps the heading too, on top of it)."""
    roll_hz: float = 20.0
    """Natural frequency of the tilt loop about t1 (the roll-like tilt axis; 0: attitude_hz, as about
    t2). The flapping counter-torque damps the body about t1 several times more strongly than about t2
    (fruit fly: rate derivatives -2.5e-11 against -6.9e-12 N m s), so the same stiffness returns it
    more slowly, and it takes a stiffer loop without ringing."""


class HoldController(TrackingController):
    """See the module docstring. env: an InsectVectorEnv with the `steering` actions; gains:
    HoldGains (None: defaults)."""

    HOLDS_HEADING = True

    def __init__(self, env, gains: HoldGains | None = None):
        super().__init__(env, gains or HoldGains())

    def _build_gains(self):
        """The cascade's gains, and the heading loop's stiffness k_h (N,) N m/rad and damping c_h
        N m s/rad about t3."""
        super()._build_gains()
        g = self.gains
        if g.roll_hz:
            k, c = g.second_order(g.roll_hz, g.attitude_damping)
            i_1 = self.inertia_tilt[:, 0, 0]
            self.k_a[:, 0, 0], self.c_a[:, 0, 0] = i_1 * k, i_1 * c
        k, c = g.second_order(g.heading_hz, g.heading_damping)
        inertia_3 = self.inertia_thrust_frame[:, 2, 2]
        self.k_h, self.c_h = inertia_3 * k, inertia_3 * c

    def _heading_wanted(self, r: torch.Tensor) -> torch.Tensor:
        """(N,) rad: the reference attitude's heading."""
        ref = rotation_matrices(self.env.attitude_ref.to(self.device))
        return attitude.heading(ref, self.frame)

    def _torque(self, e_b: torch.Tensor, w_b: torch.Tensor, moving_b: torch.Tensor) -> torch.Tensor:
        """(N, 3) N m: the tilt torque about t1, t2 and the heading torque about t3."""
        t3 = self.frame[..., 2]
        e_3, w_3, m_3 = ((x * t3).sum(-1) for x in (e_b, w_b, moving_b))
        heading = self.k_h * e_3 - self.c_h * w_3 - m_3
        return torch.cat([self._tilt_torque(e_b, w_b, moving_b), heading[:, None]], -1)
