"""Curriculum tasks as target paths (Lu et al. Sec. VI-B, beginner/intermediate/expert).

Every task gives each sub-environment a target position over its episode, sampled at the
control steps: (N, T + 1, 3) world metres. The goal term of the reward (Eq 13) and the
`d` of the observation follow it.
- hover: hold the start point.       - goal: a random point in a ball around the start.
- forward: a point moving forward (+x) at the species' cruise speed.
- climb / glide: the same, climbing at 20 deg / descending at 15 deg (Morpho glide
  angles 11-18 deg, Le Roy et al. 2021); glide starts 1.5 m higher, wings may stop.
- turn: a point circling left at 90 deg/s.
- track: a reference trajectory (CSV, see trajectories.py) from the start point.
- avoid: the scene's goal region (with depth vision), across its obstacles.
"""

from __future__ import annotations

import math

import numpy as np

from taichi_insect.rl import trajectories

CLIMB_DEG, GLIDE_DEG, TURN_RATE_DEG_S = 20.0, 15.0, 90.0
GLIDE_START_HEIGHT_M = 1.5


def cruise_speed(species) -> float:
    """Target speed (m/s): the middle of the species' speed range (statistics)."""
    lo, hi = species.statistics["speed_range_m_s"]
    return 0.5 * (lo + hi)


def start_offset(task: str) -> np.ndarray:
    return np.array([0.0, 0.0, GLIDE_START_HEIGHT_M]) if task == "glide" else np.zeros(3)


def target_paths(task, start, times, speeds, u, scene=None, goal_radius=0.5, track=None):
    """Targets (N, T + 1, 3) for start (N, 3), times (N, T + 1) s, speeds (N,) m/s.

    u: (N, >= 4) uniforms of this episode (goal sampling); track: per-env list of
    trajectory dicts (track task).
    """
    n, steps = times.shape
    s = speeds[:, None]
    fwd = np.zeros((n, steps, 3))
    if task in ("hover",):
        pass
    elif task == "goal":
        direction = np.stack([np.cos(2 * math.pi * u[:, 0]) * np.sqrt(1 - (2 * u[:, 1] - 1) ** 2),
                              np.sin(2 * math.pi * u[:, 0]) * np.sqrt(1 - (2 * u[:, 1] - 1) ** 2),
                              2 * u[:, 1] - 1], 1)
        radius = goal_radius * np.cbrt(u[:, 2])
        fwd[:] = (direction * radius[:, None])[:, None]
    elif task in ("forward", "climb", "glide"):
        ang = {"forward": 0.0, "climb": CLIMB_DEG, "glide": -GLIDE_DEG}[task]
        a = math.radians(ang)
        fwd[..., 0] = s * times * math.cos(a)
        fwd[..., 2] = s * times * math.sin(a)
    elif task == "turn":
        w = math.radians(TURN_RATE_DEG_S)
        rho = speeds[:, None] / w
        fwd[..., 0] = rho * np.sin(w * times)
        fwd[..., 1] = rho * (1 - np.cos(w * times))
    elif task == "track":
        for i in range(n):  # once per reset, per env: trajectories differ by species
            fwd[i] = trajectories.sample(track[i], times[i])
    elif task == "avoid":
        goals = scene.goals
        pick = np.minimum((u[:, 3] * len(goals)).astype(int), len(goals) - 1)
        centre, radius = goals[pick, :3], goals[pick, 3]
        r = radius * np.cbrt(u[:, 2])
        off = np.stack([np.cos(2 * math.pi * u[:, 0]), np.sin(2 * math.pi * u[:, 0]),
                        2 * u[:, 1] - 1], 1) * r[:, None] * np.array([1, 1, 0.5])
        return np.broadcast_to((centre + off)[:, None], (n, steps, 3)).copy()
    else:
        raise ValueError(f"unknown task {task!r}")
    return start[:, None] + fwd
