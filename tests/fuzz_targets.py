"""Fuzz targets shared by tests/test_fuzz.py (CI: a few dozen examples each) and `make fuzz`
(10,000 each): Hypothesis strategies that mutate real inputs, and one function per input
kind that feeds one mutated input to the project and returns "valid" or "clean_error".
Anything else (another exception, a hang, a non-finite "valid" result) fails the test.

Input kinds: species files, scene files, force CSV datasets, env actions, env seeds,
checkpoints. Mutations are structural (a value anywhere in the parsed file replaced by a
random value of any type, a key removed or added) and textual (bytes inserted, deleted or
flipped, lines duplicated, the file cut short: non-UTF-8 and non-TOML files included).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from taichi_insect.errors import DataFileError

ROOT = Path(__file__).resolve().parents[1] / "taichi_insect" / "data"
SPECIES_FILES = sorted((ROOT / "species").glob("*.toml")) + sorted((ROOT / "species" / "legacy" / "v1")
                                                                  .glob("*.toml"))
SCENE_FILES = sorted((ROOT / "scenes").glob("*.toml"))
OUTCOMES: Counter = Counter()
"""(kind, outcome) -> count over the session (written by test_fuzz.py's report fixture)."""


# --------------------------------------------------------------------------- TOML text
def _key(k) -> str:
    return json.dumps(str(k))


def toml_value(v) -> str:
    """One TOML value on one line (inline tables and arrays); NaN and inf as TOML writes them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(str(v))


def toml_text(data: dict) -> str:
    return "".join(f"{_key(k)} = {toml_value(v)}\n" for k, v in data.items())


scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=12), st.booleans())
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=8)


def _paths(node, prefix=()):
    """Every (path, value) inside nested dicts and lists."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated_structure(draw, data: dict) -> dict:
    """A deep copy of `data` with 1-3 structural mutations."""
    out = json.loads(json.dumps(data, default=str, allow_nan=True))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(out) if p]
        path = draw(st.sampled_from(paths))
        parent = out
        for k in path[:-1]:
            parent = parent[k]
        op = draw(st.sampled_from(["replace", "replace", "delete", "add", "scale"]))
        last = path[-1]
        if op == "replace":
            parent[last] = draw(values)
        elif op == "delete":
            del parent[last]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(values)
        elif op == "scale" and isinstance(parent[last], (int, float)) and not isinstance(parent[last], bool):
            parent[last] = parent[last] * draw(st.sampled_from([-1.0, 0.0, 1e-9, 0.5, 2.0, 1e3, 1e12]))
    return out


@st.composite
def mutated_bytes(draw, text: str) -> bytes:
    """`text` as UTF-8 with 1-4 byte-level mutations."""
    b = bytearray(text.encode())
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["insert", "delete", "flip", "cut", "dup_line"]))
        i = draw(st.integers(0, max(len(b) - 1, 0)))
        if op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del b[i:i + draw(st.integers(1, 40))]
        elif op == "flip" and b:
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "cut":
            del b[i:]
        elif op == "dup_line":
            lines = bytes(b).split(b"\n")
            k = draw(st.integers(0, len(lines) - 1))
            lines.insert(k, lines[k])
            b = bytearray(b"\n".join(lines))
    return bytes(b)


def _file_input(draw, files):
    import tomllib

    src = draw(st.sampled_from(files))
    text = src.read_text()
    if draw(st.booleans()):
        return toml_text(draw(mutated_structure(tomllib.loads(text)))).encode(), src
    return draw(mutated_bytes(text)), src


@st.composite
def species_inputs(draw):
    return _file_input(draw, SPECIES_FILES)


@st.composite
def scene_inputs(draw):
    return _file_input(draw, SCENE_FILES)


def _record(kind, outcome):
    OUTCOMES[(kind, outcome)] += 1
    return outcome


# --------------------------------------------------------------------------- targets
def species_file(content: bytes, tmp: Path) -> str:
    """Load a species file and tabulate it: a Species with a finite table, or DataFileError."""
    from taichi_insect.physics.species import load_species
    from taichi_insect.physics.species_table import SpeciesTable

    path = tmp / "fuzzed_species.toml"
    path.write_bytes(content)
    try:
        sp = load_species(path)
    except DataFileError:
        return _record("species file", "clean_error")
    table = SpeciesTable.build([sp])
    for name in ("body", "pair", "coeff", "elem"):
        assert np.isfinite(getattr(table, name)).all(), f"non-finite species table ({name}) accepted"
    return _record("species file", "valid")


def scene_file(content: bytes, tmp: Path) -> str:
    """Load a scene file: a Scene whose obstacle arrays are finite, or DataFileError."""
    from taichi_insect.scenes.scene import load_scene

    path = tmp / "fuzzed_scene.toml"
    path.write_bytes(content)
    try:
        scene = load_scene(path)
    except DataFileError:
        return _record("scene file", "clean_error")
    for name, value in vars(scene).items():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            assert np.isfinite(value).all(), f"non-finite scene array {name} accepted"
    return _record("scene file", "valid")


def csv_text(seed: int = 0) -> str:
    """A small valid force CSV (two wings, forward flight) in the CSV_LAYOUT."""
    from taichi_insect.aero_fit.dataset import write_csv_case

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, 81)
    ph = 2 * np.pi * t
    wings = {}
    for sfx in ("l", "r"):
        wings[sfx] = {"alpha": np.radians(10 + 50 * np.sin(ph)), "phi": np.radians(60 * np.cos(ph)),
                      "theta": np.radians(5 * np.sin(2 * ph)), "fx": rng.normal(size=81),
                      "fy": rng.normal(size=81), "fz": 1 + rng.normal(size=81)}
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "case.csv"
        write_csv_case(p, t, np.full(81, -0.6), wings,
                       {"species": "bumblebee", "length": 1.0, "rho": 1.0, "wind": [1.2, 0.0, 0.0],
                        "hinge_left": [0.3, 0.23, 0.23], "train": [0.0, 1.0], "test": [1.0, 2.0],
                        "elements": 8})
        return p.read_text()


@st.composite
def csv_inputs(draw):
    text = csv_text()
    if draw(st.booleans()):
        return draw(mutated_bytes(text))
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        cells = lines[k].split(",")
        j = draw(st.integers(0, len(cells) - 1))
        cells[j] = draw(st.sampled_from(["nan", "inf", "-inf", "", "1e308", "x", "0", "-1", "1,2"]))
        lines[k] = ",".join(cells)
    return ("\n".join(lines) + "\n").encode()


def csv_dataset(content: bytes, tmp: Path) -> str:
    """Load a force CSV and fit the full model by least squares: finite coefficients, or a
    clean error."""
    from taichi_insect.aero_fit import fit, prescribed
    from taichi_insect.aero_fit.dataset import load_csv_case

    path = tmp / "fuzzed.csv"
    path.write_bytes(content)
    try:
        case = load_csv_case(path)
    except DataFileError:
        return _record("CSV dataset", "clean_error")
    bf, _ = prescribed.case_basis(case)
    assert np.isfinite(bf).all(), "non-finite force basis from an accepted CSV"
    try:
        problem = fit.LinearProblem(bf, case, fit.VARIANTS["full"], "train")
    except ValueError:  # the fit's own clean refusal (a window the loads do not support)
        return _record("CSV dataset", "clean_error")
    c = problem.least_squares()
    assert np.isfinite(c).all(), "non-finite coefficients from an accepted CSV"
    return _record("CSV dataset", "valid")


DTYPES = ["float16", "float32", "float64", "int64", "uint8", "bool", "complex64"]


@st.composite
def action_inputs(draw, n: int, k: int):
    shape = draw(st.sampled_from([(n, k), (n, k), (n, k), (k, n), (n * k,), (n, k, 1), (1, k), (n, k + 1)]))
    dtype = draw(st.sampled_from(DTYPES))
    elements = st.floats(allow_nan=True, allow_infinity=True, width=16 if dtype == "float16" else 64)
    flat = draw(st.lists(elements, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
    with np.errstate(all="ignore"):
        arr = np.array(flat, dtype=np.float64).reshape(shape)
        if dtype in ("int64", "uint8", "bool"):
            arr = np.nan_to_num(arr, nan=0.0, posinf=1.0, neginf=-1.0).clip(-1e6, 1e6)
        arr = arr.astype(dtype)
    kind = draw(st.sampled_from(["torch", "numpy", "list"]))
    return arr, kind


def env_action(env, arr, kind) -> str:
    """One env step with a fuzzed action: finite observations and rewards, or ValueError /
    TypeError naming the contract."""
    import torch

    actions = torch.from_numpy(arr) if kind == "torch" else arr.tolist() if kind == "list" else arr
    try:
        obs, reward, term, trunc, info = env.step(actions)
    except (ValueError, TypeError):
        return _record("env action", "clean_error")
    assert torch.isfinite(reward).all() and torch.isfinite(obs["state"]).all()
    return _record("env action", "valid")


seed_inputs = st.one_of(st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
                        st.text(max_size=5), st.booleans(), st.none())


def env_seed(env, seed) -> str:
    try:
        env.reset(seed=seed)
    except ValueError:
        return _record("env seed", "clean_error")
    return _record("env seed", "valid")


@st.composite
def checkpoint_inputs(draw, raw: bytes):
    """Bytes of a checkpoint: byte-level damage, or a payload with one entry replaced."""
    if draw(st.booleans()):
        b = bytearray(raw)
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["cut", "flip", "zero"]))
            i = draw(st.integers(0, len(b) - 1))
            if op == "cut":
                del b[i:]
            elif op == "flip" and b:
                b[i] ^= 0xFF
            elif op == "zero":
                b[i:i + 64] = bytes(min(64, len(b) - i))
            if not b:
                break
        return ("bytes", bytes(b))
    part = draw(st.sampled_from(["model", "normalizer", "reward_weights", "ppo_config", "env", "iteration",
                                 "format", "version", "rng", "optimizer"]))
    value = draw(st.one_of(values, st.sampled_from(["nan_tensor", "shape_tensor", "delete"])))
    return ("payload", (part, value))


def checkpoint(kind, content, good_payload: dict, tmp: Path) -> str:
    """Load a fuzzed checkpoint and build its policy for eval: a finite policy, or DataFileError."""
    import copy

    import torch

    from taichi_insect.rl.ppo.policy import Policy, load_env

    path = tmp / "fuzzed.pt"
    if kind == "bytes":
        path.write_bytes(content)
    else:
        part, value = content
        data = copy.deepcopy(good_payload)
        if value == "delete":
            data.pop(part, None)
        elif value in ("nan_tensor", "shape_tensor") and isinstance(data.get(part), dict) and data[part]:
            key = next(iter(data[part]))
            if isinstance(data[part][key], torch.Tensor):
                nan = torch.full_like(data[part][key].float(), float("nan"))
                data[part][key] = nan if value == "nan_tensor" else torch.zeros(7, 3)
        else:
            data[part] = value
        torch.save(data, path)
    try:
        env, data = load_env(path)
        policy = Policy.load(path, env, data)
        model, norm = policy.model, policy.norm
    except (DataFileError, ValueError):
        return _record("checkpoint", "clean_error")
    for p in list(model.parameters()) + list(norm.buffers()):
        assert torch.isfinite(p).all(), "a policy with non-finite parameters was accepted"
    return _record("checkpoint", "valid")


# --------------------------------------------------------------------------- presets and --set
PRESET_FILES = sorted((ROOT / "presets").glob("*.toml"))
SET_KEYS = ("env", "ppo", "network", "weight_learning", "warm_start", "select", "name", "stop_at_timesteps",
            "description", "env.rewards", "env.rewards.alive", "env.num_envs", "env.species", "env.task",
            "env.episode_seconds", "env.episode_seconds.hoverfly", "env.control_wingbeats", "ppo.seed",
            "ppo.total_timesteps", "ppo.num_minibatches", "ppo.learning_rate", "ppo.lr_schedule",
            "network.hidden", "network.conv_channels", "warm_start.log_std", "select.seed", "stages",
            "stages.1", "stages.*", "bogus")


@st.composite
def preset_inputs(draw):
    """A built-in preset, mutated structurally or byte-wise (with a 2,000-deep array now and then)."""
    if draw(st.integers(0, 19)) == 0:
        return ("x = " + "[" * 2000 + "]" * 2000 + "\n").encode(), None
    return _file_input(draw, PRESET_FILES)


@st.composite
def set_inputs(draw):
    """(preset name, [KEY=VALUE, ...]): 1-3 command-line items, keys from the presets' own
    vocabulary with stage prefixes and odd parts, values any JSON or bare text."""
    items = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):  # a real setting near its default: what a user types
            key, default = draw(st.sampled_from(_real_settings()))
            scale = draw(st.sampled_from([1, 1, 2, 0.5, 0, -1, 10, 1e6]))
            value = default * scale if isinstance(default, (int, float)) and not isinstance(default, bool) \
                else default
            prefix = draw(st.sampled_from(["", "stages.1.", "stages.*."]))
            items.append(f"{prefix}{key}={json.dumps(value, allow_nan=True)}")
            continue
        key = draw(st.sampled_from(SET_KEYS))
        prefix = draw(st.sampled_from(["", "", "stages.1.", "stages.2.", "stages.*.", "stages.0.",
                                       "stages.x.", "stages.9."]))
        suffix = draw(st.sampled_from(["", "", ".extra", ".", "..a"]))
        if draw(st.booleans()):
            value = json.dumps(draw(values), allow_nan=True)
        else:
            value = draw(st.text(max_size=10))
        items.append(f"{prefix}{key}{suffix}" + ("" if draw(st.integers(0, 15)) == 0 else "=") + value)
    return draw(st.sampled_from([p.stem for p in PRESET_FILES])), items


def _real_settings() -> list:
    """(dotted key, default) of every field of the stage's settings dataclasses."""
    import dataclasses

    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.ppo.networks import NetworkConfig
    from taichi_insect.rl.ppo.ppo_config import PPOConfig
    from taichi_insect.rl.ppo.reward_weights import WeightLearning
    from taichi_insect.rl.ppo.warm_start import WarmStart

    out = []
    for name, v in EnvConfig().to_dict().items():  # the env's sections as dotted keys
        sections = name in EnvConfig.SECTIONS
        out += [(f"env.{name}.{k}", x) for k, x in v.items()] if sections else [(f"env.{name}", v)]
    for section, config in (("ppo", PPOConfig()), ("network", NetworkConfig()),
                            ("weight_learning", WeightLearning()), ("warm_start", WarmStart())):
        for f in dataclasses.fields(config):
            v = getattr(config, f.name)
            out.append((f"{section}.{f.name}", list(v) if isinstance(v, tuple) else v))
    return out


def _check_stages(stages, kind) -> str:
    """A resolved preset is sane: each stage's folder stays inside the run dir, its settings
    rebuild the same dataclasses, and its record is strict JSON."""
    from taichi_insect.rl.recipes.presets import STAGE_NAME

    for k, s in enumerate(stages, 1):
        assert STAGE_NAME.fullmatch(s.name) and ".." not in s.name, f"stage name {s.name!r} accepted"
        run = Path("/run_dir")
        assert (run / f"{k}_{s.name}").parent == run
        json.dumps(s.to_dict(), allow_nan=False)
        json.dumps(s.sources, allow_nan=False)
    return _record(kind, "valid")


def preset_file(content: bytes, tmp: Path) -> str:
    """Resolve a fuzzed preset file: sane stages, or a DataFileError / ValueError (exit 2)."""
    from taichi_insect.rl.recipes import presets

    path = tmp / "fuzzed_preset.toml"
    path.write_bytes(content)
    try:
        _, stages = presets.load(path)
    except ValueError:
        return _record("preset file", "clean_error")
    return _check_stages(stages, "preset file")


def set_items(preset: str, items: list) -> str:
    """A built-in preset with fuzzed `--set` items: sane stages, or a ValueError (exit 2)."""
    from taichi_insect.rl.recipes import presets

    try:
        _, stages = presets.load(preset, items)
    except ValueError:
        return _record("--set items", "clean_error")
    return _check_stages(stages, "--set items")
