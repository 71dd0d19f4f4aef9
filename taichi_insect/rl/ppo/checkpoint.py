"""Checkpoints: atomic writes, `torch.load(weights_only=True)`-safe content, clear errors.

A checkpoint is a dict of plain tensors, dicts, lists, strings and numbers, tagged with
FORMAT and VERSION. It holds the model (actor, critic, normaliser buffers), the optimisers,
the reward weights, every RNG state (torch, numpy, python), the environment snapshot
(env.get_state), the episode tracker, the iteration and step counters and the configs.
A run writes checkpoints/latest.pt (and snapshots iteration_NNNNNN.pt) at the iterations
`names_due` gives; a resume repairs the run's config.json from it (`repair_config_json`).
"""

from __future__ import annotations

import hashlib
import json
import random
import sys
from pathlib import Path

import numpy as np
import torch

from taichi_insect.atomic import remove_stale_temporaries, write_atomically, write_json
from taichi_insect.errors import DataFileError

FORMAT = "taichi_insect.ppo_checkpoint"
VERSION = 2
"""2: the env owns its reward (named terms, `reward_names`) and the PPO settings are split
(ppo_config, network, weight_learning, warm_start). Version 1 files are upgraded on load."""
READABLE_VERSIONS = (1, 2)
LEGACY_PHYSICS = "v1"


def rng_state() -> dict:
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    numpy_state = {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                   "has_gauss": int(has_gauss), "cached": float(cached)}
    return {"torch": torch.get_rng_state(), "numpy": numpy_state,
            "python": [list(x) if isinstance(x, tuple) else x for x in random.getstate()]}


def set_rng_state(state: dict):
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    keys = n["keys"].numpy().astype(np.uint32)
    np.random.set_state((n["kind"], keys, n["pos"], n["has_gauss"], n["cached"]))
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def save(path, payload: dict):
    """Write atomically (atomic.py: a temporary file beside `path`, fsync, os.replace). A failed
    write (disk full, no permission) removes the temporary file, leaves any previous
    checkpoint at `path` as it was, and raises DataFileError."""
    path = Path(path)
    remove_stale_temporaries(path)
    try:
        write_atomically(path, lambda fh: torch.save({"format": FORMAT, "version": VERSION, **payload}, fh),
                         binary=True)
    except OSError as exc:
        raise DataFileError(path, None, f"cannot write the checkpoint: {exc.strerror or exc}") from None


def species_fingerprint(env) -> dict:
    """{species: sha256 of its file} of the species an env flies ({} for an env without a
    simulator, such as the tests' point mass)."""
    sim = getattr(env, "sim", None)
    if sim is None:
        return {}
    return {sp.name: hashlib.sha256(Path(sp.path).read_bytes()).hexdigest() for sp in sim.species}


def check_species(data: dict, fingerprint: dict, path, allow_mismatch: bool = False) -> None:
    """Refuse to fly a checkpoint on species other than the ones it was trained on, or on species
    files changed since (the checkpoint's `species_sha256` against the env's `fingerprint`):
    DataFileError naming both, unless `allow_mismatch`, which warns on stderr instead. A
    checkpoint without a fingerprint (older runs) or an env without species is not checked."""
    recorded = data.get("species_sha256")
    if not isinstance(recorded, dict) or not recorded or not fingerprint:
        return
    problems = []
    for name, sha in fingerprint.items():
        if name not in recorded:
            problems.append(f"{name!r} (the policy was trained on {', '.join(map(repr, sorted(recorded)))})")
        elif recorded[name] != sha:
            problems.append(f"{name!r} whose species file changed since training (sha256 {sha[:12]}, "
                            f"trained on {str(recorded[name])[:12]})")
    if not problems:
        return
    text = f"the env flies {'; '.join(problems)}"
    if allow_mismatch:
        print(f"warning: {path}: {text}; flown anyway (--allow-species-mismatch)", file=sys.stderr)
        return
    raise DataFileError(path, "species_sha256", f"{text}. A policy flies the species it learnt on; `eval` "
                        "and `train` take --allow-species-mismatch to fly it anyway")


def check_residual_base(data: dict, base: dict | None, path) -> None:
    """Refuse to fly a residual policy (`action.residual`) on a base controller other than the one
    it learnt to correct: the checkpoint's `residual_base` (residual.fingerprint at training)
    against the env's `base`, DataFileError naming each setting that changed. A checkpoint without
    the record (older runs) or an env without a residual base is not checked."""
    recorded = data.get("residual_base")
    if not isinstance(recorded, dict) or base is None:
        return
    was, now = recorded.get("gains") or {}, base.get("gains") or {}
    changed = [f"{k} {was.get(k)!r} -> {now.get(k)!r}" for k in sorted(set(was) | set(now))
               if was.get(k) != now.get(k)]
    if recorded.get("name") != base.get("name"):
        changed.insert(0, f"controller {recorded.get('name')!r} -> {base.get('name')!r}")
    if changed:
        raise DataFileError(path, "residual_base", "the policy corrects a controller whose settings "
                            f"changed since training ({'; '.join(changed)}): retrain it on today's "
                            "controller")


def check_finite(data: dict, path) -> None:
    """Refuse a checkpoint whose policy (model or normaliser) holds NaN or infinite values."""
    for part in ("model", "normalizer"):
        if not isinstance(data.get(part), dict):
            raise DataFileError(resolve(path), part,
                                f"expected a table of tensors, got {type(data.get(part)).__name__}")
        for name, value in data[part].items():
            if not (isinstance(value, torch.Tensor) and value.is_floating_point()):
                continue
            if not torch.isfinite(value).all():
                bad = int((~torch.isfinite(value)).sum())
                raise DataFileError(resolve(path), f"{part}.{name}", f"{bad} of {value.numel()} values are "
                                    "NaN or infinite; allowed: finite numbers (a diverged or corrupt run)")


SHIPPED_PREFIX = "shipped:"
SHIPPED_DIR = Path(__file__).resolve().parents[2] / "data" / "policies"
"""`shipped:NAME` names the package's policy data/policies/NAME.pt (a preset's warm start from a
shipped policy, wherever the package is installed)."""


def resolve(path) -> Path:
    """A checkpoint file, a run directory (its checkpoints/latest.pt), or `shipped:NAME` (the
    package's data/policies/NAME.pt)."""
    if isinstance(path, str) and path.startswith(SHIPPED_PREFIX):
        path = SHIPPED_DIR / f"{path[len(SHIPPED_PREFIX):]}.pt"
    p = Path(path)
    if p.is_dir():
        p = p / "checkpoints" / "latest.pt"
    if not p.exists():
        raise DataFileError(p, None, "no such checkpoint (give a .pt file or a run directory)")
    return p


def load(path) -> dict:
    p = resolve(path)
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, wrong pickle, random bytes
        first = (str(exc).splitlines() or ["(no message)"])[0][:200]  # a zero-byte file has none
        raise DataFileError(p, None, f"not a readable taichi-insect checkpoint (truncated or corrupt?): "
                            f"{type(exc).__name__}: {first}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DataFileError(p, "format", f"not a taichi-insect PPO checkpoint (expected format {FORMAT!r})")
    if data.get("version") not in READABLE_VERSIONS:
        raise DataFileError(p, "version", f"checkpoint version {data.get('version')!r}; this code reads "
                            f"{', '.join(map(str, READABLE_VERSIONS))}")
    for key in ("model", "ppo_config", "env", "iteration", "global_step"):
        if key not in data:
            raise DataFileError(p, key, "missing from the checkpoint")
    for key, kind in (("model", dict), ("ppo_config", dict), ("env", dict), ("iteration", int),
                      ("global_step", int)):
        if not isinstance(data[key], kind) or isinstance(data[key], bool):
            raise DataFileError(p, key, f"expected {kind.__name__}, got {type(data[key]).__name__}")
    if data["iteration"] < 0 or data["global_step"] < 0:
        bad = "iteration" if data["iteration"] < 0 else "global_step"
        raise DataFileError(p, bad, f"is {data[bad]}; allowed: an integer >= 0 (a corrupt or edited "
                            "checkpoint)")
    if data["global_step"] < data["iteration"]:
        raise DataFileError(p, "global_step", f"is {data['global_step']}, fewer than its {data['iteration']} "
                            "iterations (each takes at least one step); allowed: global_step >= iteration")
    # runs record their physics version; those written before versions existed were trained
    # on v1 (the rigid-body step and the species files of data/species/legacy/v1)
    data["env"].setdefault("physics", LEGACY_PHYSICS)
    if data["version"] == 1:
        try:
            upgrade_v1(data)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise DataFileError(p, "ppo_config", f"a version 1 checkpoint that cannot be upgraded: "
                                f"{type(exc).__name__}: {exc}") from None
    return data


def upgrade_v1(data: dict) -> None:
    """A version 1 checkpoint in place to version 2: PPO settings split, the shaping options
    and reward clip moved into the env's `rewards`, the reward weights' state widened to the
    upgraded env's terms (the paper's five keep their learned parameters; a shaping term
    starts at its configured weight, which v1 held fixed)."""
    from taichi_insect.rl.env.config import upgrade_env_settings
    from taichi_insect.rl.env.rewards import PAPER_TERMS, signs_of, term_names
    from taichi_insect.rl.ppo.ppo_config import split_legacy

    old_ppo = dict(data["ppo_config"])
    env = upgrade_env_settings(data["env"], old_ppo)
    rw = data.get("reward_weights")
    if rw is not None and "rewards" in env:  # the run's own initial paper weights
        env["rewards"] = {**env["rewards"], **dict(zip(PAPER_TERMS, [float(w) for w in rw["w0"]]))}
    names = term_names(env.get("rewards") or dict(zip(PAPER_TERMS, [1.0] * 5)))
    data["env"] = env
    data["ppo_config"], data["network"], data["weight_learning"], data["warm_start"] = split_legacy(old_ppo)
    data["reward_names"] = list(names)
    if rw is not None:
        old = dict(zip(PAPER_TERMS, range(5)))
        w0 = torch.tensor([float(rw["w0"][old[n]]) if n in old else float(env["rewards"][n]) for n in names])
        h = torch.tensor([float(rw["h"][old[n]]) if n in old else 0.0 for n in names])
        data["reward_weights"] = {"w0": w0, "signs": torch.tensor(signs_of(names)), "h": h}
    data["version"] = VERSION


def snapshot_name(iteration: int) -> str:
    """The file name of the checkpoint kept at an iteration (Trainer.train's snapshot_every)."""
    return f"iteration_{int(iteration):06d}.pt"


def names_due(iteration: int, stop: int, save_every: int, snapshot_every: int | None) -> tuple:
    """The checkpoints to write after `iteration` (a run that stops at `stop`): latest.pt and the
    iteration's snapshot at a multiple of snapshot_every; latest.pt alone every save_every
    iterations and at the stop; none otherwise."""
    if snapshot_every and iteration % snapshot_every == 0:
        return ("latest.pt", snapshot_name(iteration))
    if iteration % save_every == 0 or iteration == stop:
        return ("latest.pt",)
    return ()


def repair_config_json(run_dir: Path, config) -> None:
    """On resume, a missing or unreadable RUN/config.json is rewritten from config() (a callable
    giving the checkpoint's settings, built only when the file needs it)."""
    path = Path(run_dir) / "config.json"
    try:
        json.loads(path.read_text())
        return
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    write_json(path, config())
    print(f"resume: {path} was missing or corrupt; rewritten from the checkpoint", file=sys.stderr)
