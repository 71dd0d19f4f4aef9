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

A stage's settings are, in this order: the dataclasses' defaults, the file's top-level tables,
the stage's own tables (tables merge key by key, so `[stages.env.rewards]` changes single
terms), then the command line's `--set KEY=VALUE` (dotted key; the value is JSON, a bare word a
string). A `--set` of a top-level key (`ppo.learning_rate=1e-4`) applies to every stage, over
what the stage sets itself; `stages.K.ppo.total_timesteps=N` to the K-th (1-based) only, and
`stages.*.` is the same as the top level. A `--set` into a table merges: `env.rewards.alive=1`
adds (or changes) one term of the reward the stage would otherwise have (its own, else the
file's, else the default), and a JSON table as the value merges key by key too;
`--replace KEY=VALUE` sets a table whole (`--replace 'env.rewards={"goal": 1.0}'`). Every stage
records where each of its values came from (`sources`, shown by `train --dry-run`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import re
from dataclasses import dataclass
from pathlib import Path

from taichi_insect.errors import DataFileError
from taichi_insect.rl.ppo.networks import NetworkConfig
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import WeightLearning
from taichi_insect.rl.ppo.warm_start import WarmStart
from taichi_insect.rl.recipes.curriculum import Stage
from taichi_insect.rl.recipes.selection import Selection
from taichi_insect.validation import data_file_stems, read_toml

PRESET_DIR = Path(__file__).resolve().parents[2] / "data" / "presets"
SECTIONS = ("env", "ppo", "network", "weight_learning")
STAGE_TABLES = ("warm_start", "select")
STAGE_KEYS = ("name", *SECTIONS, *STAGE_TABLES, "stop_at_timesteps")
STAGE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A stage's name is its folder's (RUN_DIR/<k>_<name>): letters, digits, '_', '.', '-', at most
64, never a path."""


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


MAX_VALUE_DEPTH = 16
"""The deepest nesting of lists and tables a command-line value may have (settings use two)."""


def _depth(value, level: int = 0) -> int:
    if level > MAX_VALUE_DEPTH:
        return level
    if isinstance(value, dict):
        return max([_depth(v, level + 1) for v in value.values()], default=level + 1)
    if isinstance(value, list):
        return max([_depth(v, level + 1) for v in value], default=level + 1)
    return level


def parse_value(text: str):
    """A command-line value: JSON, else the text itself (a bare word); ValueError for JSON nested
    past MAX_VALUE_DEPTH (or past what the parser can follow)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    except RecursionError:
        value = None
        depth = MAX_VALUE_DEPTH + 1
    else:
        depth = _depth(value)
    if depth > MAX_VALUE_DEPTH:
        raise ValueError(f"the value nests tables or lists more than {MAX_VALUE_DEPTH} deep")
    return value


@dataclass(frozen=True)
class Override:
    """One command-line `--set KEY=VALUE` (or `--replace`): the stage it targets (None: every
    stage), the dotted key inside the stage's settings and the parsed value."""

    item: str
    stage: int | None
    parts: tuple
    value: object
    replace: bool = False

    @property
    def flag(self) -> str:
        return f"--{'replace' if self.replace else 'set'} {self.item}"


def parse_override(item: str, n_stages: int, path, replace: bool = False) -> Override:
    """A `KEY=VALUE` checked against the preset's shape (ValueError naming the item)."""
    flag = "--replace" if replace else "--set"
    if not isinstance(item, str) or "=" not in item:
        raise ValueError(f"{flag} expects KEY=VALUE with a dotted key such as ppo.learning_rate=1e-4; "
                         f"got {item!r}")
    key, text = item.split("=", 1)
    parts = [p.strip().replace("-", "_") for p in key.strip().split(".")]
    stage = None
    if parts[0] == "stages":
        if len(parts) < 3:
            raise ValueError(f"{flag} {key}: a stage setting is stages.K.SECTION.FIELD (K from 1 to "
                             f"{n_stages}, or * for every stage)")
        if parts[1] != "*":
            try:
                stage = int(parts[1])
            except ValueError:
                stage = 0
            if not 1 <= stage <= n_stages:
                raise ValueError(f"{flag} {key}: stage {parts[1]!r} does not exist; {path} has stages 1 to "
                                 f"{n_stages}")
        parts = parts[2:]
    if any(not p for p in parts):
        raise ValueError(f"{flag} {key}: an empty part in the dotted key")
    if parts[0] == "description" and stage is None and len(parts) == 1:
        return Override(item, None, ("description",), text, replace)
    if parts[0] not in STAGE_KEYS:
        raise ValueError(f"{flag} {key}: unknown section {parts[0]!r}; allowed: {', '.join(SECTIONS)}, "
                         "warm_start, select, stop_at_timesteps, name, stages.K.<section>")
    try:
        value = parse_value(text)
    except ValueError as exc:
        raise ValueError(f"{flag} {key}: {exc}") from None
    if len(parts) == 1 and parts[0] in SECTIONS + STAGE_TABLES and not isinstance(value, dict):
        raise ValueError(f"{flag} {key}={text}: {parts[0]} is a table of settings; set one with "
                         f"{parts[0]}.FIELD=VALUE (or give a JSON table)")
    if parts[0] in ("name", "stop_at_timesteps") and len(parts) > 1:
        raise ValueError(f"{flag} {key}: {parts[0]} is a single value, not a table")
    return Override(item, stage, tuple(parts), value, replace)


def merge_tables(base: dict, over: dict) -> dict:
    """`base` updated by `over`, tables merged key by key."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge_tables(out[k], v) if isinstance(v, dict) and isinstance(out.get(k),
                                                                         dict) else copy.deepcopy(v)
    return out


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


@functools.lru_cache(maxsize=1)
def default_tables() -> dict:
    """{"section.field": default} of the table-valued settings, which a `--set` into them merges
    onto when neither the file nor the stage gives the table (built once; callers copy what they
    change)."""
    from taichi_insect.rl.env.config import EnvConfig

    out = {f"env.{k}": v for k, v in EnvConfig.table_defaults().items()}
    for section, config in (("ppo", PPOConfig()), ("network", NetworkConfig()),
                            ("weight_learning", WeightLearning()), ("warm_start", WarmStart())):
        for f in dataclasses.fields(config):
            if isinstance(getattr(config, f.name), dict):
                out[f"{section}.{f.name}"] = dict(getattr(config, f.name))
    return out


def _apply(settings: dict, ov: Override, sources: dict, defaults: dict) -> None:
    """One override into a stage's raw settings (section tables and stage keys), in place."""
    node, parts = settings, ov.parts
    for depth, p in enumerate(parts[:-1]):
        if node.get(p) is None:
            node[p] = copy.deepcopy(defaults.get(".".join(parts[:depth + 1]), {}))
        if not isinstance(node[p], dict):
            raise ValueError(f"{ov.flag}: {'.'.join(parts[:depth + 1])} is not a table")
        node = node[p]
    leaf, value = parts[-1], copy.deepcopy(ov.value)
    if isinstance(value, dict) and not ov.replace:
        base = node.get(leaf)
        if base is None:
            base = defaults.get(".".join(parts), {} if len(parts) == 1 else None)
        if isinstance(base, dict):
            value = merge_tables(base, value)
    node[leaf] = value
    key = ".".join(parts)
    if ov.replace or not isinstance(ov.value, dict):
        for k in [k for k in sources if k == key or k.startswith(key + ".")]:
            del sources[k]
    if isinstance(ov.value, dict):
        for k, v in ov.value.items():
            _leaf_sources(f"{key}.{k}", v, ov.flag, sources)
        if ov.replace or len(parts) > 1:
            sources[key] = ov.flag
    else:
        sources[key] = ov.flag


def load(name, overrides=(), replacements=()) -> tuple[dict, list[Stage]]:
    """(raw preset, resolved stages); overrides and replacements as stages_of takes them;
    settings a dataclass refuses raise DataFileError naming the file and the stage's table, or
    ValueError naming the command-line item that gave them."""
    path = preset_path(name)
    data = read_toml(path)
    return data, stages_of(data, path, overrides, replacements)


def _table(value, path, field) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DataFileError(path, field, f"expected a table, got {type(value).__name__} ({value!r:.60}); "
                            "allowed: a table of settings")
    return value


def _leaf_sources(prefix: str, value, source: str, out: dict) -> None:
    """out[prefix] = source, and the same for every key inside a table value (a.b.c)."""
    out[prefix] = source
    if isinstance(value, dict):
        for k, v in value.items():
            _leaf_sources(f"{prefix}.{k}", v, source, out)


def _file_settings(data: dict, raw: dict, k: int, path, origin: str = "preset") -> tuple[dict, dict]:
    """Stage k's settings from the file alone (top-level tables merged with the stage's own) and
    where each came from (a table's keys each their own source)."""
    settings, sources = {}, {}
    for s in SECTIONS:
        top = _table(data.get(s), path, s)
        own = _table(raw.get(s), path, f"stages[{k}].{s}")
        settings[s] = merge_tables(top, own)
        for f, v in top.items():
            _leaf_sources(f"{s}.{f}", v, origin, sources)
        for f, v in own.items():
            if isinstance(v, dict) and isinstance(top.get(f), dict):  # merged key by key
                for g, w in v.items():
                    _leaf_sources(f"{s}.{f}.{g}", w, f"{origin} stages[{k}]", sources)
            else:
                for g in [g for g in sources if g.startswith(f"{s}.{f}.")]:
                    del sources[g]
                _leaf_sources(f"{s}.{f}", v, f"{origin} stages[{k}]", sources)
    for key in (*STAGE_TABLES, "name", "stop_at_timesteps"):
        if key in raw:
            settings[key] = copy.deepcopy(raw[key])
            _leaf_sources(key, raw[key], f"{origin} stages[{k}]", sources)
    return settings, sources


def _build(settings: dict, k: int) -> Stage:
    """The Stage of one stage's raw settings (ValueError or TypeError naming the table via
    the `where` attribute)."""
    where = f"stages[{k}]"
    try:
        env = _tuples(settings["env"])
        if "task" not in env:
            raise ValueError("env.task is missing (the stage's task)")
        from taichi_insect.rl import registered

        if env["task"] not in registered():  # refuse bad env settings now, not at the stage's start
            from taichi_insect.physics.species import load_species
            from taichi_insect.rl.env.config import EnvConfig

            config = EnvConfig().replace(**env)
            for sp in config.species:  # the run loads them first thing: a bad name fails here too
                load_species(sp)
        where = f"stages[{k}].ppo"
        ppo = PPOConfig().replace(**_tuples(settings["ppo"]))
        from taichi_insect.rl.env.config import EnvConfig

        samples = ppo.num_steps * env.get("num_envs", EnvConfig.num_envs)  # the env's own default
        if not ppo.num_minibatches <= samples:
            raise ValueError(f"num_minibatches ({ppo.num_minibatches}) must be at most the rollout's "
                             f"num_steps x env.num_envs = {samples} samples (a minibatch holds at least one)")
        where = f"stages[{k}].network"
        network = NetworkConfig().replace(**_tuples(settings["network"]))
        where = f"stages[{k}].weight_learning"
        weights = WeightLearning().replace(**settings["weight_learning"])
        where = f"stages[{k}].warm_start"
        if not isinstance(settings.get("warm_start", {}), dict):
            raise ValueError(f"warm_start must be a table; got {settings['warm_start']!r:.60}")
        warm = WarmStart().replace(**settings.get("warm_start", {}))
        where = f"stages[{k}].name"
        name = settings.get("name", f"stage{k}")
        if not isinstance(name, str) or not STAGE_NAME.fullmatch(name) or ".." in name:
            raise ValueError(f"stage name {name!r:.80} is not allowed: it names the stage's folder, so "
                             "1 to 64 letters, digits, '_', '.' or '-', starting with a letter or digit, "
                             "no '..'")
        where = f"stages[{k}].select"
        select = None if settings.get("select") is None else Selection.from_dict(settings["select"])
        where = f"stages[{k}].stop_at_timesteps"
        return Stage(name, env, ppo, network, weights, warm, settings.get("stop_at_timesteps"), select)
    except (ValueError, TypeError, DataFileError) as exc:
        exc.where = where
        raise


def stages_of(data: dict, path, overrides=(), replacements=(), origin: str = "preset") -> list[Stage]:
    """The resolved stages of a raw preset (a TOML table; `path` names it in errors) with the
    command line's overrides, applied in their order: each a `--set` item (a string), or a
    (kind, item) pair with kind "set" or "replace"; `replacements` are `--replace` items after
    them (module docstring). Each Stage's `sources` says where each value came from, `origin`
    naming the table's own values ("preset"; a run from flags says "flags")."""
    if not isinstance(data, dict):
        raise DataFileError(path, None, "expected a table of settings")
    unknown = sorted(set(data) - set(SECTIONS) - {"description", "stages"})
    if unknown:
        raise DataFileError(path, unknown[0],
                            f"unknown table; allowed: description, {', '.join(SECTIONS)}, stages")
    stages_raw = data.get("stages") or [{}]
    if not isinstance(stages_raw, list):
        raise DataFileError(path, "stages", "must be an array of tables ([[stages]])")
    for k, raw in enumerate(stages_raw, 1):
        if not isinstance(raw, dict):
            raise DataFileError(path, f"stages[{k}]", f"expected a table ([[stages]]), got "
                                f"{type(raw).__name__}")
        bad = sorted(set(raw) - set(STAGE_KEYS))
        if bad:
            raise DataFileError(path, f"stages[{k}].{bad[0]}",
                                f"unknown key; allowed: {', '.join(STAGE_KEYS)}")
    items = [item if isinstance(item, tuple) else ("set", item) for item in overrides]
    items += [("replace", item) for item in replacements]
    ovs = []
    for kind, item in items:
        if kind not in ("set", "replace"):
            raise ValueError(f"an override is --set or --replace, not {kind!r}")
        ovs.append(parse_override(item, len(stages_raw), path, replace=kind == "replace"))
    for ov in ovs:
        if ov.parts == ("description",):
            data["description"] = ov.value
    stages = []
    for k, raw in enumerate(stages_raw, 1):
        mine = [ov for ov in ovs if ov.stage in (None, k) and ov.parts != ("description",)]
        try:
            stage, sources = _resolve(data, raw, k, path, mine, origin)
        except (ValueError, TypeError, DataFileError) as exc:
            raise _blame(exc, data, raw, k, path, mine, origin) from None
        stages.append(dataclasses.replace(stage, sources=_full_sources(stage, sources)))
    return stages


def _resolve(data, raw, k, path, overrides, origin) -> tuple[Stage, dict]:
    """Stage k built from the file and the overrides that target it, with its sources."""
    settings, sources = _file_settings(data, raw, k, path, origin)
    defaults = default_tables()
    for ov in overrides:
        _apply(settings, ov, sources, defaults)
    return _build(settings, k), sources


def _builds(data, raw, k, path, overrides, origin) -> bool:
    try:
        _resolve(data, raw, k, path, overrides, origin)
        return True
    except (ValueError, TypeError, DataFileError):
        return False


def _blame(exc, data, raw, k, path, mine, origin) -> Exception:
    """The error of a stage that does not build: on the command-line items when the file's own
    settings build (the file is not at fault): the items without which the stage builds, else
    all of them; otherwise on the file's table."""
    if isinstance(exc, DataFileError) and exc.path == str(path):  # the file's own table, named already
        return exc
    message = str(exc)
    if mine and _builds(data, raw, k, path, [], origin):
        guilty = [ov for ov in mine if _builds(data, raw, k, path, [o for o in mine if o is not ov], origin)]
        flags = ", ".join(ov.flag for ov in (guilty or mine))
        return ValueError(f"{flags}: {message} (stage {k}, {getattr(exc, 'where', '')})")
    return DataFileError(path, getattr(exc, "where", f"stages[{k}]"), message)


def _full_sources(stage: Stage, given: dict) -> dict:
    """{dotted key: where it came from} for every setting of the stage: 'default', 'preset'
    (the file's top level), 'preset stages[K]' or the command-line flag."""
    d = stage.to_dict()
    out = {}
    for section in (*SECTIONS, "warm_start"):
        table = d[section] or {}
        for f in table:
            key = f"{section}.{f}"
            out[key] = given.get(key, "default")
            out.update({g: src for g, src in given.items() if g.startswith(key + ".")})
    for key in ("name", "stop_at_timesteps", "select"):
        out[key] = given.get(key, "default")
        out.update({g: src for g, src in given.items() if g.startswith(key + ".")})
    return out
