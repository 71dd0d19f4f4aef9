"""Checkpoint selection: a stage's output is the best of the checkpoints it kept along the way,
judged on a selection seed, instead of whatever its last iteration happened to be.

Why: the success rate of a PPO policy swings between nearby iterations (the hoverfly `avoid`
arrival stage's training success moved 20-30 points between 40 k-step spans, so its final
checkpoint is a draw from that spread; data/policies/README.md). Selecting on held-out episodes
is the usual answer; it is honest only when the figures reported afterwards come from other
seeds, so the selection seed must be one that no report uses (the policies README lists the
selection seed, 2024, apart from the eval seeds).

`Selection` (a preset stage's `select` table) says how often the stage keeps a checkpoint
(`every_iterations`), and how each is judged: `episodes` deterministic first episodes on
`seed`, by `evaluate` (eval/evaluate.py). The best has the highest success rate; ties go to the
lower collision rate, then to the later iteration. `select_checkpoint(stage_dir, selection)`
judges every kept checkpoint and the stage's last one, writes the scores to
STAGE/selection.json after each (a killed selection resumes without judging a checkpoint twice)
and copies the best to STAGE/checkpoints/selected.pt, the stage's output for the next stage
and for the preset's final policy. Both writes are atomic.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from taichi_insect.atomic import write_atomically, write_json

SELECTED = "selected.pt"
SCORES = "selection.json"
_SNAPSHOT = re.compile(r"iteration_(\d{6,})\.pt$")


@dataclass(frozen=True)
class Selection:
    """How a stage picks its output checkpoint (see the module docstring)."""

    every_iterations: int
    """Keep a checkpoint every this many iterations (>= 1); the last iteration's is a candidate too."""
    seed: int
    """The episodes' seed (>= 0): one no reported figure uses (the policies README's selection seed)."""
    episodes: int = 128
    """Deterministic first episodes per checkpoint (>= 1)."""

    def __post_init__(self):
        for name, lo in (("every_iterations", 1), ("seed", 0), ("episodes", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"select.{name} must be an integer >= {lo}; got {v!r}")

    @classmethod
    def from_dict(cls, d) -> Selection:
        if not isinstance(d, dict):
            raise ValueError(f"select must be a table (every_iterations, seed, episodes); got {d!r}")
        unknown = sorted(set(d) - {"every_iterations", "seed", "episodes"})
        if unknown:
            raise ValueError(f"select.{unknown[0]} is unknown; allowed: every_iterations, seed, episodes")
        missing = [k for k in ("every_iterations", "seed") if k not in d]
        if missing:
            raise ValueError(f"select.{missing[0]} is missing (every_iterations and seed are required)")
        return cls(**d)


def candidates(stage_dir) -> list[tuple[int, Path]]:
    """(iteration, path) of the checkpoints a stage kept, and of its last one, by iteration."""
    from taichi_insect.rl.ppo import checkpoint as ckpt

    folder = Path(stage_dir) / "checkpoints"
    found = {int(m.group(1)): p for p in folder.iterdir() if (m := _SNAPSHOT.match(p.name))}
    latest = folder / "latest.pt"
    last = int(ckpt.load(latest)["iteration"])
    found.setdefault(last, latest)
    return sorted(found.items())


def best(scores: list[dict]) -> dict:
    """The selected entry of `scores` (dicts with iteration, success_rate, collision_rate)."""
    return max(scores, key=lambda s: (s["success_rate"], -s["collision_rate"], s["iteration"]))


def select_checkpoint(stage_dir, selection: Selection, progress: bool = False,
                      allow_species_mismatch: bool = False) -> Path:
    """Judge the stage's candidates and return the path of the copy of the best (module docstring);
    allow_species_mismatch as `evaluate` takes it (a run resumed on changed species files)."""
    from taichi_insect.rl.eval.evaluate import evaluate

    stage_dir = Path(stage_dir)
    out = stage_dir / "checkpoints" / SELECTED
    record = stage_dir / SCORES
    settings = asdict(selection)
    done = {}
    if record.exists():
        old = json.loads(record.read_text())
        if old.get("settings") == settings:
            done = {int(s["iteration"]): s for s in old.get("scores", [])}
    scores = []
    for iteration, path in candidates(stage_dir):
        if iteration not in done:
            res = evaluate(path, episodes=selection.episodes, seed=selection.seed,
                           allow_species_mismatch=allow_species_mismatch)
            done[iteration] = {"iteration": iteration, "checkpoint": path.name,
                               "success_rate": res["success_rate"], "collision_rate": res["collision_rate"],
                               "time_to_goal_s": res["time_to_goal_s"]}
            if progress:
                print(f"select {stage_dir.name}: iteration {iteration}: success {res['success_rate']:.3f}, "
                      f"collisions {res['collision_rate']:.3f}", file=sys.stderr, flush=True)
        scores.append(done[iteration])
        _write(record, settings, scores, None)
    chosen = best(scores)
    source = stage_dir / "checkpoints" / chosen["checkpoint"]
    write_atomically(out, lambda fh: _copy(source, fh), binary=True)
    _write(record, settings, scores, chosen)
    return out


def selected(stage_dir, selection: Selection) -> Path | None:
    """The stage's selected checkpoint if a finished selection with these settings made it."""
    record, out = Path(stage_dir) / SCORES, Path(stage_dir) / "checkpoints" / SELECTED
    if not (record.exists() and out.exists()):
        return None
    old = json.loads(record.read_text())
    return out if old.get("settings") == asdict(selection) and old.get("selected") else None


def _copy(source: Path, fh):
    with open(source, "rb") as src:
        shutil.copyfileobj(src, fh)


def _write(record: Path, settings: dict, scores: list, chosen: dict | None):
    write_json(record, {"settings": settings, "scores": scores, "selected": chosen}, indent=1)
