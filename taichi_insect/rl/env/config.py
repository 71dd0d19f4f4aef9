"""Environment configuration: a frozen dataclass of the scene, the species, the simulation and
the sensors, with one section per kind of env term (config_sections.py), overridable from the
CLI or a preset's `[env]` table (recipes/presets.py). Older flat settings (`observe_phase`,
`end_at_target`, `action_set`, ...) are migrated by `upgrade_env_settings` (config_migration.py)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from taichi_insect.rl.env import tasks as task_registry
from taichi_insect.rl.env import terminations
from taichi_insect.rl.env.config_checks import check_field_types, checked_replace
from taichi_insect.rl.env.config_migration import upgrade_env_settings
from taichi_insect.rl.env.config_sections import (
    DEFAULT_EPISODE_S,
    ActionConfig,
    EventConfig,
    ObservationConfig,
    RewardSettings,
    SensorConfig,
    SimulationConfig,
    TaskOptions,
    TerminationConfig,
)
from taichi_insect.rl.env.rewards import PAPER_WEIGHTS, TERMS, term_names

TASKS = task_registry.TASKS

# Physics versions: the simulator's dynamics and the species files they fly. v1 is the first
# milestone's (rigid body, massless wings, the species files frozen in data/species/legacy/v1),
# kept so that every policy flies on the physics it was trained on; v2 is flight dynamics v2
# (taichi_insect/kernels/coupled.py) with the species files frozen in data/species/legacy/v2;
# v3 is v2 with the flow terms of physics/flow_terms.py and the current species files.
PHYSICS_DYNAMICS = {"v1": "rigid", "v2": "coupled", "v3": "coupled"}
MAX_NUM_ENVS = 2**18
"""The largest batch the env builds (about 2.3 GB of state and observation buffers)."""


@dataclass(frozen=True)
class EnvConfig:
    """Settings of `InsectVectorEnv` (SI units): what flies where, and one section per kind of term."""

    task: str = "goal"
    """One of TASKS (tasks.py)."""
    species: tuple = ("hoverfly",)
    """Species names or paths; sub-environment i flies species[i % len(species)]."""
    num_envs: int = 64
    """N, one insect per sub-environment, all in one scene."""
    scene: str = "empty"
    """Scene name or path (`avoid` picks its stage's scene when this is `empty`)."""
    physics: str = "v2"
    """Physics version (PHYSICS_DYNAMICS): "v2" (coupled multibody dynamics, the species files
    frozen with it), "v3" (v2 with the flow terms of physics/flow_terms.py: impulse-form added
    mass, body drag, induced flow; the current species files) or "v1" (the first milestone's
    rigid-body step and species files, for the policies trained on it; checkpoints without a
    version are v1)."""
    seed: int = 0
    """Default seed of reset()."""
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    """Aerodynamic and wingbeat models, control interval and latches per species, the wind."""
    sensors: SensorConfig = field(default_factory=SensorConfig)
    """The depth camera."""
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    """The observation's terms (observations.py)."""
    action: ActionConfig = field(default_factory=ActionConfig)
    """The action term (actions.py)."""
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    """The termination terms (terminations.py) and the time limit."""
    events: EventConfig = field(default_factory=EventConfig)
    """The reset events (events.py) and the spawn speed."""
    task_options: TaskOptions = field(default_factory=TaskOptions)
    """Settings single tasks read: the avoid stage, the goal radius, the track's trajectory."""
    rewards: dict = field(default_factory=lambda: dict(PAPER_WEIGHTS))
    """The reward: {term: initial weight} over the named terms of rewards.py (the paper's goal,
    kinematic, dynamics, balance, collision; our alive, progress, approach, reach, finish, turn,
    hold_turn); the step's reward is sum sign_i w_i r_i, each raw term returned in
    info["reward_terms"]. Default: the paper's Eq 12 with its five terms."""
    reward_settings: RewardSettings = field(default_factory=RewardSettings)
    """The reward terms' scales and the clip of their total."""

    SECTIONS = ("simulation", "sensors", "observation", "action", "termination", "events", "task_options",
                "reward_settings")

    def __post_init__(self):
        if isinstance(self.species, str):
            object.__setattr__(self, "species", (self.species,))
        check_field_types(self, "env setting", {"num_envs": (1, MAX_NUM_ENVS), "seed": (0, 2**62)})
        for f in dataclasses.fields(self):  # a section's type is its field's default factory
            if f.name in self.SECTIONS and not isinstance(getattr(self, f.name), f.default_factory):
                raise ValueError(f"env setting {f.name} must be a table of its section's settings; got "
                                 f"{getattr(self, f.name)!r:.80}")
        if self.physics not in PHYSICS_DYNAMICS:
            raise ValueError(f"physics {self.physics!r} unknown; allowed: {', '.join(PHYSICS_DYNAMICS)}")
        object.__setattr__(self, "species", tuple(self.species))
        self._check_species_tables()
        self._check_task_terms()
        self._check_worlds()

    def _check_species_tables(self):
        known = set(self.species) | set(DEFAULT_EPISODE_S)
        for section, key in (("simulation", "control_wingbeats"), ("termination", "episode_seconds"),
                             ("simulation", "latches_per_wingbeat"), ("events", "spawn_speed_m_s")):
            unknown = sorted(set(getattr(getattr(self, section), key)) - known)
            if unknown:
                raise ValueError(f"env setting {key} names species {unknown[0]!r}, which is neither "
                                 f"built in nor flown; allowed: {', '.join(sorted(known))}")

    def _check_task_terms(self):
        """The terms a task cannot have: those that need one target to reach, the finish term
        without the arrival."""
        task = task_registry.get(self.task)
        names = term_names(self.rewards)
        if not names or any(not w >= 0 for w in self.rewards.values()):
            raise ValueError(f"env setting rewards must name at least one term with a weight >= 0; got "
                             f"{self.rewards!r}")
        for name in names:
            if TERMS[name].needs_target and name not in task.offers:
                offering = ", ".join(t for t in TASKS if name in task_registry.get(t).offers)
                raise ValueError(f"reward term {name!r} needs a task with one target to reach "
                                 f"({offering}), not {self.task!r}")
        ends = self.termination.terms
        if any(terminations.TERMS[n].needs_target and n not in task.offers for n in ends):
            raise ValueError(f"env setting end_at_target needs a task with one target to reach (termination "
                             f"term 'arrival'), not {self.task!r}")
        if self.rewards.get("finish", 0) > 0 and "arrival" not in ends:
            raise ValueError("reward term 'finish' pays the steps an arrival leaves unflown; it needs "
                             "env setting end_at_target = true (termination term 'arrival')")

    def _check_worlds(self):
        """insects_per_world divides num_envs; the insect_collision term needs shared worlds."""
        w = self.simulation.insects_per_world
        if w > 1 and self.num_envs % w:
            raise ValueError(f"env setting simulation.insects_per_world = {w} must divide num_envs = "
                             f"{self.num_envs} (or be 0: all insects in one world, 1: each alone)")
        if "insect_collision" in self.termination.terms and w == 1:
            raise ValueError("termination term 'insect_collision' needs insects sharing a world: set "
                             "env setting simulation.insects_per_world to 0 (all in one) or > 1")

    @property
    def task_object(self):
        return task_registry.get(self.task)

    @property
    def vision_on(self) -> bool:
        vision = self.sensors.vision
        return self.task_object.vision if vision is None else bool(vision)

    @property
    def dynamics(self) -> str:
        return PHYSICS_DYNAMICS[self.physics]

    @property
    def flow_terms(self) -> tuple:
        """The coupled step's flow terms of this physics version (physics/flow_terms.py)."""
        from taichi_insect.physics.flow_terms import PHYSICS_TERMS

        return PHYSICS_TERMS.get(self.physics, ())

    @property
    def scene_name(self) -> str:
        return self.task_object.scene(self)

    def replace(self, **overrides) -> EnvConfig:
        """A copy with overrides: fields, sections as tables (merged into the current section)
        or section objects, and the flat keys of older settings (upgrade_env_settings)."""
        changes = upgrade_env_settings(overrides, base=self)
        for name in self.SECTIONS:
            if isinstance(changes.get(name), dict):
                changes[name] = getattr(self, name).replace(**changes[name])
        return checked_replace(self, "setting", changes)

    def to_dict(self) -> dict:
        """Today's settings as plain tables (tuples as lists), which replace() reads back."""
        def plain(v):
            return list(v) if isinstance(v, tuple) else v

        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = ({g.name: plain(getattr(v, g.name)) for g in dataclasses.fields(v)}
                           if f.name in self.SECTIONS else plain(v))
        return out

    @classmethod
    def table_defaults(cls) -> dict:
        """{"dotted.key": default} of the table-valued settings (dicts), sections and their dict
        fields included, and the flat keys of older settings that name one (a `--set` into a
        table merges onto its default)."""
        from taichi_insect.rl.env.config_migration import FLAT_KEYS

        out = {}
        for name, value in cls().to_dict().items():
            if isinstance(value, dict):
                out[name] = dict(value)
                out.update({f"{name}.{k}": dict(v) for k, v in value.items() if isinstance(v, dict)})
        out.update({key: dict(out[f"{section}.{name}"]) for key, (section, name) in FLAT_KEYS.items()
                    if f"{section}.{name}" in out})
        return out
