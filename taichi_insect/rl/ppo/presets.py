"""Presets: a whole training recipe in one data file, `taichi_insect/data/presets/<name>.toml`.

    description = "..."
    [env]              # EnvConfig fields, with the task; [env.rewards] the reward terms
    [ppo]              # PPOConfig fields
    [network]          # networks.NetworkConfig fields
    [weight_learning]  # reward_weights.WeightLearning fields
    [[stages]]         # one or more; each may hold name, env, ppo, network, weight_learning
                       # and warm_start (warm_start.WarmStart: log_std, critic_warmup_iterations)
                       # tables that override the top-level ones for that stage, and
                       # stop_at_timesteps (end it early in its schedule; curriculum.Stage)
                       # and select (its output: the best of the checkpoints it keeps on a
                       # selection seed; selection.Selection: every_iterations, seed, episodes)

A stage's settings are the top-level tables updated by its own (tables merge key by key, so
`[stages.env.rewards]` changes single terms). Stage k > 1 warm-starts from stage k - 1.
`--set KEY=VALUE` overrides before the merge: `ppo.learning_rate=1e-4` for every stage,
`stages.2.ppo.total_timesteps=1000000` for the second (1-based) only, `stages.*.ppo...` for
each stage's own table (over what the stages set themselves); the value is JSON (a bare word
is a string).
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

from taichi_insect.errors import DataFileError
from taichi_insect.rl.ppo.curriculum import Stage
from taichi_insect.rl.ppo.networks import NetworkConfig
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import WeightLearning
from taichi_insect.rl.ppo.selection import Selection
from taichi_insect.rl.ppo.warm_start import WarmStart
from taichi_insect.validation import data_file_stems, read_text_file

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESET_DIR = Path(__file__).resolve().parents[2] / "data" / "presets"
SECTIONS = ("env", "ppo", "network", "weight_learning")
STAGE_KEYS = ("name", *SECTIONS, "warm_start", "stop_at_timesteps", "select")


def available() -> list[str]:
    return data_file_stems(PRESET_DIR)


def preset_path(name) -> Path:
    """A preset's file: a built-in name, or a path to a .toml file."""
    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return p
    builtin = PRESET_DIR / f"{name}.toml"
    if builtin.exists():
        return builtin
    raise DataFileError(p, None, f"no such preset; built in: {', '.join(available())} (or give a .toml path)")


def parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_override(data: dict, item: str, path) -> None:
    """One `KEY=VALUE` (dotted key) into the raw preset `data`, in place."""
    if "=" not in item:
        raise ValueError(f"--set expects KEY=VALUE with a dotted key such as ppo.learning_rate=1e-4; "
                         f"got {item!r}")
    key, value = item.split("=", 1)
    parts = [p.strip().replace("-", "_") for p in key.strip().split(".")]
    node = data
    if parts[0] == "stages" and len(parts) > 1 and parts[1] == "*":
        for k in range(len(data.get("stages") or [{}])):
            data.setdefault("stages", [{}])
            apply_override(data, f"stages.{k + 1}.{'.'.join(parts[2:])}={value}", path)
        return
    if parts[0] == "stages":
        stages = data.get("stages", [])
        if len(parts) < 3:
            raise ValueError(f"--set {key}: a stage setting is stages.K.SECTION.FIELD "
                             f"(K from 1 to {len(stages)})")
        try:
            node = stages[int(parts[1]) - 1]
            if int(parts[1]) < 1:
                raise IndexError
        except (ValueError, IndexError):
            raise ValueError(f"--set {key}: stage {parts[1]!r} does not exist; {path} has stages 1 to "
                             f"{len(stages)}") from None
        parts = parts[2:]
    if parts[0] not in STAGE_KEYS + ("description",):
        raise ValueError(f"--set {key}: unknown section {parts[0]!r}; allowed: {', '.join(SECTIONS)}, "
                         "warm_start, stop_at_timesteps and select (in a stage), stages.K.<section>")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ValueError(f"--set {key}: {p!r} is not a table")
    node[parts[-1]] = parse_value(value)


def _merge(base: dict, over: dict) -> dict:
    """`base` updated by `over`, tables merged key by key."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k),
                                                                         dict) else copy.deepcopy(v)
    return out


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def load(name, overrides=()) -> tuple[dict, list[Stage]]:
    """(raw preset with overrides applied, resolved stages); settings a dataclass refuses raise
    DataFileError naming the file and the stage's table."""
    path = preset_path(name)
    try:
        data = tomllib.loads(read_text_file(path, kind="preset"))
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(path, None, f"not valid TOML: {exc}") from None
    return data, stages_of(data, path, overrides)


def stages_of(data: dict, path, overrides=()) -> list[Stage]:
    """The resolved stages of a raw preset (a TOML table; `path` names it in errors), after the
    `--set` overrides (applied to `data` in place)."""
    for item in overrides:
        apply_override(data, item, path)
    unknown = sorted(set(data) - set(SECTIONS) - {"description", "stages"})
    if unknown:
        raise DataFileError(path, unknown[0],
                            f"unknown table; allowed: description, {', '.join(SECTIONS)}, stages")
    stages_raw = data.get("stages") or [{}]
    if not isinstance(stages_raw, list):
        raise DataFileError(path, "stages", "must be an array of tables ([[stages]])")
    stages = []
    for k, raw in enumerate(stages_raw, 1):
        bad = sorted(set(raw) - set(STAGE_KEYS))
        if bad:
            raise DataFileError(path, f"stages[{k}].{bad[0]}",
                                f"unknown key; allowed: {', '.join(STAGE_KEYS)}")
        merged = {s: _merge(data.get(s, {}), raw.get(s, {})) for s in SECTIONS}
        where = f"stages[{k}]"
        try:
            env = _tuples(merged["env"])
            if "task" not in env:
                raise ValueError("env.task is missing (the stage's task)")
            from taichi_insect.rl import registered
            from taichi_insect.rl.env.config import EnvConfig

            if env["task"] not in registered():  # refuse bad env settings now, not at the stage's start
                EnvConfig().replace(**env)
            where = f"stages[{k}].ppo"
            ppo = PPOConfig().replace(**_tuples(merged["ppo"]))
            where = f"stages[{k}].network"
            network = NetworkConfig().replace(**_tuples(merged["network"]))
            where = f"stages[{k}].weight_learning"
            weights = WeightLearning().replace(**merged["weight_learning"])
            where = f"stages[{k}].warm_start"
            warm = WarmStart().replace(**raw.get("warm_start", {}))
            stop = raw.get("stop_at_timesteps")
            where = f"stages[{k}].select"
            select = None if raw.get("select") is None else Selection.from_dict(raw["select"])
            where = f"stages[{k}].stop_at_timesteps"
            stage = Stage(str(raw.get("name", f"stage{k}")), env, ppo, network, weights, warm, stop, select)
        except (ValueError, TypeError) as exc:
            raise DataFileError(path, where, str(exc)) from None
        stages.append(stage)
    return stages


def resolved(name, overrides=()) -> dict:
    """The `--dry-run` view: the file, the description and every stage's full settings."""
    data, stages = load(name, overrides)
    return {"preset": str(preset_path(name)), "description": data.get("description", ""),
            "stages": [s.to_dict() for s in stages]}
