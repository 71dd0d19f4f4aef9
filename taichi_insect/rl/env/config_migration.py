"""The one migration of stored env settings into today's `EnvConfig`: `upgrade_env_settings`.

Env settings live as tables of `EnvConfig.replace` keywords: in presets (`[env]`, each stage's
env table, `--set env.KEY=...`), in checkpoints (their `env`) and in code (`make(task, **kw)`).
Settings written before the env's sections keep their flat keys; each maps onto a section's
field (FLAT_KEYS) or, for the switches of a term, onto a section's term list (FLAT_SWITCHES:
true adds the terms, false removes them). Checkpoints of version 1 also held the reward in PPO
options (LEGACY_SHAPING). The table in docs/environment.md lists every key.
"""

from __future__ import annotations

import dataclasses

from taichi_insect.rl.env.rewards import PAPER_WEIGHTS

FLAT_KEYS = {
    "model": ("simulation", "model"), "kinematics": ("simulation", "kinematics"),
    "control_wingbeats": ("simulation", "control_wingbeats"),
    "latches_per_wingbeat": ("simulation", "latches_per_wingbeat"),
    "vision": ("sensors", "vision"), "image_size": ("sensors", "image_size"),
    "fov_deg": ("sensors", "fov_deg"),
    "depth_range_m": ("sensors", "depth_range_m"), "nearest_obstacles": ("sensors", "nearest_obstacles"),
    "target_observation_max_m": ("observation", "target_max_m"),
    "action_set": ("action", "term"), "asymmetry_range": ("action", "asymmetry_range"),
    "stroke_offset_range_deg": ("action", "stroke_offset_range_deg"),
    "max_speed_m_s": ("termination", "max_speed_m_s"), "max_rate_rad_s": ("termination", "max_rate_rad_s"),
    "episode_seconds": ("termination", "episode_seconds"),
    "spawn_speed_m_s": ("events", "spawn_speed_m_s"),
    "stage": ("task_options", "stage"), "goal_radius_m": ("task_options", "goal_radius_m"),
    "trajectory": ("task_options", "trajectory"),
    "reward_clip": ("reward_settings", "clip"), "goal_delta_m": ("reward_settings", "goal_delta_m"),
    "goal_fine_delta_body_lengths": ("reward_settings", "goal_fine_delta_body_lengths"),
    "approach_floor_body_lengths": ("reward_settings", "approach_floor_body_lengths"),
    "sensing_range_m": ("reward_settings", "sensing_range_m"),
}
"""{flat key: (section, field)} of the settings that moved into a section unchanged."""

FLAT_SWITCHES = {
    "observe_phase": ("observation", "state", ("phase",), False),
    "observe_time": ("observation", "state", ("time_left",), False),
    "observe_target_velocity": ("observation", "state", ("target_velocity",), False),
    "observe_airspeed": ("observation", "state", ("airspeed",), False),
    "paper_state": ("observation", "state", ("angular_velocity", "commands"), True),
    "end_at_target": ("termination", "terms", ("arrival",), False),
}
"""{flat switch: (section, term-list field, its terms, inverted)}: true adds the terms to the
list (inverted: removes them), false the other way round."""

LEGACY_SHAPING = {"alive_bonus": "alive", "progress_bonus": "progress", "approach_bonus": "approach",
                  "reach_bonus": "reach", "turn_penalty": "turn"}
"""The PPO options of runs before the env owned its rewards, and the terms they became."""


def _upgrade_v1_rewards(env: dict, ppo: dict) -> None:
    """In place: `reward_weights` (5,) become `rewards` {term: weight}, the PPO shaping options
    terms of it and the PPO `reward_clip` the env's."""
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


def _as_table(value) -> dict:
    if dataclasses.is_dataclass(value):
        return {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    return dict(value)


def upgrade_env_settings(env: dict, ppo: dict | None = None, base=None) -> dict:
    """Env settings in today's form (a new dict): every flat key of FLAT_KEYS moved into its
    section's table, every switch of FLAT_SWITCHES applied to its section's term list (as the
    settings so far give it, else as `base`, an EnvConfig, has it; default EnvConfig()), and, for
    checkpoints of version 1, the reward taken out of the PPO options `ppo`. The settings apply
    in their order: a section's table (or object) merges over what came before it, a later flat
    key over the table. The other keys come back unchanged, current settings as they were."""
    if base is None:
        from taichi_insect.rl.env.config import EnvConfig

        base = EnvConfig()
    env = dict(env)
    _upgrade_v1_rewards(env, ppo or {})
    out, sections = {}, {}
    for key, value in env.items():
        if key in FLAT_KEYS:
            section, name = FLAT_KEYS[key]
            sections.setdefault(section, {})[name] = value
        elif key in FLAT_SWITCHES:
            section, name, terms, inverted = FLAT_SWITCHES[key]
            if not isinstance(value, bool):
                raise ValueError(f"env setting {key} must be true or false; got {value!r}")
            table = sections.setdefault(section, {})
            current = tuple(table.get(name, getattr(getattr(base, section), name)))
            table[name] = tuple(n for n in current if n not in terms) + (terms if value != inverted else ())
        elif key in base.SECTIONS and (isinstance(value, dict) or dataclasses.is_dataclass(value)):
            sections.setdefault(key, {}).update(_as_table(value))
        else:
            out[key] = value
    return {**out, **sections}
