"""Environment configuration: a frozen dataclass, overridable from the CLI or a preset's
`[env]` table (recipes/presets.py)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from taichi_insect.physics.kinematics import LATCHES_PER_WINGBEAT
from taichi_insect.rl.env import tasks as task_registry
from taichi_insect.rl.env.config_checks import check_field_types, checked_replace  # noqa: F401 (re-exported)
from taichi_insect.rl.env.rewards import PAPER_WEIGHTS, TERMS, term_names

TASKS, LEVELS = task_registry.TASKS, task_registry.LEVELS

# Control interval (baseline wingbeats) per species: tens to a few hundred decisions per
# episode. Hoverfly 4 beats = 21.5 ms; Morpho 1 beat = 154 ms; bumblebee 4 beats = 26 ms;
# fruit fly 4 beats = 18 ms.
# The paper's scheme is the default; the shipped Morpho policies decide every half beat
# (control_wingbeats 0.5) with latches_per_wingbeat 2 and observe_phase (policies README).
DEFAULT_CONTROL_WINGBEATS = {"hoverfly": 4.0, "morpho": 1.0, "bumblebee": 4.0, "drosophila": 4.0}
DEFAULT_EPISODE_S = {"hoverfly": 2.0, "morpho": 6.0, "bumblebee": 2.0, "drosophila": 2.0}
# Physics versions: the simulator's dynamics and the species files they fly. v1 is the first
# milestone's (rigid body, massless wings, the species files frozen in data/species/legacy/v1),
# kept so that every policy flies on the physics it was trained on; v2 is flight dynamics v2
# (taichi_insect/kernels/coupled.py) with the current species files.
PHYSICS_DYNAMICS = {"v1": "rigid", "v2": "coupled"}


MAX_EPISODE_S = 3600.0
"""The longest episode time limit (s): an hour of flight, over 10^5 control steps for every species."""
MAX_NUM_ENVS = 2**18
"""The largest batch the env builds (about 2.3 GB of state and observation buffers)."""


@dataclass(frozen=True)
class EnvConfig:
    """Settings of `InsectVectorEnv` (SI units)."""

    task: str = "goal"
    """One of TASKS (tasks.py)."""
    species: tuple = ("hoverfly",)
    """Species names or paths; sub-environment i flies species[i % len(species)]."""
    num_envs: int = 64
    """N, one insect per sub-environment, all in one scene."""
    scene: str = "empty"
    """Scene name or path (`avoid` picks its stage's scene when this is `empty`)."""
    stage: int = 1
    """`avoid` stage: 1 = pillars (cylinders, cubes), 2 = garden (trees, flowers)."""
    vision: bool | None = None
    """Depth camera on (default: the task's, on for `avoid` only)."""
    image_size: int = 32
    """Depth image H = W (the paper uses 64; 32 keeps CPU training fast)."""
    fov_deg: float = 90.0
    """Camera field of view, both axes (deg)."""
    depth_range_m: float = 3.0
    """Camera far range (depth 1 = nothing within it), m."""
    sensing_range_m: float = 1.0
    """d_s of Eq 17 (m)."""
    nearest_obstacles: int = 4
    """O of Eq 17: obstacle instances taken from the depth image."""
    control_wingbeats: dict = field(default_factory=lambda: dict(DEFAULT_CONTROL_WINGBEATS))
    """Control interval per species in baseline wingbeats (others: 2)."""
    latches_per_wingbeat: dict = field(default_factory=dict)
    """Command latches per wingbeat per species (others: 1, the paper's scheme): 2 latches
    the commands at mid-beat too, so that each half-stroke can be set apart (use with
    control_wingbeats 0.5 and observe_phase). Our option, not the paper's."""
    observe_phase: bool = False
    """Append (cos, sin) of 2 pi x each side's wingbeat phase (4 values) to `state`: where in
    the wingbeat the next command will act. Our option, not the paper's."""
    observe_time: bool = False
    """Append the fraction of the episode left, 1 - step / time limit in [0, 1] (1 value, last),
    to `state`, and make the time limit part of the task: the trainer then ends the return at
    the limit instead of bootstrapping it (Pardo et al. 2018, ICML, "Time limits in
    reinforcement learning"). For tasks whose success needs arrival before the limit (`avoid`):
    without it the policy cannot know time is short, and a bootstrapped critic values arriving
    after the limit as much as before it. Our option, not the paper's."""
    observe_target_velocity: bool = False
    """Append the target's velocity in the body frame (3, m/s, after any `observe_time` value):
    the finite difference of the target over the next control interval, zero for a fixed
    target. For follow tasks (`track`, `forward`, ...): with the displacement alone a policy
    sees where the reference is, not where it is going, and lags a moving one; flybody's
    tracking tasks likewise show the policy the reference ahead (Vaxenburg et al. 2024). Our
    option, not the paper's; measured on `drosophila-track` it did not help (docs/training.md)."""
    end_at_target: bool = False
    """Reach tasks (`goal`, `avoid`): the episode ends at the first step within the reach radius,
    a success where nothing collided before it (terminated, info["arrived"]), instead of flying
    on to the time limit. For insects that cannot hover (the Morpho needs about 0.7 m/s to stay
    up on physics v2), flying on past the target means turning back inside the scene. Pair it
    with the `finish` reward term. Our option, not the paper's."""
    episode_seconds: dict = field(default_factory=lambda: dict(DEFAULT_EPISODE_S))
    """Time limit per species (s) (others: 2); `avoid` extends it to 1.5 x the course length
    over the species' top speed."""
    spawn_speed_m_s: dict = field(default_factory=dict)
    """Spawn speed per species (m/s; others: 0, at rest): level flight along the spawn heading,
    at the body pitch and wingbeat frequency (within the species' range) of the full trim at
    that speed (trim.solve; physics v2). For insects that cannot hover (the Morpho trims in
    range only from about 0.7 m/s on physics v2), a start at rest begins every episode with a
    stall. Our option, not the paper's."""
    goal_radius_m: float = 0.5
    """`goal`: goals uniform in a ball of this radius around the start (m)."""
    goal_delta_m: float = 0.3
    """delta of Eq 13 (m)."""
    target_observation_max_m: float = 0.5
    """Cap on the length of the observed target displacement (m; 0: no cap). The `goal`
    task's goals lie within goal_radius_m, so a policy trained there sees every farther
    target (`avoid`: about 7 m away) as a waypoint 0.5 m ahead in its direction instead
    of an input far outside its training range. Our addition, not in the paper."""
    goal_fine_delta_body_lengths: float = 2.0
    """Fine scale of r_g in body lengths of each insect (0: the paper's single Gaussian);
    see `rewards.reward_terms`. 2 = the goal success radius."""
    rewards: dict = field(default_factory=lambda: dict(PAPER_WEIGHTS))
    """The reward: {term: initial weight} over the named terms of rewards.py (the paper's goal,
    kinematic, dynamics, balance, collision; our alive, progress, approach, reach, turn); the
    step's reward is sum sign_i w_i r_i, each raw term returned in info["reward_terms"].
    Default: the paper's Eq 12 with its five terms."""
    approach_floor_body_lengths: float = 2.0
    """Where the `approach` term stops paying, in body lengths (default: the reach radius). A
    floor inside the reach radius keeps paying the last body length, so that the deterministic
    policy (the Gaussian mean) aims into the radius rather than at its edge: measured, a
    hoverfly `goal` policy trained with the floor at 2 L reached 94.5 % of its goals with
    sampled actions and 62.5 % with the mean, its median closest approach 2.6 cm against the
    2.8 cm radius (docs/policies.md)."""
    reward_clip: float | None = 10.0
    """The step's total reward is clipped to [-reward_clip, reward_clip] (None: off). A tumbling
    insect pays r_b ~ 1e8 rad^2/s^4 (w_b r_b ~ 80 per step) against r_g <= 1; the clip keeps
    value targets in range. The raw terms are not clipped."""
    max_speed_m_s: float = 20.0
    """Divergence: |v| above this ends the episode (terminated) and resets the insect."""
    max_rate_rad_s: float = 2000.0
    """Divergence: |omega| above this (rad/s)."""
    action_set: str = "paper"
    """"paper": (A_l, A_r, f_l, f_r); "extended": plus the per-side stroke-mean offsets
    (o_l, o_r), the pitch control real insects use (the paper's four cannot hold body pitch
    in this model: symmetric amplitude/frequency changes give no pitching moment);
    "symmetric": the extended six as (mean, bounded half-difference) pairs, see
    asymmetry_range."""
    asymmetry_range: float = 0.25
    """`symmetric` actions: the largest half-difference between the sides, in action units
    ([-1, 1] spans each command's range); 0.25 lets the sides differ by a quarter of the range
    (amplitude: 20 deg of the Morpho's 80, frequency 1 Hz of its 4). Ours: a Morpho `extended`
    goal policy latching once per wingbeat flew with 170 deg on one side and 100 on the other,
    spinning (policies README)."""
    stroke_offset_range_deg: float = 15.0
    """Extended actions: o in [-1, 1] maps to +/- this stroke-mean offset (deg; positive
    shifts the stroke toward the tail, pitching the nose down)."""
    paper_state: bool = False
    """`state` holds exactly the paper's tuple (d, body angles, v, a) instead of the extended one."""
    model: str = "full"
    """Aerodynamic model: full (the paper's), qs, qs_am (its ablations) or qsm
    (taichi_insect/physics/qsm.py)."""
    kinematics: str = "fourier"
    """Wingbeat model: fourier (Eqs 1-2) or cosine (ablation)."""
    trajectory: str | None = None
    """`track`: CSV path of a reference trajectory (default: the species' synthetic one), or
    DATASET:SPLIT for the real flight segments of a track dataset (`flydra:train`,
    `flydra:test`, `mosquito:all`; trajectories.py), one picked per episode."""
    seed: int = 0
    """Default seed of reset()."""
    physics: str = "v2"
    """Physics version (PHYSICS_DYNAMICS): "v2" (coupled multibody dynamics, current species
    files) or "v1" (the first milestone's rigid-body step and species files, for the policies
    trained on it; checkpoints without a version are v1)."""

    def __post_init__(self):
        if isinstance(self.species, str):
            object.__setattr__(self, "species", (self.species,))
        check_field_types(self, "env setting", {
            "num_envs": (1, MAX_NUM_ENVS), "image_size": (4, 1024), "fov_deg": (1.0, 179.0),
            "depth_range_m": (1e-3, None), "sensing_range_m": (0.0, None), "nearest_obstacles": (0, 64),
            "goal_radius_m": (0.0, None), "max_speed_m_s": (1e-6, None), "max_rate_rad_s": (1e-6, None),
            "approach_floor_body_lengths": (1e-3, None),
            "stroke_offset_range_deg": (0.0, 90.0), "seed": (0, 2**62)})
        for key, top in (("control_wingbeats", 1000.0), ("episode_seconds", MAX_EPISODE_S)):
            for name, value in getattr(self, key).items():
                if not 0 < value <= top:
                    raise ValueError(f"env setting {key}[{name!r}] must lie in (0, {top:g}]; got {value!r}")
        for name, value in self.spawn_speed_m_s.items():  # finite numbers: check_field_types
            if not 0 <= value <= 10:
                raise ValueError(f"env setting spawn_speed_m_s[{name!r}] must be a number in [0, 10] m/s; "
                                 f"got {value!r}")
        known = set(self.species) | set(DEFAULT_EPISODE_S)
        for key in ("control_wingbeats", "episode_seconds", "latches_per_wingbeat", "spawn_speed_m_s"):
            unknown = sorted(set(getattr(self, key)) - known)
            if unknown:
                raise ValueError(f"env setting {key} names species {unknown[0]!r}, which is neither "
                                 f"built in nor flown; allowed: {', '.join(sorted(known))}")
        task = task_registry.get(self.task)
        names = term_names(self.rewards)
        if not names or any(not w >= 0 for w in self.rewards.values()):
            raise ValueError(f"env setting rewards must name at least one term with a weight >= 0; got "
                             f"{self.rewards!r}")
        for name in names:
            if TERMS[name].needs_target and not task.reaches_target:
                raise ValueError(f"reward term {name!r} needs a task with one target to reach "
                                 f"({', '.join(t for t in TASKS if task_registry.get(t).reaches_target)}), "
                                 f"not {self.task!r}")
        if self.end_at_target and not task.reaches_target:
            raise ValueError(f"env setting end_at_target needs a task with one target to reach, not "
                             f"{self.task!r}")
        if self.rewards.get("finish", 0) > 0 and not self.end_at_target:
            raise ValueError("reward term 'finish' pays the steps an arrival leaves unflown; it needs "
                             "env setting end_at_target = true")
        if self.reward_clip is not None and not self.reward_clip > 0:
            raise ValueError(f"env setting reward_clip must be > 0 or None; got {self.reward_clip!r}")
        if self.action_set not in ("paper", "extended", "symmetric"):
            raise ValueError(f"action_set {self.action_set!r} unknown; allowed: paper, extended, symmetric")
        if not 0 < self.asymmetry_range <= 1:
            raise ValueError(f"asymmetry_range must be in (0, 1] (got {self.asymmetry_range})")
        for name, n_latch in dict(self.latches_per_wingbeat).items():
            if n_latch not in LATCHES_PER_WINGBEAT:
                raise ValueError(f"latches_per_wingbeat[{name!r}] is {n_latch!r}; allowed: "
                                 f"{' or '.join(map(str, LATCHES_PER_WINGBEAT))}")
        if self.physics not in PHYSICS_DYNAMICS:
            raise ValueError(f"physics {self.physics!r} unknown; allowed: {', '.join(PHYSICS_DYNAMICS)}")
        if self.stage not in (1, 2):
            raise ValueError("stage must be 1 or 2")
        if not (self.target_observation_max_m >= 0):
            raise ValueError(f"target_observation_max_m must be >= 0 (got {self.target_observation_max_m})")
        if not (self.goal_delta_m > 0 and self.goal_fine_delta_body_lengths >= 0):
            raise ValueError("goal_delta_m must be > 0 and goal_fine_delta_body_lengths >= 0 "
                             f"(got {self.goal_delta_m}, {self.goal_fine_delta_body_lengths})")
        object.__setattr__(self, "species", tuple(self.species) if not isinstance(self.species, str)
                           else (self.species,))

    @property
    def task_object(self):
        return task_registry.get(self.task)

    @property
    def vision_on(self) -> bool:
        return self.task_object.vision if self.vision is None else bool(self.vision)

    @property
    def dynamics(self) -> str:
        return PHYSICS_DYNAMICS[self.physics]

    @property
    def scene_name(self) -> str:
        return self.task_object.scene(self)

    def replace(self, **overrides) -> EnvConfig:
        return checked_replace(self, "setting", overrides)

    def to_dict(self) -> dict:
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in dataclasses.fields(self)}


LEGACY_SHAPING = {"alive_bonus": "alive", "progress_bonus": "progress", "approach_bonus": "approach",
                  "reach_bonus": "reach", "turn_penalty": "turn"}
"""The PPO options of runs before the env owned its rewards, and the terms they became."""


def upgrade_env_settings(env: dict, ppo: dict | None = None) -> dict:
    """Env settings of a checkpoint written before the env owned its rewards, in today's form:
    `reward_weights` (5,) become `rewards` {term: weight}, the PPO shaping options named in
    LEGACY_SHAPING become terms of it and the PPO `reward_clip` the env's. Current settings
    come back unchanged (copied)."""
    env = dict(env)
    ppo = ppo or {}
    if "reward_weights" in env or any(k in ppo for k in (*LEGACY_SHAPING, "reward_clip")):
        weights = env.pop("reward_weights", None)
        rewards = dict(env.get("rewards") or (dict(zip(PAPER_WEIGHTS, weights)) if weights is not None
                                               else PAPER_WEIGHTS))
        for old, term in LEGACY_SHAPING.items():
            if ppo.get(old):
                rewards[term] = float(ppo[old])
        env["rewards"] = rewards
        if "reward_clip" in ppo and "reward_clip" not in env:
            env["reward_clip"] = ppo["reward_clip"]
    return env
