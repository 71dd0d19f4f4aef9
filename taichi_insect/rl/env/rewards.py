"""Reward terms as data: named term functions the environment computes inside `step`.

The env's reward is sum_i sign_i w_i r_i (`weighted_reward`) over the terms its config names
(`EnvConfig.rewards`, {name: w0}), with each raw term r_i (N,) >= 0 and its sign fixed here;
`info["reward_terms"]` holds the raw terms (N, K) in `reward_names` order. The paper's Eq 12
is the case of its five terms. The learnable weights (reward_weights.py) act on whatever terms
the config names.

The paper's terms (Lu et al. Eqs 13-17):
- goal (+, Eq 13, dimensionless, in (0, 1]): exp(-|d|^2 / (2 delta^2)), d the displacement
  to the target (m), delta in m. With a fine scale delta_f (m, per insect; our addition,
  not in the paper) it is the mean 1/2 [exp(-|d|^2/(2 delta^2)) + exp(-|d|^2/(2 delta_f^2))]:
  a wide Gaussian alone (delta = 0.3 m) is flat within a few body lengths of the goal, and
  the deterministic hoverfly policy trained on it settled 5-8 cm away from goals it had to
  reach within 2.8 cm (measured, see the policies README).
- kinematic (-, Eq 14, dimensionless): ((A - mu_A) / sd_A)^2 + ((f - mu_f) / sd_f)^2 with
  the commanded amplitude A (deg) and frequency f (Hz), averaged over the two sides.
- dynamics (-, Eq 15, m^2/s^2 + m^2/s^4): squared excursions of |v| (m/s) and |a| (m/s^2)
  outside the species' measured ranges; a is the mean acceleration over the control
  interval (velocity change / interval), which averages out the wingbeat.
- balance (-, Eq 16, rad^2/s^2 + rad^2/s^4): |w|^2 + |dw/dt|^2 + (roll rate)^2 + (roll
  acceleration)^2, body angular velocity w (rad/s), dw/dt over the control interval.
- collision (-, Eq 17, dimensionless): sum over the O nearest detected obstacle instances of
  max(0, (d_s - d_i) / d_s)^2, d_i each instance's minimum depth (m) in the image.
Shaping terms (ours, not the paper's; each measured in the policies README):
- alive (+): 1 on every step that does not terminate.
- progress (+): progress toward the target over the step per top-speed step, at most 1.
- approach (+): progress in log distance, floored at the reach radius (two body lengths).
- reach (+): 1 at the first step of an episode within the reach radius.
- finish (+): at the first step within the reach radius, the control steps left to the time
  limit (a count), else 0. With `end_at_target` the episode ends there, forfeiting the per-step
  pay of alive (1 a step) and goal (at most 1): a finish weight above their weights' sum makes
  arriving now pay more than lingering and arriving a step later, for any discount gamma < 1
  (at exactly their sum, by only (1 - gamma) of the pay ahead). Without it the per-step terms
  make a slow arrival pay (measured on the Morpho, policies README). Paid once, it is outside
  `reward_clip`, which bounds the per-step terms.
- turn (-): (1 - cos dpsi) / 2 of the heading change of the body's span axis over the step.
- hold_turn (-): the turn term on the steps after the first arrival within the reach radius
  (the holding at the target, not the steering to it).
- tracking (+, in (0, 1]): exp(-|d|^2 / (2 (sigma L)^2)), sigma the tolerance
  reward_settings.track_tolerance_body_lengths (1) in body lengths L of each insect: the goal
  term's Gaussian on the insect's own scale, the `track` task's (1 body length pays 0.61, 2 pay
  0.14, 4 (the track bound) 3e-4).
- track_velocity (+, in (0, 1]): exp(-|u|^2 / (2 s_v^2)), u = (d - d_before) / T (m/s) the
  reference's velocity over the control interval less the insect's (both as the change of
  position over the interval T, so the within-wingbeat rocking of the body's velocity averages
  out), s_v = reward_settings.track_velocity_tolerance_m_s: paid for following the reference's
  direction and speed and not only its point (the fidelity metric scores the turning rate of the
  velocity's direction, fidelity.py). Measured on the residual preset at weight 0.5: no gain in
  the turning rate's error, larger distances (docs/training.md); no preset names it.
- attitude (-): (1 - cos e) / 2 of the rotation angle e from the reference attitude (the spawn's,
  replaced by the one before a push: pushes.py), in [0, 1]: the `recover` task's.
- within_bound (+, in (0, 1]): exp(-(m / b)^2), m the error on the measure of the episode's push
  and b its recovery bound (pushes.py: the heading within 2 deg for a yaw push, the rotation angle
  within 10 deg otherwise and before any push): paid for being back where `recover` counts a
  push recovered, where the attitude term's slope has all but vanished (at 2 deg it is 3e-4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from taichi_insect.rl.env.term_order import in_registry_order


@dataclass(frozen=True)
class StepQuantities:
    """What the term functions read, for one control step of N insects (float64 tensors).

    d (N, 3) m: displacement to the target after the step; distance_before / distance_after
    (N,) m: |d| before and after; amp_deg, freq_hz (N, 2): commanded amplitude and frequency;
    stats: the species' measured statistics (dict of (N,) tensors mu_A, sd_A, mu_f, sd_f,
    v_min, v_max, a_min, a_max); speed (N,) m/s; accel (N, 3) m/s^2; omega, omega_dot (N, 3)
    rad/s, rad/s^2; near_m (N, O) m or None (no camera); sensing_m: d_s of Eq 17; delta_m,
    delta_fine_m (None or (N,)): the goal scales; terminated (N,) bool; q_before, q_after
    (N, 4) body->world quaternions (w, x, y, z); first_reach (N,) bool; top_speed_step_m,
    reach_radius_m (N,) m; approach_floor_m (N,) m or None.
    """

    d: torch.Tensor
    distance_before: torch.Tensor
    distance_after: torch.Tensor
    amp_deg: torch.Tensor
    freq_hz: torch.Tensor
    stats: dict
    speed: torch.Tensor
    accel: torch.Tensor
    omega: torch.Tensor
    omega_dot: torch.Tensor
    near_m: torch.Tensor | None
    sensing_m: float
    delta_m: float
    delta_fine_m: torch.Tensor | None
    terminated: torch.Tensor
    q_before: torch.Tensor
    q_after: torch.Tensor
    first_reach: torch.Tensor
    top_speed_step_m: torch.Tensor
    reach_radius_m: torch.Tensor
    approach_floor_m: torch.Tensor | None = None
    """(N,) m: where the approach term stops paying (None: the reach radius)."""
    steps_left: torch.Tensor | None = None
    """(N,) control steps from this step to the time limit (float; None: not known)."""
    held: torch.Tensor | None = None
    """(N,) bool: arrived within the reach radius at an earlier step of the episode (None: never)."""
    attitude_error_rad: torch.Tensor | None = None
    """(N,) rad: the rotation angle from the reference attitude (None: not tracked)."""
    bound_ratio: torch.Tensor | None = None
    """(N,) the error on the push's measure over its recovery bound (None: not tracked)."""
    track_scale_m: torch.Tensor | None = None
    """(N,) m: sigma of the `tracking` term (reward_settings.track_tolerance_body_lengths x L)."""
    d_before: torch.Tensor | None = None
    """(N, 3) m: the displacement to the target before the step (its target then)."""
    period_s: torch.Tensor | None = None
    """(N,) s: the control interval of the step."""
    track_velocity_scale_m_s: float | None = None
    """s_v of the `track_velocity` term (reward_settings.track_velocity_tolerance_m_s)."""


def goal_term(s: StepQuantities) -> torch.Tensor:
    d2 = (s.d * s.d).sum(-1)
    r = torch.exp(-d2 / (2.0 * s.delta_m * s.delta_m))
    if s.delta_fine_m is not None:
        r = 0.5 * (r + torch.exp(-d2 / (2.0 * s.delta_fine_m * s.delta_fine_m)))
    return r


def kinematic_term(s: StepQuantities) -> torch.Tensor:
    st = s.stats
    return (((s.amp_deg - st["mu_A"][:, None]) / st["sd_A"][:, None]) ** 2).mean(-1) \
        + (((s.freq_hz - st["mu_f"][:, None]) / st["sd_f"][:, None]) ** 2).mean(-1)


def _outside(x, lo, hi):
    return torch.clamp(x - hi, min=0.0) ** 2 + torch.clamp(lo - x, min=0.0) ** 2


def dynamics_term(s: StepQuantities) -> torch.Tensor:
    st = s.stats
    return _outside(s.speed, st["v_min"], st["v_max"]) + _outside(s.accel.norm(dim=-1), st["a_min"],
                                                                  st["a_max"])


def balance_term(s: StepQuantities) -> torch.Tensor:
    w, wd = s.omega, s.omega_dot
    return (w * w).sum(-1) + (wd * wd).sum(-1) + w[:, 0] ** 2 + wd[:, 0] ** 2


def collision_term(s: StepQuantities) -> torch.Tensor:
    if s.near_m is None:
        return torch.zeros_like(s.speed)
    return (torch.clamp((s.sensing_m - s.near_m) / s.sensing_m, min=0.0) ** 2).sum(-1)


def alive_term(s: StepQuantities) -> torch.Tensor:
    return (~s.terminated).to(s.speed.dtype)


def progress_term(s: StepQuantities) -> torch.Tensor:
    return progress_reward(s.distance_before, s.distance_after, s.top_speed_step_m)


def approach_term(s: StepQuantities) -> torch.Tensor:
    floor = s.reach_radius_m if s.approach_floor_m is None else s.approach_floor_m
    return approach_reward(s.distance_before, s.distance_after, floor)


def reach_term(s: StepQuantities) -> torch.Tensor:
    return s.first_reach.to(s.speed.dtype)


def finish_term(s: StepQuantities) -> torch.Tensor:
    if s.steps_left is None:
        return torch.zeros_like(s.speed)
    return torch.where(s.first_reach, s.steps_left.to(s.speed.dtype), torch.zeros_like(s.speed))


def turn_term(s: StepQuantities) -> torch.Tensor:
    return turn_cost(s.q_before, s.q_after)


def hold_turn_term(s: StepQuantities) -> torch.Tensor:
    """The turn term after the arrival: a policy trained with `turn` from the start steers less
    well, and one without it may hold its target spinning (the hoverfly's preset from scratch
    turned 142-164 deg/s, most of its episode after the arrival; policies README)."""
    if s.held is None:
        return torch.zeros_like(s.speed)
    return torch.where(s.held, turn_cost(s.q_before, s.q_after), torch.zeros_like(s.speed))


def attitude_term(s: StepQuantities) -> torch.Tensor:
    if s.attitude_error_rad is None:
        return torch.zeros_like(s.speed)
    return 0.5 * (1.0 - torch.cos(s.attitude_error_rad.to(s.speed.dtype)))


def within_bound_term(s: StepQuantities) -> torch.Tensor:
    if s.bound_ratio is None:
        return torch.zeros_like(s.speed)
    return torch.exp(-s.bound_ratio.to(s.speed.dtype) ** 2)


def tracking_term(s: StepQuantities) -> torch.Tensor:
    if s.track_scale_m is None:
        return torch.zeros_like(s.speed)
    d2 = (s.d * s.d).sum(-1)
    return torch.exp(-d2 / (2.0 * s.track_scale_m * s.track_scale_m))


def track_velocity_term(s: StepQuantities) -> torch.Tensor:
    if s.track_scale_m is None or s.d_before is None or s.track_velocity_scale_m_s is None:
        return torch.zeros_like(s.speed)
    u = (s.d - s.d_before) / s.period_s.to(s.d.dtype)[:, None]
    return torch.exp(-(u * u).sum(-1) / (2.0 * s.track_velocity_scale_m_s ** 2))


@dataclass(frozen=True)
class RewardTerm:
    """One named term: its sign in the total, its function and whether it is the paper's."""

    name: str
    sign: float
    fn: Callable[[StepQuantities], torch.Tensor]
    paper: bool
    needs_target: bool = False
    """Only for tasks with one fixed target to reach (Task.reaches_target)."""
    clipped: bool = True
    """Part of the per-step total that `reward_clip` bounds (False: added after the clip)."""


TERMS = {t.name: t for t in (
    RewardTerm("goal", 1.0, goal_term, True),
    RewardTerm("kinematic", -1.0, kinematic_term, True),
    RewardTerm("dynamics", -1.0, dynamics_term, True),
    RewardTerm("balance", -1.0, balance_term, True),
    RewardTerm("collision", -1.0, collision_term, True),
    RewardTerm("alive", 1.0, alive_term, False),
    RewardTerm("progress", 1.0, progress_term, False),
    RewardTerm("approach", 1.0, approach_term, False, needs_target=True),
    RewardTerm("reach", 1.0, reach_term, False, needs_target=True),
    RewardTerm("finish", 1.0, finish_term, False, needs_target=True, clipped=False),
    RewardTerm("turn", -1.0, turn_term, False),
    RewardTerm("hold_turn", -1.0, hold_turn_term, False, needs_target=True),
    RewardTerm("attitude", -1.0, attitude_term, False),
    RewardTerm("within_bound", 1.0, within_bound_term, False),
    RewardTerm("tracking", 1.0, tracking_term, False),
    RewardTerm("track_velocity", 1.0, track_velocity_term, False),
)}
PAPER_TERMS = tuple(n for n, t in TERMS.items() if t.paper)
PAPER_WEIGHTS = {"goal": 1.0, "kinematic": 0.02, "dynamics": 1e-4, "balance": 1e-8, "collision": 1.0}
"""Initial Eq 12 weights. The raw terms differ by orders of magnitude (balance is in
rad^2/s^4). With larger dynamics and balance weights (0.01, 1e-6) the penalties outweigh
staying airborne and PPO learns to crash early; these, with alive = 1, let the hoverfly
learn to stay up (measured, docs/training.md)."""


def term_names(weights: dict) -> tuple:
    """The named terms in the registry's order (a fixed order: checkpoints and logs rely on it)."""
    return in_registry_order("reward", weights, TERMS)


def compute_terms(names, quantities: StepQuantities) -> torch.Tensor:
    """Raw terms (N, K) of `names` for one step."""
    return torch.stack([TERMS[n].fn(quantities) for n in names], -1)


def signs_of(names) -> tuple:
    return tuple(TERMS[n].sign for n in names)


def weighted_reward(terms: torch.Tensor, weights: torch.Tensor, signs) -> torch.Tensor:
    """sum_i sign_i w_i r_i for raw terms (..., K), weights (K,) and signs (K,); returns (...)."""
    signs = torch.as_tensor(signs, dtype=terms.dtype, device=terms.device)
    return (terms * (signs * weights.to(terms.dtype).to(terms.device))).sum(-1)


def clipped_of(names) -> tuple:
    """(K,) bool: which of `names` the reward clip bounds."""
    return tuple(TERMS[n].clipped for n in names)


def progress_reward(d_before, d_after, unit_m):
    """Progress toward the target over one step, min(d_before - d_after, unit_m) / unit_m, for
    the distances to the target before and after the step (m, any shape) and unit_m one
    control period's travel at the species' top speed. Ours, not the paper's: it pays for
    progress at every distance, not only where the Gaussian r_g is steep, at most 1 per step
    (flying faster than the species' top speed earns nothing more), and moving away costs in
    full, so no closed path earns a positive sum and a whole episode earns at most
    (d_0 - d_T) / unit_m. Measured, first hoverfly `avoid` stage (policies README): without the
    cap (a potential-based (d_before - gamma d_after) / unit_m) the policy sped up to 1.3-1.7 m/s,
    above the species' 1 m/s, and collided at those speeds."""
    return torch.clamp((d_before - d_after) / unit_m, max=1.0)


def approach_reward(d_before, d_after, radius_m):
    """Progress toward the target in log distance over one step, floored at the success radius:
    log max(d_before, r) - log max(d_after, r), for distances (m, any shape) and r (m,
    broadcast). Ours, not the paper's. Its sum over an episode is log(max(d_0, r) / max(d_T,
    r)): every halving of the distance pays the same, so the last half metre pays as much as
    the course before it, and nothing is paid within r. With `observe_time` (the return ends at
    the limit) the sum is the log of how far from its target the insect is at the limit."""
    lo = torch.as_tensor(radius_m, dtype=torch.as_tensor(d_before).dtype)
    return torch.log(torch.maximum(d_before, lo)) - torch.log(torch.maximum(d_after, lo))


def turn_cost(q_before, q_after):
    """Cost of turning between two control steps, in [0, 1], for body->world unit quaternions
    (..., 4) (w, x, y, z) before and after: (1 - cos dpsi) / 2 of the change dpsi of the heading
    of the body's span axis (body y, the wings' axis), the heading of its horizontal part.
    Ours, not the paper's: a turn dpsi about the vertical costs (1 - cos dpsi) / 2 at any
    attitude, none 0 and a half turn 1; bounded, so an alive term above its weight outweighs it
    at every step, and it alone cannot make crashing early pay. The within-beat pitch swing (a
    rotation about the span axis) costs nothing, and so does a roll of a level body; a span axis
    near the vertical has no defined heading (the cost there is noisy, about 1/2 on average).
    Meant against spinning gaits (policies README: with mid-beat latches and this cost from the
    start, the Morpho `goal` policy turned 49 deg/s instead of 930)."""
    h0, h1 = span_heading(q_before), span_heading(q_after)
    cos = (h0 * h1).sum(-1) / (h0.norm(dim=-1) * h1.norm(dim=-1) + 1e-12)
    return 0.5 * (1.0 - cos)


def span_heading(q):
    """Horizontal (world x, y) part (..., 2) of the body's span axis (body y) for body->world unit
    quaternions q (..., 4) (w, x, y, z); its length is the cosine of the axis' tilt."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z)], -1)
