"""Tasks as objects (Lu et al. Sec. VI-B: beginner, intermediate, expert levels).

A task owns what differs between tasks: where an insect spawns, its target over the episode,
the time limit, the scene, the terms it sees (depth vision) and offers, and its success rule.
The env, the trainer, `eval` and the demo ask the task; no code outside this registry branches
on a task's name. `get(name)` gives the task; `TASKS` lists them.

Targets are (N, T + 1, 3) world metres sampled at the control steps; the goal term (Eq 13)
and the `d` of the observation follow them.
- hover: hold the start point.       - goal: a random point in a ball around the start.
- recover: hold the start point and attitude through a push (pushes.py; the push events name
  the axes and peaks; the recover presets push roll, pitch and yaw).
- forward: a point moving forward (+x) at the species' cruise speed.
- climb / glide: the same, climbing at 20 deg / descending at 15 deg (Morpho glide
  angles 11-18 deg, Le Roy et al. 2021); glide starts 1.5 m higher, wings may stop.
- turn: a point circling left at 90 deg/s.
- track: a reference trajectory (CSV or real flights, trajectories.py), one window of it per
  episode, started on it in its state (Track).
- avoid: the scene's goal region (with depth vision), across its obstacles.
- swarm: a world's insects swap sides of the scene through its obstacles (swarm_task.py;
  insects that share worlds, worlds.py); each arrives and leaves, or fails alone.

Success, with L the species' body length and d (m) the distance to the target at each
control step (EpisodeTracker in success.py keeps the sums):
- reach (goal, avoid): d < 2 L at some step and the episode reached the time limit (no
  crash, no leaving the scene, no divergence), without a collision.
- hold (hover): d < L at every step of the second half of the episode, reaching the limit.
- follow (forward, climb, glide, turn, track): mean d over the second half < 2 L, reaching
  the time limit.
- recovered (recover): the episode's push recovered (pushes.record: back within the bound and
  staying there as long as the real fly takes), reaching the time limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_insect.rl.env import rewards, terminations, trajectories

CLIMB_DEG, GLIDE_DEG, TURN_RATE_DEG_S = 20.0, 15.0, 90.0
GLIDE_START_HEIGHT_M = 1.5
REACH_RADIUS_BODY_LENGTHS = 2.0
"""The reach radius of the reach tasks, and the follow tasks' tolerance, in body lengths."""
TARGET_TERMS = tuple(n for registry in (terminations.TERMS, rewards.TERMS)
                     for n, term in registry.items() if term.needs_target)
"""The terms that need one fixed target to reach, as their registries mark them (`needs_target`):
the `arrival` termination and the reward terms approach, reach, finish and hold_turn; the reach
tasks offer them (Task.offers)."""


def cruise_speed(species) -> float:
    """Target speed (m/s): the middle of the species' speed range (statistics)."""
    lo, hi = species.statistics["speed_range_m_s"]
    return 0.5 * (lo + hi)


def unit_directions(u0, u1) -> np.ndarray:
    """(n, 3) directions uniform on the sphere from two (n,) uniforms."""
    z = 2 * u1 - 1
    r = np.sqrt(1 - z * z)
    return np.stack([np.cos(2 * math.pi * u0) * r, np.sin(2 * math.pi * u0) * r, z], 1)


@dataclass(frozen=True)
class TargetDraw:
    """What a task's targets of one reset may read (each task reads the one to three it needs):
    times (n, T + 1) s of the control steps, speeds (n,) m/s (the species' cruise speed), u
    (n, >= 4) uniforms of this episode, the scene, the env config, the task's prepared data
    (Task.prepare) and the species' names (n,), for the n insects being reset."""

    times: np.ndarray
    speeds: np.ndarray
    u: np.ndarray
    scene: object
    config: object
    data: dict | None = None
    species_names: tuple = ()
    goals: np.ndarray | None = None
    """(n, 3) world m: the targets the task's `arrange` gave the reset insects (else None)."""
    sel: np.ndarray | None = None
    """(n,) the sub-environments being reset (NumPy int)."""


class Task:
    """The base: a fixed target at the start, reached as `reach` tasks are, no vision."""

    name = ""
    level = "beginner"
    sees: tuple = ()
    """The image observation terms (observations.py) the task brings: on when the sensors'
    `vision` is left to the task (None). `avoid` sees `depth`."""
    start_height_m = 0.0
    """Spawn this much above the scene's spawn box."""
    random_yaw = True
    """Spawn with a yaw uniform in +-0.25 rad (else facing +x)."""
    wings_may_stop = False
    """The frequency action's range starts at 0 Hz (else at the species' lowest)."""
    reaches_target = False
    """One fixed target to reach: the reach radius applies, and the task offers the terms that
    need it (TARGET_TERMS)."""
    needs_worlds = False
    """Only for insects that share worlds (worlds.py: `simulation.insects_per_world` not 1)."""
    ends_on: tuple = ()
    """Termination terms the task always ends episodes by, besides the config's."""
    observes: tuple = ()
    """State observation terms the task always observes, besides the config's."""

    def observed(self, config) -> tuple:
        """The state terms the task observes under an env config, besides the config's (`observes`)."""
        return self.observes

    own_limits = False
    """Each episode has its own time limit (`episode_steps`): refused where insects share worlds."""
    offsets_clock = True
    """An env's first reset starts each insect's clock at a random step of the first half of its
    episode (desynchronising the batch); `track` starts its episodes at random points of their
    references instead."""

    def spawn_motion(self, d: TargetDraw, yaw: np.ndarray):
        """(yaw (M,) rad, velocity (M, 3) world m/s) the reset insects spawn with, or None: the
        drawn yaw and the spawn speed along it (events.spawn)."""
        return None

    def episode_steps(self, d: TargetDraw, limit_steps: np.ndarray, period_s: np.ndarray):
        """(M,) control steps of the reset insects' new episodes, or None: the configured limit
        limit_steps (M,) (period_s (M,) s: their control periods)."""
        return None

    def references(self, d: TargetDraw):
        """(M, 2) (reference index, start time s) of the reset insects' episodes, or None: the
        task flies no reference (events.targets keeps it in env.episode_reference, for `eval`)."""
        return None

    def arrange(self, env, sel: np.ndarray, u: np.ndarray):
        """(start (M, 3) world m, yaw (M,) rad, target (M, 3) world m) of the reset insects sel
        (M,) with their uniforms u (M, 8), where the task places a world's insects together
        (`swarm`); None: each insect spawns on its own draw and the task's `offsets` give targets."""
        return None

    @property
    def offers(self) -> tuple:
        """The terms only this kind of task can have (TARGET_TERMS for a task with one target to
        reach, else none): a config naming one of them for a task that does not offer it is refused."""
        return TARGET_TERMS if self.reaches_target else ()

    @property
    def vision(self) -> bool:
        """Depth camera on by default (the task sees an image term)."""
        return bool(self.sees)

    def scene(self, config) -> str:
        """The scene's name or path for an env config."""
        return config.scene

    def episode_limit_s(self, base_s: np.ndarray, scene, top_speed_m_s: np.ndarray) -> np.ndarray:
        """Time limit (N,) s from the configured per-species one (N,) s."""
        return base_s

    def prepare(self, config, species) -> dict | None:
        """Per-species data the targets need, built once per env (species: the env's list)."""
        return None

    def offsets(self, d: TargetDraw) -> np.ndarray:
        """Target minus start (n, T + 1, 3) m, or absolute targets where `absolute` is True."""
        return np.zeros(d.times.shape + (3,))

    absolute = False

    def targets(self, start, d: TargetDraw) -> np.ndarray:
        """Targets (n, T + 1, 3) world m for start (n, 3) m and the reset's draw."""
        off = self.offsets(d)
        return off if self.absolute else start[:, None] + off

    def success(self, tracker, truncated):
        """(N,) bool success of the episodes ending now; tracker: success.EpisodeTracker."""
        raise NotImplementedError


class ReachTask(Task):
    reaches_target = True

    def success(self, tracker, truncated):
        return tracker.reached & truncated & ~tracker.collided


class HoldTask(Task):
    def success(self, tracker, truncated):
        return tracker.hold_ok & truncated


class FollowTask(Task):
    def success(self, tracker, truncated):
        mean_d = tracker.track_sum / tracker.track_n.clamp(min=1)
        return truncated & (tracker.track_n > 0) & (mean_d < REACH_RADIUS_BODY_LENGTHS * tracker.body_length)


class Hover(HoldTask):
    name = "hover"


class Recover(Task):
    name, level = "recover", "intermediate"
    random_yaw = True

    def success(self, tracker, truncated):
        return tracker.push_recovered & truncated


class Goal(ReachTask):
    name = "goal"

    def offsets(self, d: TargetDraw):
        radius = d.config.task_options.goal_radius_m * np.cbrt(d.u[:, 2])
        point = unit_directions(d.u[:, 0], d.u[:, 1]) * radius[:, None]
        return np.broadcast_to(point[:, None], d.times.shape + (3,)).copy()


class Line(FollowTask):
    """A target moving along a straight line at the cruise speed, at `angle_deg` above the horizontal."""

    angle_deg = 0.0

    def offsets(self, d: TargetDraw):
        a = math.radians(self.angle_deg)
        out = np.zeros(d.times.shape + (3,))
        out[..., 0] = d.speeds[:, None] * d.times * math.cos(a)
        out[..., 2] = d.speeds[:, None] * d.times * math.sin(a)
        return out


class Forward(Line):
    name = "forward"


class Climb(Line):
    name, angle_deg = "climb", CLIMB_DEG


class Glide(Line):
    name, angle_deg = "glide", -GLIDE_DEG
    start_height_m = GLIDE_START_HEIGHT_M
    wings_may_stop = True


class Turn(FollowTask):
    name = "turn"

    def offsets(self, d: TargetDraw):
        w = math.radians(TURN_RATE_DEG_S)
        rho = d.speeds[:, None] / w
        out = np.zeros(d.times.shape + (3,))
        out[..., 0] = rho * np.sin(w * d.times)
        out[..., 1] = rho * (1 - np.cos(w * d.times))
        return out


class References(list):
    """The `track` task's prepared references of one env (a list of trajectories), with the hard-start
    table of each track_min_s (Track.hard_starts) built the first time a reset asks for it."""

    def table(self, min_s: float) -> tuple:
        tables = self.__dict__.setdefault("_tables", {})
        if min_s not in tables:
            tables[min_s] = Track.hard_starts(self, min_s)
        return tables[min_s]


class Track(FollowTask):
    """A reference trajectory: the species' CSV (`task_options.trajectory`, or the built-in
    synthetic one), or one of the real flight segments of DATASET:SPLIT (trajectories.py), picked
    per episode (task_options.track_order). Each episode flies one window of its reference, from a
    start time on it (task_options.track_start) to the reference's end or the configured time
    limit, whichever comes first (the episode's own limit, `episode_steps`); it starts ON the
    reference in the reference's state there: at its point (the spawn box's draw, to which the
    reference is moved), moving at its velocity, heading along its horizontal velocity (the
    drawn yaw where it is slower than HEADING_MIN_SPEED_M_S). It always ends by `track_lost`
    (farther than task_options.track_bound_body_lengths from the reference point) and observes
    `reference_ahead` (the reference's next K points). Success: the follow rule (the mean distance
    over the episode's second half below 2 body lengths, reaching the episode's limit)."""

    name, level = "track", "intermediate"
    ends_on = ("track_lost",)
    offsets_clock, own_limits = False, True

    def observed(self, config) -> tuple:
        return ("reference_ahead",) if config.task_options.track_observe_ahead else ()

    HEADING_MIN_SPEED_M_S = 0.02
    """Below this reference speed (m/s) at the start, the spawn keeps its drawn yaw."""

    def prepare(self, config, species):
        if trajectories.is_real(config.task_options.trajectory):
            segments = References(trajectories.real_flight_segments(config.task_options.trajectory))
            return {s.name: segments for s in species}
        return {s.name: References([trajectories.load_trajectory(config.task_options.trajectory
                                                                 or trajectories.builtin_trajectory(s.name))])
                for s in species}

    def windows(self, data, config, species_names, u, sel) -> list:
        """[(reference, start time s)] of the reset insects: the pick (track_order: uniform u[:, 1],
        or sub-environment sel mod R) and the start (track_start: 0, or uniform u[:, 0] over the
        reference's time less track_min_s); in the training draw (both "random") the insects with
        u[:, 8] < track_hard_share instead take a start sample weighted by hard_starts (u[:, 9])."""
        opts, out = config.task_options, []
        hard = opts.track_hard_share > 0 and opts.track_order == "random" and opts.track_start == "random"
        for i, name in enumerate(species_names):  # once per reset, per insect: references differ by species
            refs = data[name]
            if hard and u[i, 8] < opts.track_hard_share:
                out.append(self.hard_start(refs, opts.track_min_s, float(u[i, 9])))
                continue
            pick = int(sel[i]) % len(refs) if opts.track_order == "in_order" \
                else min(int(u[i, 1] * len(refs)), len(refs) - 1)
            ref = refs[pick]
            t0 = 0.0
            if opts.track_start == "random":
                t0 = float(u[i, 0]) * max(0.0, float(ref["time_s"][-1]) - opts.track_min_s)
            out.append((ref, t0))
        return out

    @staticmethod
    def hard_starts(refs: list, min_s: float) -> tuple:
        """(reference index (S,), start time (S,) s, cumulative weight (S,)) over every start sample
        of refs that leaves at least min_s to fly (the first sample of a shorter reference), each
        weighted by the mean acceleration magnitude over the min_s after it
        (trajectories.window_accelerations)."""
        index, start, weight = [], [], []
        for k, ref in enumerate(refs):
            t = ref["time_s"]
            n = max(1, int(np.searchsorted(t, t[-1] - min_s, side="right")))
            index.append(np.full(n, k))
            start.append(t[:n])
            weight.append(trajectories.window_accelerations(ref, min_s)[:n])
        return np.concatenate(index), np.concatenate(start), np.cumsum(np.concatenate(weight))

    def hard_start(self, refs: list, min_s: float, u: float) -> tuple:
        """(reference, start time s): the start sample of hard_starts(refs, min_s) at uniform u (the
        table kept with the task's prepared References, fixed for an env's life)."""
        index, start, cumulative = refs.table(min_s) if isinstance(refs, References) \
            else self.hard_starts(refs, min_s)
        j = min(int(np.searchsorted(cumulative, u * cumulative[-1], side="right")), len(index) - 1)
        return refs[int(index[j])], float(start[j])

    def _windows(self, d: TargetDraw):
        """windows() of one reset's draw, computed once for its four readers (spawn motion, targets,
        references, limits): kept in the draw's own __dict__ (the frozen dataclass's cache)."""
        if "_windows" not in d.__dict__:
            d.__dict__["_windows"] = self.windows(d.data, d.config, d.species_names, d.u, d.sel)
        return d.__dict__["_windows"]

    def offsets(self, d: TargetDraw):
        out = np.zeros(d.times.shape + (3,))
        for i, (ref, t0) in enumerate(self._windows(d)):
            out[i] = trajectories.sample_from(ref, t0, d.times[i])
        return out

    def spawn_motion(self, d: TargetDraw, yaw: np.ndarray):
        """(yaw (M,) rad, velocity (M, 3) world m/s) of the reset insects: the reference's at the start
        (None with task_options.track_spawn_moving false: at rest)."""
        if not d.config.task_options.track_spawn_moving:
            return None
        velocity = np.stack([trajectories.velocity_at(ref, t0) for ref, t0 in self._windows(d)])
        horizontal = np.hypot(velocity[:, 0], velocity[:, 1])
        heading = np.arctan2(velocity[:, 1], velocity[:, 0])
        return np.where(horizontal >= self.HEADING_MIN_SPEED_M_S, heading, yaw), velocity

    def references(self, d: TargetDraw) -> np.ndarray:
        """(M, 2): each reset insect's reference (its index in the task's list) and start time (s)."""
        refs = [d.data[name] for name in d.species_names]
        return np.array([[next(k for k, r in enumerate(rs) if r is ref), t0]
                         for rs, (ref, t0) in zip(refs, self._windows(d))], dtype=float)

    def episode_steps(self, d: TargetDraw, limit_steps: np.ndarray, period_s: np.ndarray) -> np.ndarray:
        """(M,) control steps of the reset insects' episodes: to the end of the window's reference
        (at least 1), at most the configured limit limit_steps (M,)."""
        left = np.array([float(ref["time_s"][-1]) - t0 for ref, t0 in self._windows(d)])
        return np.clip(np.floor(left / period_s + 1e-9).astype(np.int64), 1, limit_steps)


class Avoid(ReachTask):
    """The scene's goal region across its obstacles, seen with the depth camera."""

    name, level = "avoid", "expert"
    sees = ("depth",)
    random_yaw, absolute = False, True
    STAGE_SCENES = {1: "pillars", 2: "garden"}

    def scene(self, config):
        return self.STAGE_SCENES[config.task_options.stage] if config.scene == "empty" else config.scene

    def episode_limit_s(self, base_s, scene, top_speed_m_s):
        if not (len(scene.goals) and len(scene.spawns)):
            return base_s
        # long enough to cross the course at the species' top speed, with a margin
        span = np.linalg.norm(scene.goals[0, :3] - scene.spawns[:, :, :].mean((0, 1)))
        return np.maximum(base_s, 1.5 * span / np.maximum(top_speed_m_s, 1e-6))

    def offsets(self, d: TargetDraw):
        goals, u = d.scene.goals, d.u
        pick = np.minimum((u[:, 3] * len(goals)).astype(int), len(goals) - 1)
        centre, radius = goals[pick, :3], goals[pick, 3]
        r = radius * np.cbrt(u[:, 2])
        off = np.stack([np.cos(2 * math.pi * u[:, 0]), np.sin(2 * math.pi * u[:, 0]),
                        2 * u[:, 1] - 1], 1) * r[:, None] * np.array([1, 1, 0.5])
        return np.broadcast_to((centre + off)[:, None], d.times.shape + (3,)).copy()


from taichi_insect.rl.env.swarm_task import Swarm  # noqa: E402  (it builds on ReachTask above)

_REGISTRY = {t.name: t for t in (Hover(), Forward(), Climb(), Glide(), Turn(), Goal(), Track(), Avoid(),
                                  Recover(), Swarm())}
TASKS = tuple(_REGISTRY)
LEVELS = {lv: tuple(n for n, t in _REGISTRY.items() if t.level == lv)
          for lv in ("beginner", "intermediate", "expert")}


def get(name) -> Task:
    """The registered task of a name (a Task passes through), else a ValueError naming the allowed."""
    if isinstance(name, Task):
        return name
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"task {name!r} unknown; allowed: {', '.join(TASKS)}") from None
