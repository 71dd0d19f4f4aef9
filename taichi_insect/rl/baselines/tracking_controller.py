"""`TrackingController`: a hand-written, non-learned tracking controller for InsectVectorEnv's
`extended` actions, a cascade around the hover trim; the floor a learned policy must beat.

Each control step, per insect (world frame z up; body frame x forward, y left, z up):
1. Position loop (PD, optional integral, on the reference): the aerodynamic force wanted is
   F = m (g z + a), a = (k_p e + k_i int e dt + c_p (v_ref - v)) / m + s a_ref (m/s^2, world),
   e = p_ref - p (m), v_ref the reference's velocity (a velocity feed-forward), a_ref its
   acceleration just ahead (the acceleration feed-forward, share s = acceleration_feedforward);
   a is limited to a tilt of max_tilt_deg and to max_climb_g, max_sink_g. The force the body's
   motion through the air already gives (the measured velocity derivatives D_v: drag, flapping
   counter-force) is taken off: the wings are asked for F - R D_Fv v_b (longitudinal_compensation,
   lateral_compensation).
2. Attitude: the desired attitude points the trim's thrust axis along that force, at the current
   heading (attitude.py); the thrust asked for is the force projected on the current thrust axis.
3. Tilt loop (PD): the torque about the thrust frame's tilt axes t1, t2 is
   I_t (w_a^2 e - 2 zeta_a w_a omega) - (D_Mv v_b)_t (N m), e the attitude error and omega the
   body rates about t1, t2, I_t the body's inertia about them (with no torque about t3: the
   Schur complement of the thrust-frame inertia), less the moment of the body's motion (the
   nose-up moment of forward flight, measured).
4. Allocation: the actions that give that thrust and torque through the control-effectiveness
   matrix measured from the model (effectiveness.py, allocation.py: one frequency for both
   wings), clipped to [-1, 1].
Gains: gains.py (bandwidths; the physical gains are m w^2, I w^2, ...).

Heading: the real reference tracks carry no orientation, and the heading is left free. The thrust
can be tilted toward any direction (about t1 and t2 alike), so tracking does not need it; and the
extended actions give no torque about the thrust axis of their own (allocation.py): holding the
heading, or turning it toward the reference's direction of travel, made the controller fly worse
than the constant trim (docs/training.md). The heading drifts with the yaw that the roll commands
bring, damped by the flapping counter-torque.

Body rates and velocity are taken as their means over the last control interval (from the change
of attitude and position since the last call), not the instantaneous state: the body rocks within
each wingbeat, and one decision per baseline wingbeat samples that rocking at a phase that drifts
from step to step (the trim wingbeat is slower than the baseline), an alias of about 10 rad/s in
the fruit fly's pitch rate.

The controller reads the env's state directly (env.sim, env.target_m(), env.target_velocity()),
not the observation; `act(obs, stochastic, generator)` has the Policy interface the eval runner
uses (ppo/policy.py) and ignores its arguments. Its per-episode state (the integral, the last
attitude and position) restarts where env.episode changes (a reset).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from taichi_insect.rl.baselines import attitude
from taichi_insect.rl.baselines.allocation import allocation
from taichi_insect.rl.baselines.effectiveness import of_env
from taichi_insect.rl.baselines.gains import CascadeGains, default_gains
from taichi_insect.rl.env.body_frame import rotation_matrices

LONGITUDINAL_ROWS = (0, 2, 4)
"""The wrench rows (Fx, Fz, My) of the longitudinal motion; the others (Fy, Mx, Mz) are lateral."""


class TrackingController:
    """See the module docstring. env: an InsectVectorEnv with the `extended` (or `steering`)
    action term (every species it flies gets its own measured effectiveness); gains: CascadeGains
    (None: the defaults for the env's decision interval, gains.default_gains)."""

    HOLDS_HEADING = False
    """Whether the allocation has a row for the torque about the thrust axis (hold_controller.py)."""

    def __init__(self, env, gains: CascadeGains | None = None):
        self.env, self.gains, self.device = env, gains or default_gains(env), env.device
        self._build_species_tables()
        self._build_gains()
        n, f64 = env.num_envs, dict(dtype=torch.float64, device=self.device)
        self.integral = torch.zeros(n, 3, **f64)
        """(N, 3) m s: the position error's integral over the episode (world)."""
        self._episode = torch.full((n,), -1, dtype=torch.int64, device=self.device)
        self._last = {"step": torch.full((n,), -2, dtype=torch.int64, device=self.device),
                      "rotation": torch.eye(3, **f64).repeat(n, 1, 1), "position": torch.zeros(n, 3, **f64)}

    def _build_species_tables(self):
        """Per insect, from its species' measured effectiveness (effectiveness.py): mass (N,) kg,
        thrust frame (N, 3, 3), the allocation's inverse (N, 6, 3), trim wrench (N, 3) and action
        (N, 6), the inertia (N, 2, 2) kg m^2 about the tilt axes and the velocity derivatives of
        the wrench (N, 6, 3), their rows weighted by the compensation shares."""
        env, g = self.env, self.gains
        idx = torch.as_tensor(np.asarray(env.species_index), device=self.device).long()
        eff = [of_env(env, s) for s in range(len(env.sim.species))]
        per = [allocation(e, heading=self.HOLDS_HEADING) for e in eff]

        def gather(values):
            return torch.as_tensor(np.stack(values), dtype=torch.float64, device=self.device)[idx]

        self.mass, self.frame = gather([e.mass_kg for e in eff]), gather([a.frame for a in per])
        self.inverse, self.wrench0 = gather([a.inverse for a in per]), gather([a.wrench0 for a in per])
        self.trim = gather([a.trim_action for a in per])
        share = torch.full((6, 1), g.lateral_compensation, dtype=torch.float64, device=self.device)
        share[list(LONGITUDINAL_ROWS)] = g.longitudinal_compensation
        self.velocity_derivatives = gather([e.velocity for e in eff]) * share
        inertia = torch.diag_embed(gather([e.inertia_kg_m2 for e in eff]))
        self.inertia_thrust_frame = i_t = self.frame.transpose(-1, -2) @ inertia @ self.frame
        self.inertia_tilt = i_t[:, :2, :2] - i_t[:, :2, 2:] @ i_t[:, 2:, :2] / i_t[:, 2:, 2:]

    def _build_gains(self):
        """The physical gains of gains.py's bandwidths: position stiffness k_p (N,) N/m, damping
        c_p N s/m, integral k_i N/(m s); tilt stiffness k_a (N, 2, 2) N m/rad and damping c_a
        N m s/rad about t1, t2."""
        g = self.gains
        k, c = g.second_order(g.position_hz, g.position_damping)
        self.k_p, self.c_p = k * self.mass, c * self.mass
        self.k_i = self.k_p * 2 * math.pi * g.position_integral_hz
        self.k_a, self.c_a = self._tilt_gains(g.attitude_hz)

    def _tilt_gains(self, attitude_hz: float, roll_hz: float = 0.0):
        """(stiffness N m/rad, damping N m s/rad) (N, 2, 2) of the tilt loop at attitude_hz about
        the tilt axes, about t1 at roll_hz instead where it is not 0."""
        g = self.gains
        k, c = g.second_order(attitude_hz, g.attitude_damping)
        k_a, c_a = self.inertia_tilt * k, self.inertia_tilt * c
        if roll_hz:
            k, c = g.second_order(roll_hz, g.attitude_damping)
            i_1 = self.inertia_tilt[:, 0, 0]
            k_a[:, 0, 0], c_a[:, 0, 0] = i_1 * k, i_1 * c
        return k_a, c_a

    def reset(self, mask: torch.Tensor | None = None):
        """Restart the per-episode state of the insects where mask (N,) bool (all if None)."""
        mask = torch.ones(self.env.num_envs, dtype=torch.bool, device=self.device) if mask is None else mask
        self.integral[mask] = 0.0
        self._last["step"][mask] = -2
        self._episode = torch.where(mask, self.env.episode.to(self.device), self._episode)

    def state_dict(self) -> dict:
        """The per-episode state (clones): the integral, the episode each row's state belongs to, and
        the last call's step, attitude and position (for the interval-mean rates)."""
        return {"integral": self.integral.clone(), "episode": self._episode.clone(),
                **{f"last_{k}": v.clone() for k, v in self._last.items()}}

    def load_state_dict(self, state: dict):
        self.integral.copy_(state["integral"])
        self._episode.copy_(state["episode"])
        for k in self._last:
            self._last[k].copy_(state[f"last_{k}"])

    @torch.no_grad()
    def act(self, obs=None, stochastic: bool = False,
            generator: torch.Generator | None = None) -> torch.Tensor:
        """Actions (N, 6) float64 in [-1, 1] for the env's current state (obs, stochastic and
        generator are ignored: the controller is deterministic and reads the env)."""
        env = self.env
        new = env.episode.to(self.device) != self._episode
        if bool(new.any()):
            self.reset(new)
        dt = env.period.double().to(self.device)
        self._sense(dt)
        r, p, v, w = self._motion(dt)
        e_p = env.target_m().to(self.device) - p
        self.integral += e_p * dt[:, None]
        v_b = torch.einsum("nji,nj->ni", r, v - env.sim.wind.double().to(self.device))
        moving = torch.einsum("nij,nj->ni", self.velocity_derivatives, v_b)  # (N, 6) wrench of the motion
        e_v = env.target_velocity().to(self.device) - v
        force = self._wanted_force(e_p, e_v, self._acceleration_ahead()) \
            - torch.einsum("nij,nj->ni", r, moving[:, :3])
        r_des = attitude.desired_rotation(force, self._heading_wanted(r), self.frame)
        thrust = (force * torch.einsum("nij,nj->ni", r, self.frame[..., 2])).sum(-1)
        torque = self._torque(attitude.attitude_error(r, r_des), w, moving[:, 3:])
        wrench = torch.cat([thrust[:, None], torque], -1) - self.wrench0
        return (self.trim + torch.einsum("nij,nj->ni", self.inverse, wrench)).clamp(-1.0, 1.0)

    def _sense(self, dt: torch.Tensor):
        """What a subclass reads of the env before each decision (dt (N,) s: the control period);
        here nothing."""

    def _heading_wanted(self, r: torch.Tensor) -> torch.Tensor:
        """(N,) rad: the heading of the desired attitude; the current one (the heading is free)."""
        return attitude.heading(r, self.frame)

    def _torque(self, e_b: torch.Tensor, w_b: torch.Tensor, moving_b: torch.Tensor) -> torch.Tensor:
        """(N, R - 1) N m: the torques the allocation's rows after the thrust ask for (here the tilt
        torque, about t1 and t2)."""
        return self._tilt_torque(e_b, w_b, moving_b)

    def _tilt_torque(self, e_b: torch.Tensor, w_b: torch.Tensor, moving_b: torch.Tensor,
                     k_a: torch.Tensor | None = None, c_a: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 2) N m: the torque wanted about the tilt axes t1, t2 for the attitude error e_b
        (N, 3) rad and body rates w_b (N, 3) rad/s (body frame), less the moment of the body's
        motion moving_b (N, 3) N m (body frame); k_a, c_a (N, 2, 2): the tilt loop's stiffness and
        damping (None: this controller's own)."""
        k_a = self.k_a if k_a is None else k_a
        c_a = self.c_a if c_a is None else c_a
        ft = self.frame.transpose(-1, -2)[:, :2]  # (N, 2, 3): body -> (t1, t2) components
        e_t, w_t, m_t = (torch.einsum("nij,nj->ni", ft, x) for x in (e_b, w_b, moving_b))
        return torch.einsum("nij,nj->ni", k_a, e_t) - torch.einsum("nij,nj->ni", c_a, w_t) - m_t

    def _motion(self, dt: torch.Tensor):
        """(R (N, 3, 3) body->world, position (N, 3) m, velocity (N, 3) m/s world, body rates (N, 3)
        rad/s): R and position now; velocity and rates as means over the last control interval
        where the last call was the step before (else the state's instantaneous ones)."""
        sim, last = self.env.sim, self._last
        r, p = rotation_matrices(sim.quaternion.double()), sim.position.double()
        v, w = sim.velocity.double(), sim.angular_velocity.double()
        step = self.env.steps.to(self.device)
        follows = (last["step"] + 1 == step)[:, None]
        v = torch.where(follows, (p - last["position"]) / dt[:, None], v)
        w = torch.where(follows, attitude.attitude_error(last["rotation"], r) / dt[:, None], w)
        last["step"], last["rotation"], last["position"] = step.clone(), r, p
        return r, p, v, w

    def _position_integral_gain(self) -> torch.Tensor:
        """(N,) N/(m s): the position loop's integral gain now (here the constant k_i)."""
        return self.k_i

    def _max_tilt_rad(self) -> float | torch.Tensor:
        """The largest tilt the position loop may ask for now: rad, a float or (N,) (here the
        gains' max_tilt_deg)."""
        return math.radians(self.gains.max_tilt_deg)

    def _acceleration_ahead(self) -> torch.Tensor | None:
        """(N, 3) m/s^2 world: acceleration_feedforward x the reference's acceleration over the
        feedforward_window_s from now, the second difference of its positions at now, m and 2m
        control steps ahead (2m periods the window, m >= 1): the acceleration m steps ahead, a
        lead against the commands' latch. Positions, not velocities: the real references are
        linear between their 100 Hz samples, so the velocity of a control interval jumps at each
        sample, but their positions lie within a h^2 / 8 of the smooth path. None when the share
        is 0."""
        g, env = self.gains, self.env
        if not g.acceleration_feedforward:
            return None
        period = env.period.double()
        m = torch.clamp(torch.round(g.feedforward_window_s / (2 * period)), min=1).long()
        second = env.target_ahead(2 * m) - 2 * env.target_ahead(m) + env.target_ahead(0)
        return (g.acceleration_feedforward * second / ((m * period) ** 2)[:, None]).to(self.device)

    def _wanted_force(self, e_p: torch.Tensor, e_v: torch.Tensor,
                      a_ff: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 3) N world: m (g z + a), a the position loop's acceleration (with the reference's
        acceleration a_ff (N, 3) m/s^2 ahead, if given) within its limits."""
        g, grav = self.gains, self.env.sim.gravity
        k_i, tilt = self._position_integral_gain(), self._max_tilt_rad()
        a = (self.k_p[:, None] * e_p + k_i[:, None] * self.integral + self.c_p[:, None] * e_v) \
            / self.mass[:, None]
        if a_ff is not None:
            a = a + a_ff
        top = grav * (math.tan(tilt) if isinstance(tilt, float) else torch.tan(tilt)[:, None])
        a_h = a[:, :2] * (top / a[:, :2].norm(dim=-1, keepdim=True).clamp(min=top))
        a_z = a[:, 2].clamp(-g.max_sink_g * grav, g.max_climb_g * grav)
        return self.mass[:, None] * torch.cat([a_h, (a_z + grav)[:, None]], -1)
