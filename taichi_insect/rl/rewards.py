"""Reward terms of Lu et al. Eqs 13-17 (the weights of Eq 12 are applied by the caller).

All inputs are (N, ...) torch tensors; returns (N, 5) raw terms
[r_g, r_k, r_d, r_b, r_c]; the total of Eq 12 is w_g r_g - w_k r_k - w_d r_d - w_b r_b - w_c r_c.
- r_g (Eq 13, dimensionless, in (0, 1]): exp(-|d|^2 / (2 delta^2)), d the displacement
  to the target (m), delta in m. With a fine scale delta_f (m, per insect; our addition,
  not in the paper) it is the mean 1/2 [exp(-|d|^2/(2 delta^2)) + exp(-|d|^2/(2 delta_f^2))]:
  a wide Gaussian alone (delta = 0.3 m) is flat within a few body lengths of the goal, and
  the deterministic hoverfly policy trained on it settled 5-8 cm away from goals it had to
  reach within 2.8 cm (measured, see the policies README).
- r_k (Eq 14, dimensionless): ((A - mu_A) / sd_A)^2 + ((f - mu_f) / sd_f)^2 with the
  commanded amplitude A (deg) and frequency f (Hz), averaged over the two sides.
- r_d (Eq 15, m^2/s^2 + m^2/s^4): squared excursions of |v| (m/s) and |a| (m/s^2)
  outside the species' measured ranges; a is the mean acceleration over the control
  interval (velocity change / interval), which averages out the wingbeat.
- r_b (Eq 16, rad^2/s^2 + rad^2/s^4): |w|^2 + |dw/dt|^2 + (roll rate)^2 + (roll
  acceleration)^2, body angular velocity w (rad/s), dw/dt over the control interval.
- r_c (Eq 17, dimensionless): sum over the O nearest detected obstacle instances of
  max(0, (d_s - d_i) / d_s)^2, d_i each instance's minimum depth (m) in the image.
"""

from __future__ import annotations

import torch


def reward_terms(d, amp_deg, freq_hz, stats, speed, accel, omega, omega_dot, near_m, d_s, delta,
                 delta_fine=None):
    """stats: dict of (N,) tensors mu_A, sd_A, mu_f, sd_f, v_min, v_max, a_min, a_max;
    delta_fine: None or an (N,) tensor (m)."""
    d2 = (d * d).sum(-1)
    r_g = torch.exp(-d2 / (2.0 * delta * delta))
    if delta_fine is not None:
        r_g = 0.5 * (r_g + torch.exp(-d2 / (2.0 * delta_fine * delta_fine)))
    r_k = (((amp_deg - stats["mu_A"][:, None]) / stats["sd_A"][:, None]) ** 2).mean(-1) \
        + (((freq_hz - stats["mu_f"][:, None]) / stats["sd_f"][:, None]) ** 2).mean(-1)
    a = accel.norm(dim=-1)

    def outside(x, lo, hi):
        return torch.clamp(x - hi, min=0.0) ** 2 + torch.clamp(lo - x, min=0.0) ** 2

    r_d = outside(speed, stats["v_min"], stats["v_max"]) + outside(a, stats["a_min"], stats["a_max"])
    r_b = (omega * omega).sum(-1) + (omega_dot * omega_dot).sum(-1) + omega[:, 0] ** 2 + omega_dot[:, 0] ** 2
    if near_m is None:
        r_c = torch.zeros_like(r_g)
    else:
        r_c = (torch.clamp((d_s - near_m) / d_s, min=0.0) ** 2).sum(-1)
    return torch.stack([r_g, r_k, r_d, r_b, r_c], -1)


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
    attitude, none 0 and a half turn 1; bounded, so an alive bonus above its weight outweighs it
    at every step, and it alone cannot make crashing early pay. The within-beat pitch swing (a
    rotation about the span axis) costs nothing, and so does a roll of a level body; a span axis
    near the vertical has no defined heading (the cost there is noisy, about 1/2 on average).
    Meant against spinning gaits. With commands latched once per wingbeat it did not remove the
    Morpho's (260 deg/s); with mid-beat latches and this cost from the start, the shipped Morpho
    `goal` policy turns 49 deg/s (policies README). Two forms were tried first: the same change
    weighted by the axis' horizontal length, which a fine-tune evaded by rolling, and the twist
    about the vertical of the rotation between the steps, which the beat-to-beat pitch and roll
    wobble dominated."""
    h0, h1 = span_heading(q_before), span_heading(q_after)
    cos = (h0 * h1).sum(-1) / (h0.norm(dim=-1) * h1.norm(dim=-1) + 1e-12)
    return 0.5 * (1.0 - cos)


def span_heading(q):
    """Horizontal (world x, y) part (..., 2) of the body's span axis (body y) for body->world unit
    quaternions q (..., 4) (w, x, y, z); its length is the cosine of the axis' tilt."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z)], -1)
