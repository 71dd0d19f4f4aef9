"""`CascadeGains`: the tracking cascade's settings as closed-loop bandwidths, and the physical
gains they give for a body of mass m and inertia I.

Each loop is designed as a second-order system x'' + 2 zeta w x' + w^2 x = w^2 x_ref on the
measured effectiveness (effectiveness.py), w = 2 pi f the loop's natural frequency: the position
loop's stiffness k = m w_p^2 (N/m) and damping c = 2 zeta_p m w_p (N s/m); the tilt loop's
k = I w_a^2 (N m/rad) and c = 2 zeta_a I w_a (N m s/rad) about each tilt axis. The inner loop is
several times faster than the outer one (the usual separation of a cascade) and slow against the
decision rate: the commands latch at each wingbeat's start and blend in over half a wingbeat
(Eq 2), one to one and a half control periods of delay at one decision per wingbeat (5 to 7 ms
for the fruit fly), which costs the tilt loop w_a x delay of phase (about 30 deg at 15 Hz and
6 ms). The defaults were set so, then tuned by measurement (docs/training.md, "A hand-written
tracking baseline").
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CascadeGains:
    """Bandwidths (Hz), damping ratios, compensation shares and limits of the cascade."""

    position_hz: float = 4.5
    """Natural frequency of the position loop (position error -> wanted acceleration; 4 Hz before
    the tilt loop was raised to 17 Hz, docs/training.md)."""
    position_damping: float = 1.0
    """Its damping ratio."""
    position_integral_hz: float = 0.0
    """Corner frequency of the position loop's integral action (0: a pure PD)."""
    attitude_hz: float = 17.0
    """Natural frequency of the tilt loop (attitude error about the tilt axes -> torque; 15 Hz
    before it was measured again with the feed-forward, docs/training.md)."""
    attitude_damping: float = 0.7
    """Its damping ratio."""
    longitudinal_compensation: float = 1.0
    """The share of the force and pitching moment of the body's motion through the air (the
    measured velocity derivatives' Fx, Fz, My rows: drag, flapping counter-force, the nose-up
    moment of forward flight) that the cascade takes off its demands."""
    lateral_compensation: float = 0.0
    """The same for the side force and the rolling and yawing moments (Fy, Mx, Mz rows; the
    sideslip's restoring roll is left to act, measured better than cancelled)."""
    max_tilt_deg: float = 50.0
    """Largest tilt of the thrust from the vertical that the position loop may ask for (35 deg
    before the feed-forward below; docs/training.md)."""
    max_climb_g: float = 0.8
    """Largest upward acceleration asked for, in g (the thrust's range is about 0.7 to 1.8 W;
    0.5 before the feed-forward)."""
    max_sink_g: float = 0.6
    """Largest downward acceleration asked for, in g (0.3 before the feed-forward)."""
    acceleration_feedforward: float = 1.0
    """The share of the reference's acceleration ahead added to the position loop's (1: the full
    feed-forward of a trajectory-tracking multirotor controller, Mellinger & Kumar 2011; 0: the PD
    with velocity feed-forward alone, the baseline before; docs/training.md)."""
    feedforward_window_s: float = 0.02
    """The reference's acceleration ahead is its positions' second difference over this window
    from now (tracking_controller.py; two samples of the 100 Hz flydra tracks)."""

    def second_order(self, hz: float, damping: float) -> tuple[float, float]:
        """(w^2 in 1/s^2, 2 zeta w in 1/s) of a loop at hz with damping ratio `damping`: the
        stiffness and damping per unit mass (or inertia)."""
        w = 2 * math.pi * hz
        return w * w, 2 * damping * w


HALF_WINGBEAT = CascadeGains(attitude_hz=25.0, position_hz=7.0, max_sink_g=0.9, max_tilt_deg=60.0,
                             max_climb_g=1.0)
"""The cascade's defaults for decisions every half wingbeat (simulation.control_wingbeats 0.5 with
latches_per_wingbeat 2): the commands' latch delay halves, so the tilt loop can be stiffer (25 Hz
against 17) and the position loop with it (7 Hz against 4.5), and the wider limits let it follow
dives and hard turns. Chosen by the reference time flown on the TRAINING flights (flydra:train, dev
seeds 4242 and 4243; ties by the error) among 15 sets tried (docs/training.md, "A hand-written
tracking baseline": "Half-wingbeat decisions")."""


def default_gains(env) -> CascadeGains:
    """The cascade's defaults for the env's decision interval: HALF_WINGBEAT where every species
    decides at most every half wingbeat and latches at least twice a wingbeat, else CascadeGains()
    (the defaults of one decision per wingbeat, which every policy trained on them keeps)."""
    sim = env.config.simulation
    beats = [sim.control_wingbeats.get(k, 2.0) for k in env.config.species]
    latches = [sim.latches_per_wingbeat.get(k, 1) for k in env.config.species]
    if max(beats) <= 0.5 and min(latches) >= 2:
        return HALF_WINGBEAT
    return CascadeGains()
