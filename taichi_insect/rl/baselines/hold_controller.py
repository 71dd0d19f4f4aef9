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

In wind (the gain schedule): the linear compensation of the body's motion through the air (the
velocity derivatives measured at hover, tracking_controller.py) misses much of the mean moment and
drag of a fruit fly in a 0.5 m/s wind (advance ratio about 0.19): held by the still-air settings,
facing the wind at its level trim, it kept its body 6 deg off the wanted attitude and drifted
downwind at about 0.1 m/s (measured). The controller senses the air at the insect (a fly's antennae
do, Fuller et al. 2014, PNAS 111:E1182), low-passes it, and by the air's advance ratio blends its
settings toward the wind_ ones: an integral on the attitude error (anti-windup: at most
attitude_integral_limit_rad) and on the position error, stiffer tilt loops and a larger tilt. In
still air the share is 0 and every setting is the still-air one, bit for bit; the hoverfly, whose
wings are 2.6 times faster, stays below the schedule's start in the default 0.5 m/s turbulence (it
flew worse with it: fewer pushes recovered, measured). Turning the held heading into the air was
tried too and dropped (it chases the gusts' direction: the hoverfly succeeded in 6 % of its
episodes in turbulence against 48 % without it). docs/disturbances.md, "The hold in wind", has the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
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
    wind_advance_ratio: tuple | None = (0.1, 0.15)
    """The wind schedule (module docstring, "In wind"), (J_on, J_full): the wind_ settings below
    apply by the share clamp((J - J_on) / (J_full - J_on), 0, 1) of the air's advance ratio
    J = |u_h| / (2 Phi R f) (u_h the low-passed horizontal air at the insect, Phi R f the species'
    baseline stroke amplitude, wing length and frequency: the mean wingtip speed, Ellington 1984);
    None: no schedule, the still-air settings everywhere."""
    air_filter_s: float = 0.02
    """Time constant (s) of the first-order low-pass of the sensed air velocity."""
    wind_attitude_hz: float = 15.0
    """attitude_hz in wind."""
    wind_roll_hz: float = 25.0
    """roll_hz in wind."""
    wind_max_tilt_deg: float = 10.0
    """max_tilt_deg in wind."""
    wind_position_integral_hz: float = 1.0
    """position_integral_hz in wind (the mean drag the measured velocity derivatives miss)."""
    wind_attitude_integral_hz: float = 4.0
    """Corner frequency of the tilt and heading loops' integral action in wind (the mean moment of
    the air that the linear compensation misses; none in still air)."""
    attitude_integral_limit_rad: float = 0.5
    """The largest attitude error (rad) the integral may add, per body axis (anti-windup)."""


class HoldController(TrackingController):
    """See the module docstring. env: an InsectVectorEnv with the `steering` actions; gains:
    HoldGains (None: defaults)."""

    HOLDS_HEADING = True

    def __init__(self, env, gains: HoldGains | None = None):
        super().__init__(env, gains or HoldGains())

    def _build_gains(self):
        """The cascade's gains, the heading loop's stiffness k_h (N,) N m/rad and damping c_h
        N m s/rad about t3, and the tilt loop's in wind (k_a_wind, c_a_wind (N, 2, 2)); the wind
        schedule's state: the low-passed air (N, 3) m/s world, its share (N,) in [0, 1], the
        attitude integral (N, 3) rad s (body frame)."""
        super()._build_gains()
        g = self.gains
        self.k_a, self.c_a = self._tilt_gains(g.attitude_hz, g.roll_hz)  # the base's, with roll_hz
        self.k_a_wind, self.c_a_wind = self._tilt_gains(g.wind_attitude_hz, g.wind_roll_hz)
        k, c = g.second_order(g.heading_hz, g.heading_damping)
        inertia_3 = self.inertia_thrust_frame[:, 2, 2]
        self.k_h, self.c_h = inertia_3 * k, inertia_3 * c
        self.k_i_wind = self.k_p * 2 * math.pi * g.wind_position_integral_hz
        tips = [2 * sp.baseline_amplitude_rad * sp.wing_pairs[0].length_m * sp.baseline_frequency_hz
                for sp in self.env.sim.species]
        self.tip_speed = torch.as_tensor(tips, dtype=torch.float64, device=self.device)[
            torch.as_tensor(np.asarray(self.env.species_index), device=self.device).long()]
        """(N,) m/s: the mean wingtip speed 2 Phi R f of each insect's species."""
        n, f64 = self.env.num_envs, dict(dtype=torch.float64, device=self.device)
        self.air, self.share = torch.zeros(n, 3, **f64), torch.zeros(n, **f64)
        self.attitude_integral = torch.zeros(n, 3, **f64)

    def reset(self, mask: torch.Tensor | None = None):
        super().reset(mask)
        mask = torch.ones(self.env.num_envs, dtype=torch.bool, device=self.device) if mask is None else mask
        self.attitude_integral[mask] = 0.0
        self.air[mask] = self.env.sim.wind.double().to(self.device)[mask]

    def state_dict(self) -> dict:
        return {**super().state_dict(), "air": self.air.clone(),
                "attitude_integral": self.attitude_integral.clone()}

    def load_state_dict(self, state: dict):
        super().load_state_dict(state)
        self.air.copy_(state["air"])
        self.attitude_integral.copy_(state["attitude_integral"])

    def _sense(self, dt: torch.Tensor):
        """The air at each insect, low-passed (restarted at a reset), and the wind schedule's share."""
        g, dt = self.gains, dt[:, None]
        air = self.env.sim.wind.double().to(self.device)
        self.air += (air - self.air) * dt / (g.air_filter_s + dt)
        if g.wind_advance_ratio is not None:
            j_on, j_full = g.wind_advance_ratio
            advance = self.air[:, :2].norm(dim=-1) / self.tip_speed
            self.share = ((advance - j_on) / (j_full - j_on)).clamp(0.0, 1.0)
        self._dt = dt

    def _position_integral_gain(self) -> torch.Tensor:
        return self.k_i + self.share * (self.k_i_wind - self.k_i)

    def _max_tilt_rad(self) -> float | torch.Tensor:
        g = self.gains
        if not bool(self.share.any()):
            return math.radians(g.max_tilt_deg)
        return torch.deg2rad(g.max_tilt_deg + self.share * (g.wind_max_tilt_deg - g.max_tilt_deg))

    def _heading_wanted(self, r: torch.Tensor) -> torch.Tensor:
        """(N,) rad: the reference attitude's heading."""
        ref = rotation_matrices(self.env.attitude_ref.to(self.device))
        return attitude.heading(ref, self.frame)

    def _torque(self, e_b: torch.Tensor, w_b: torch.Tensor, moving_b: torch.Tensor) -> torch.Tensor:
        """(N, 3) N m: the tilt torque about t1, t2 and the heading torque about t3; in wind with
        the scheduled tilt gains and the attitude integral added to the error."""
        k_a = c_a = None
        if bool(self.share.any()):
            g, s = self.gains, self.share[:, None, None]
            k_a, c_a = self.k_a + s * (self.k_a_wind - self.k_a), self.c_a + s * (self.c_a_wind - self.c_a)
            w_i = 2 * math.pi * g.wind_attitude_integral_hz
            if w_i:
                bound = g.attitude_integral_limit_rad / w_i
                self.attitude_integral = (self.attitude_integral + self.share[:, None] * e_b * self._dt) \
                    .clamp(-bound, bound)
                e_b = e_b + w_i * self.attitude_integral
        t3 = self.frame[..., 2]
        e_3, w_3, m_3 = ((x * t3).sum(-1) for x in (e_b, w_b, moving_b))
        heading = self.k_h * e_3 - self.c_h * w_3 - m_3
        return torch.cat([self._tilt_torque(e_b, w_b, moving_b, k_a, c_a), heading[:, None]], -1)
