"""The sections of `EnvConfig`: one frozen dataclass per part of the env (simulation, sensors,
observation, action, termination, events, task options, reward settings), each checking its own
fields. A preset gives a section as a table (`[env.observation]`), the command line as a dotted
key (`--set env.action.term=extended`); the flat keys of older settings map onto them
(config_migration.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

from taichi_insect.physics.kinematics import LATCHES_PER_WINGBEAT
from taichi_insect.rl.env import actions, events, observations, terminations
from taichi_insect.rl.env.config_checks import check_field_types, checked_replace
from taichi_insect.rl.env.term_order import in_registry_order

# Control interval (baseline wingbeats) per species: tens to a few hundred decisions per
# episode. Hoverfly 4 beats = 21.5 ms; Morpho 1 beat = 154 ms; bumblebee 4 beats = 26 ms;
# fruit fly 4 beats = 18 ms.
# The paper's scheme is the default; the shipped Morpho policies decide every half beat
# (control_wingbeats 0.5) with latches_per_wingbeat 2 and the phase observed (policies README).
DEFAULT_CONTROL_WINGBEATS = {"hoverfly": 4.0, "morpho": 1.0, "bumblebee": 4.0, "drosophila": 4.0}
DEFAULT_EPISODE_S = {"hoverfly": 2.0, "morpho": 6.0, "bumblebee": 2.0, "drosophila": 2.0}
MAX_INSECTS_PER_WORLD = 2**18
"""The most insects simulation.insects_per_world may name (the env's largest batch)."""
MAX_NEIGHBOURS, MAX_NEIGHBOUR_RANGE_M = 64, 100.0
"""The bounds of observation.neighbours and observation.neighbour_range_m (m)."""
MAX_EPISODE_S = 3600.0
"""The longest episode time limit (s): an hour of flight, over 10^5 control steps for every species."""


class Section:
    """What every section shares: replace() refusing unknown names (lists read as tuples)."""

    def replace(self, **overrides):
        name = type(self).__name__
        return checked_replace(self, f"{name} setting", {k: tuple(v) if isinstance(v, list) else v
                                                          for k, v in overrides.items()})


@dataclass(frozen=True)
class SimulationConfig(Section):
    """How the insects are simulated."""

    model: str = "full"
    """Aerodynamic model: full (the paper's), qs, qs_am (its ablations) or qsm
    (taichi_insect/physics/qsm.py)."""
    kinematics: str = "fourier"
    """Wingbeat model: fourier (Eqs 1-2) or cosine (ablation)."""
    control_wingbeats: dict = field(default_factory=lambda: dict(DEFAULT_CONTROL_WINGBEATS))
    """Control interval per species in baseline wingbeats (others: 2)."""
    latches_per_wingbeat: dict = field(default_factory=dict)
    """Command latches per wingbeat per species (others: 1, the paper's scheme): 2 latches the
    commands at mid-beat too, so that each half-stroke can be set apart (use with
    control_wingbeats 0.5 and the phase observed). Our option, not the paper's."""
    wind: dict | None = None
    """The world's wind field as a table {kind = ..., field = value}: still, uniform, gust,
    turbulence, vortex_street or sum (taichi_insect/wind/, docs/wind.md; the disturbed world's
    default is {kind = "turbulence"}: integral length scale 0.1 m, intensity 0.3 of a 0.5 m/s mean
    wind in a horizontal direction drawn per episode). None: the scene's [wind] table, else still
    air (world.py)."""
    insects_per_world: int = 1
    """Insects that share a world (insect_world.py): insect n is in world n // insects_per_world and
    meets (touches, sees as a neighbour) only the insects of its own; 1: every insect alone (no
    insect grid, nothing computed); 0: all num_envs insects in one world; else it divides num_envs."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"insects_per_world": (0, MAX_INSECTS_PER_WORLD)})
        if self.wind is not None:
            from taichi_insect.wind import build_wind

            if not isinstance(self.wind, dict):
                raise ValueError(f"env setting simulation.wind must be a table with a 'kind'; "
                                 f"got {self.wind!r:.80}")
            build_wind(self.wind, 1)  # refuses a bad table, naming the field
        for name, value in self.control_wingbeats.items():
            if not 0 < value <= 1000.0:
                raise ValueError(f"env setting control_wingbeats[{name!r}] must lie in (0, 1000]; "
                                 f"got {value!r}")
        for name, n_latch in self.latches_per_wingbeat.items():
            if n_latch not in LATCHES_PER_WINGBEAT:
                raise ValueError(f"latches_per_wingbeat[{name!r}] is {n_latch!r}; allowed: "
                                 f"{' or '.join(map(str, LATCHES_PER_WINGBEAT))}")


@dataclass(frozen=True)
class SensorConfig(Section):
    """The depth camera (the contact checker has no settings)."""

    vision: bool | None = None
    """Depth camera on (default: the task's, on for `avoid` only); its image is the `depth` term."""
    image_size: int = 32
    """Depth image H = W (the paper uses 64; 32 keeps CPU training fast)."""
    fov_deg: float = 90.0
    """Camera field of view, both axes (deg)."""
    depth_range_m: float = 3.0
    """Camera far range (depth 1 = nothing within it), m."""
    nearest_obstacles: int = 4
    """O of Eq 17: obstacle instances taken from the depth image."""
    state_noise: dict = field(default_factory=dict)
    """Gaussian noise on the state observation: {term: standard deviation in the term's unit}
    (sensor_noise.py); empty: none."""
    depth_noise: float = 0.0
    """Standard deviation of additive Gaussian noise on each depth pixel (image units, in [0, 1])."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"depth_noise": (0.0, 1.0), "image_size": (4, 1024),
                                                "fov_deg": (1.0, 179.0),
                                                "depth_range_m": (1e-3, None), "nearest_obstacles": (0, 64)})
        state_terms = [n for n, t in observations.TERMS.items() if not t.image]
        for name, sd in self.state_noise.items():
            if name not in state_terms:
                raise ValueError(f"env setting state_noise names {name!r}, not a state observation term; "
                                 f"allowed: {', '.join(state_terms)}")
            if not 0 <= sd <= 1e3:
                raise ValueError(f"env setting state_noise[{name!r}] must lie in [0, 1000]; got {sd!r}")


@dataclass(frozen=True)
class ObservationConfig(Section):
    """The observation's terms (observations.py)."""

    state: tuple = observations.DEFAULT_STATE
    """The terms of `state`, concatenated (and kept) in the registry's order; the paper's state is
    observations.PAPER_STATE. (The `depth` image is on with the sensors' vision.)"""
    target_max_m: float = 0.5
    """Cap on the length of the observed target displacement (m; 0: no cap). The `goal` task's
    goals lie within goal_radius_m, so a policy trained there sees every farther target
    (`avoid`: about 7 m away) as a waypoint 0.5 m ahead in its direction instead of an input far
    outside its training range. Our addition, not in the paper."""
    neighbours: int = 4
    """K of the `neighbours` term: the nearest other insects of the world observed (7 numbers each)."""
    neighbour_range_m: float = 1.0
    """R of the `neighbours` term (m): insects farther than this (centre to centre) are not seen."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"neighbours": (1, MAX_NEIGHBOURS),
                                                "neighbour_range_m": (1e-3, MAX_NEIGHBOUR_RANGE_M)})
        state_terms = {n: t for n, t in observations.TERMS.items() if not t.image}
        object.__setattr__(self, "state", in_registry_order("observation", self.state, state_terms))
        if not self.target_max_m >= 0:
            raise ValueError(f"target_observation_max_m must be >= 0 (got {self.target_max_m})")


@dataclass(frozen=True)
class ActionConfig(Section):
    """The action term (actions.py) and its ranges."""

    term: str = "paper"
    """paper (A_l, A_r, f_l, f_r), extended (plus the stroke-mean offsets o_l, o_r), symmetric
    (the extended six as mean and bounded half-difference pairs) or steering (the extended six
    plus the stroke plane's inclination p_l, p_r and the feathering bias r_l, r_r)."""
    asymmetry_range: float = 0.25
    """`symmetric`: the largest half-difference between the sides, in action units ([-1, 1] spans
    each command's range); 0.25 lets the sides differ by a quarter of the range."""
    stroke_offset_range_deg: float = 15.0
    """o in [-1, 1] maps to +/- this stroke-mean offset (deg; positive shifts the stroke toward
    the tail, pitching the nose down)."""
    stroke_plane_range_deg: float = 20.0
    """`steering`: p in [-1, 1] maps to +/- this inclination of the stroke plane (deg)."""
    feathering_range_deg: float = 20.0
    """`steering`: r in [-1, 1] maps to +/- this feathering bias (deg, added to the rotation)."""
    residual: str = ""
    """A controller the actions correct (residual.py: "tracking", the hand-written cascade of
    rl/baselines, with the `extended` term; "": none, the actions command the wings alone)."""
    residual_scale: float = 0.25
    """s of residual.py: the policy's action a in [-1, 1] adds s a to the controller's."""
    delay_ms: tuple = (0.0, 0.0)
    """The muscle-response delay (ms): each episode's drawn uniformly in [lo, hi], applied in whole
    control intervals (action_delay.py); a fly's is about 5 ms (Beatus et al. 2015). (0, 0): none."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"stroke_offset_range_deg": (0.0, 90.0),
                                                "stroke_plane_range_deg": (0.0, 60.0),
                                                "feathering_range_deg": (0.0, 45.0)})
        d = self.delay_ms
        if len(d) != 2 or not 0 <= d[0] <= d[1] <= 50:
            raise ValueError(f"env setting delay_ms must be [lo, hi] ms with 0 <= lo <= hi <= 50; "
                             f"got {list(d)!r}")
        from taichi_insect.rl.env.residual import RESIDUAL_BASES

        if self.residual and self.residual not in RESIDUAL_BASES:
            raise ValueError(f"env setting action.residual {self.residual!r} unknown; allowed: "
                             f"{', '.join(RESIDUAL_BASES)} or \"\" (none)")
        from taichi_insect.rl.env.residual import RESIDUAL_TERMS

        if self.residual and self.term not in RESIDUAL_TERMS[self.residual]:
            raise ValueError(f"env setting action.residual {self.residual!r} needs action.term in "
                             f"{list(RESIDUAL_TERMS[self.residual])!r} (got {self.term!r})")
        if not 0 < self.residual_scale <= 2:
            raise ValueError(f"env setting residual_scale must lie in (0, 2]; got {self.residual_scale!r}")
        if self.term not in actions.TERMS:
            raise ValueError(f"action term (action_set) {self.term!r} unknown; allowed: "
                             f"{', '.join(actions.TERMS)}")
        if not 0 < self.asymmetry_range <= 1:
            raise ValueError(f"asymmetry_range must be in (0, 1] (got {self.asymmetry_range})")


@dataclass(frozen=True)
class TerminationConfig(Section):
    """What ends an episode (terminations.py) and its time limit (the truncation)."""

    terms: tuple = terminations.DEFAULT_TERMS
    """The termination terms; `arrival` (formerly end_at_target) ends a reach task at the first
    step within the reach radius, a success. For insects that cannot hover (the Morpho needs
    about 0.7 m/s on physics v2) flying on past the target means turning back inside the scene;
    pair it with the `finish` reward term. Our option, not the paper's."""
    max_speed_m_s: float = 20.0
    """Divergence: |v| above this ends the episode (terminated) and resets the insect."""
    max_rate_rad_s: float = 2000.0
    """Divergence: |omega| above this (rad/s)."""
    episode_seconds: dict = field(default_factory=lambda: dict(DEFAULT_EPISODE_S))
    """Time limit per species (s) (others: 2); `avoid` extends it to 1.5 x the course length over
    the species' top speed."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"max_speed_m_s": (1e-6, None),
                                                "max_rate_rad_s": (1e-6, None)})
        object.__setattr__(self, "terms", in_registry_order("termination", self.terms, terminations.TERMS))
        for name, value in self.episode_seconds.items():
            if not 0 < value <= MAX_EPISODE_S:
                raise ValueError(f"env setting episode_seconds[{name!r}] must lie in (0, {MAX_EPISODE_S:g}]; "
                                 f"got {value!r}")


@dataclass(frozen=True)
class EventConfig(Section):
    """What a reset does (events.py)."""

    reset: tuple = tuple(events.TERMS)
    """The reset events, run in the registry's order."""
    spawn_speed_m_s: dict = field(default_factory=dict)
    """Spawn speed per species (m/s; others: 0, at rest): level flight along the spawn heading, at
    the body pitch and wingbeat frequency (within the species' range) of the full trim at that
    speed (trim.solve; physics v2), an airspeed: in wind the insect moves with the air at the spawn
    plus this speed (world.carry_in_flight_spawns). For insects that cannot hover (the Morpho trims
    in range only from about 0.7 m/s on physics v2). Our option, not the paper's."""
    spawn_into_wind: bool = False
    """Insects spawned at rest start holding their station in the wind: facing the horizontal air
    at the spawn, at the body pitch and frequency of level flight at that airspeed, at rest over
    the ground (world.face_the_wind; in still air, or air below 0.05 m/s, the spawn is as without
    it). Our option, for tasks that hold a point in wind (`recover`)."""
    push_peak_deg: dict = field(default_factory=dict)
    """The `push` event (pushes.py): the axes pushed (roll, pitch, yaw) and each one's largest peak
    (deg, in (0, 170]), the attitude error a pulse of one wingbeat would reach with the wingbeat
    held and no control; each episode pushes one of them (uniformly), with a peak uniform in
    [push_min_fraction x largest, largest] and a random sign. Empty: no pushes. The issue's
    targets: roll 100, pitch 40, yaw 90."""
    push_min_fraction: float = 0.25
    """The smallest push's peak as a fraction of the axis's largest."""
    push_start_s: tuple = (0.1, 0.2)
    """The pulse starts at a time uniform in [t0, t1] s after the reset."""
    randomise: dict = field(default_factory=dict)
    """Domain randomisation of the body (randomisation.py): {mass, inertia, wing: half-width r in
    (0, 0.5]}, each factor drawn per episode uniformly in [1 - r, 1 + r]. Empty: none."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"push_min_fraction": (1e-3, 1.0)})
        from taichi_insect.rl.env.push_calibration import AXES

        for axis, peak in self.push_peak_deg.items():
            if axis not in AXES:
                raise ValueError(f"env setting push_peak_deg names axis {axis!r}; allowed: {', '.join(AXES)}")
            if not 0 < peak <= 170:
                raise ValueError(f"env setting push_peak_deg[{axis!r}] must lie in (0, 170] deg; "
                                 f"got {peak!r}")
        from taichi_insect.rl.env.randomisation import FACTORS, MAX_HALF_WIDTH

        for name, r in self.randomise.items():
            if name not in FACTORS or not 0 <= r <= MAX_HALF_WIDTH:
                raise ValueError(f"env setting randomise[{name!r}]: allowed factors {', '.join(FACTORS)}, "
                                 f"each a half-width in [0, {MAX_HALF_WIDTH}]; got {r!r}")
        t = self.push_start_s
        if len(t) != 2 or not 0 <= t[0] <= t[1] <= MAX_EPISODE_S:
            raise ValueError(f"env setting push_start_s must be [t0, t1] with 0 <= t0 <= t1 s; "
                             f"got {list(t)!r}")
        object.__setattr__(self, "reset", in_registry_order("event", self.reset, events.TERMS))
        for name, value in self.spawn_speed_m_s.items():  # finite numbers: check_field_types
            if not 0 <= value <= 10:
                raise ValueError(f"env setting spawn_speed_m_s[{name!r}] must be a number in [0, 10] m/s; "
                                 f"got {value!r}")


@dataclass(frozen=True)
class TaskOptions(Section):
    """Settings single tasks read (tasks.py)."""

    stage: int = 1
    """`avoid` stage: 1 = pillars (cylinders, cubes), 2 = garden (trees, flowers)."""
    goal_radius_m: float = 0.5
    """`goal`: goals uniform in a ball of this radius around the start (m)."""
    trajectory: str | None = None
    """`track`: CSV path of a reference trajectory (default: the species' synthetic one), or
    DATASET:SPLIT for the real flight segments of a track dataset (`flydra:train`,
    `flydra:test`, `mosquito:all`; trajectories.py), one picked per episode."""
    track_order: str = "random"
    """`track`: which reference an episode flies: "random" (uniform over the references, the
    training draw) or "in_order" (sub-environment i flies reference i mod R: `eval` covers every
    held-out reference once with as many episodes as references)."""
    track_start: str = "beginning"
    """`track`: where on its reference an episode starts: "beginning", or "random" (uniform over
    the reference's time, leaving at least track_min_s to fly; the training draw, so a policy
    meets every part of a reference, not only beginnings)."""
    track_min_s: float = 0.2
    """`track` with track_start "random": the least reference time (s) left to fly from the start."""
    track_hard_share: float = 0.0
    """`track` with track_order and track_start "random" (the training draw): the share of episodes
    whose window is drawn weighted by how hard it is instead of uniformly: a start sample of any
    reference, with a probability proportional to the mean magnitude of the reference's
    acceleration over the track_min_s after it (trajectories.window_accelerations), so that the
    few aggressive manoeuvres of a training set are met more often (0: every window uniform;
    prioritised sampling of hard motions: Peng et al. 2018, DeepMimic). Eval (in_order,
    beginning) never reads it."""
    track_bound_body_lengths: float = 4.0
    """`track`: the `track_lost` termination ends an episode when the insect is farther than this
    many body lengths from its reference point (the fruit fly: 4 x 2.5 mm = 1 cm; flybody resets
    its fly at 2 cm, Vaxenburg et al. 2025)."""
    track_spawn_moving: bool = True
    """`track`: the episode starts in the reference's state (its velocity, heading along it);
    false: at rest with the drawn yaw, as the other tasks start (the ablation's choice)."""
    track_observe_ahead: bool = True
    """`track`: the task observes `reference_ahead` (false: only what observation.state names)."""
    track_ahead: int = 5
    """`track`: K, the reference points ahead the `reference_ahead` term observes (flybody's flight
    imitation shows 5)."""
    track_ahead_s: float = 0.01
    """`track`: the spacing (s) of those points: the k-th is the reference k x track_ahead_s ahead
    of the current time (0.01 s = one sample of the 100 Hz flydra tracks)."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"goal_radius_m": (0.0, None), "track_min_s": (0.0, 60.0),
                                                "track_hard_share": (0.0, 1.0),
                                                "track_bound_body_lengths": (0.1, 1e6),
                                                "track_ahead": (1, 64), "track_ahead_s": (1e-4, 1.0)})
        if self.stage not in (1, 2):
            raise ValueError("stage must be 1 or 2")
        for name, allowed in (("track_order", ("random", "in_order")),
                              ("track_start", ("beginning", "random"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"env setting {name} must be one of {', '.join(allowed)}; "
                                 f"got {getattr(self, name)!r}")


@dataclass(frozen=True)
class RewardSettings(Section):
    """The reward terms' scales and the clip of their total (rewards.py, reward_total.py)."""

    clip: float | None = 10.0
    """The step's total reward is clipped to [-clip, clip] (None: off). A tumbling insect pays
    r_b ~ 1e8 rad^2/s^4 (w_b r_b ~ 80 per step) against r_g <= 1; the clip keeps value targets in
    range. The raw terms are not clipped."""
    goal_delta_m: float = 0.3
    """delta of Eq 13 (m)."""
    goal_fine_delta_body_lengths: float = 2.0
    """Fine scale of r_g in body lengths of each insect (0: the paper's single Gaussian);
    2 = the goal success radius."""
    approach_floor_body_lengths: float = 2.0
    """Where the `approach` term stops paying, in body lengths (default: the reach radius); a
    floor inside the radius keeps the deterministic policy aiming into it (docs/policies.md)."""
    sensing_range_m: float = 1.0
    """d_s of Eq 17 (m)."""
    track_tolerance_body_lengths: float = 1.0
    """sigma of the `tracking` term in body lengths: exp(-d^2 / (2 (sigma L)^2)) of the distance d
    to the reference point (1 body length: the issue's median-error target)."""
    track_velocity_tolerance_m_s: float = 0.05
    """s_v of the `track_velocity` term (m/s): exp(-u^2 / (2 s_v^2)) of the difference u between
    the reference's velocity and the insect's over the control interval (0.05 m/s: a fifth of the
    held-out fruit-fly flights' median speed, about 0.25 m/s)."""

    def __post_init__(self):
        check_field_types(self, "env setting", {"sensing_range_m": (0.0, None),
                                                "approach_floor_body_lengths": (1e-3, None),
                                                "track_tolerance_body_lengths": (1e-3, 1e3),
                                                "track_velocity_tolerance_m_s": (1e-4, 1e2)})
        if self.clip is not None and not self.clip > 0:
            raise ValueError(f"env setting reward_clip must be > 0 or None; got {self.clip!r}")
        if not (self.goal_delta_m > 0 and self.goal_fine_delta_body_lengths >= 0):
            raise ValueError("goal_delta_m must be > 0 and goal_fine_delta_body_lengths >= 0 "
                             f"(got {self.goal_delta_m}, {self.goal_fine_delta_body_lengths})")
