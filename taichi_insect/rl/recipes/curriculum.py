"""Curricula: a sequence of training stages, each warm-started from the previous stage's last
checkpoint (networks and normaliser; fresh optimiser, reward weights and counters).

A `Stage` is one run's whole configuration. `run_stages(run_dir, stages)` runs stage k in
RUN_DIR/<k>_<name>/; rerunning it skips finished stages and resumes an unfinished one, so a
killed curriculum continues where it stopped. A stage with `select` keeps checkpoints along
the way and hands on the best of them on a selection seed (selection.py), not its last. Each
stage folder holds stage.json (its place in the curriculum, its stop iteration and selection),
so `resume_stage` (`train --resume STAGE_DIR`) continues one stage as the curriculum would.
Presets (presets.py) are curricula in data files; `train --curriculum` builds the paper's
beginner -> intermediate -> expert one from flags (goal, track, avoid; the avoid level's depth
encoder is new, its trunk inputs start at zero so the warm-started policy first acts as before).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

from taichi_insect import jsonio
from taichi_insect.atomic import write_json
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.networks import NetworkConfig
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import WeightLearning
from taichi_insect.rl.ppo.warm_start import WarmStart
from taichi_insect.rl.recipes.selection import Selection, select_checkpoint, selected


@dataclass(frozen=True)
class Stage:
    """One training run of a curriculum. env: EnvConfig fields with the "task"."""

    name: str
    env: dict
    ppo: PPOConfig = field(default_factory=PPOConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    weights: WeightLearning = field(default_factory=WeightLearning)
    warm_start: WarmStart = field(default_factory=WarmStart)
    stop_at_timesteps: int | None = None
    """End the stage after this many env steps (rounded down to whole iterations, at least one)
    of its `ppo.total_timesteps` schedule, over which the learning rate still anneals; None: run
    the schedule to its end. A stage stopped so trains exactly as the first part of the whole
    schedule (the hoverfly-avoid preset's `avoid` stage; data/policies/README.md)."""
    select: Selection | None = None
    """Keep checkpoints along the stage and make the best on a selection seed its output
    (selection.py); None: the stage's output is its last checkpoint."""
    sources: dict = field(default_factory=dict, compare=False)
    """{dotted setting: where its value came from} ('default', 'preset', 'preset stages[K]', a
    command-line flag); presets.stages_of fills it, `train --dry-run` shows it."""

    def __post_init__(self):
        s = self.stop_at_timesteps
        if s is not None and (isinstance(s, bool) or not isinstance(s, int)
                              or not 0 < s <= self.ppo.total_timesteps):
            raise ValueError(f"stop_at_timesteps must be an integer in 1..ppo.total_timesteps "
                             f"({self.ppo.total_timesteps}); got {s!r} (a run that shrinks the schedule "
                             f"sets it too: --set stages.K.stop_at_timesteps=N)")

    def stop_iteration(self, batch_size: int, num_iterations: int) -> int:
        """The iteration the stage ends at, for a run of `num_iterations` of `batch_size` steps."""
        if self.stop_at_timesteps is None:
            return num_iterations
        return min(num_iterations, max(1, self.stop_at_timesteps // batch_size))

    def to_dict(self) -> dict:
        return {"name": self.name, "env": dict(self.env), "ppo": self.ppo.to_dict(),
                "network": dict(self.network.__dict__), "weight_learning": dict(self.weights.__dict__),
                "warm_start": dict(self.warm_start.__dict__), "stop_at_timesteps": self.stop_at_timesteps,
                "select": None if self.select is None else dict(self.select.__dict__)}


STAGE_RECORD = "stage.json"


def _record_stage(stage_dir: Path, index: int, stage: Stage, stop: int, of: int,
                  settings: dict | None = None) -> None:
    """Write STAGE/stage.json: what `resume_stage` needs to continue the stage as run_stages does
    (of: the run's number of stages, for the progress label), and the stage's settings
    (`settings`, default the stage's own), which a rerun compares."""
    record = {"index": index, "of": of, "name": stage.name, "stop_iteration": stop,
              "select": asdict(stage.select) if stage.select else None,
              "settings": stage_settings(stage) if settings is None else settings}
    write_json(stage_dir / STAGE_RECORD, record)


def _plain(obj):
    """JSON's view of a settings table (tuples as lists), for comparing with a recorded one."""
    return json.loads(jsonio.dumps(obj))


def stage_settings(stage: Stage) -> dict:
    """A stage's settings as recorded and compared: its env resolved over EnvConfig's defaults
    (so that a default given explicitly or left out compare equal; an env registered with
    rl.register keeps its own table), as JSON values."""
    return _plain(_env_resolved(stage.to_dict()))


def _env_resolved(d: dict) -> dict:
    """Settings with their env table resolved over EnvConfig's defaults, in today's sections
    (older flat keys migrated), when it is valid and the insects'."""
    from taichi_insect.rl import registered

    env = d.get("env")
    if isinstance(env, dict) and env.get("task") not in registered():
        from taichi_insect.rl.env.config import EnvConfig

        try:
            d = {**d, "env": EnvConfig().replace(**{k: tuple(v) if isinstance(v, list) else v
                                                   for k, v in env.items()}).to_dict()}
        except (TypeError, ValueError):
            pass
    return d


def _flat(d, prefix="") -> dict:
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def recorded_settings(stage_dir: Path) -> dict | None:
    """The settings a stage folder's stage.json recorded, their env in today's form (None: no
    record, or one written before settings were recorded)."""
    settings = (_read_record(Path(stage_dir)) or {}).get("settings")
    return _plain(_env_resolved(settings)) if isinstance(settings, dict) else None


def settings_changes(run_dir, stages, start_stage: int = 1) -> list[str]:
    """'stage K name: key: recorded -> now' for every setting of a stage already begun in RUN_DIR
    whose recorded value differs from the stage's now."""
    changes = []
    for k, stage in enumerate(stages, 1):
        if k < start_stage:
            continue
        stage_dir = Path(run_dir) / f"{k}_{stage.name}"
        old = recorded_settings(stage_dir)
        if old is None or not (stage_dir / "checkpoints" / "latest.pt").exists():
            continue
        before, now = _flat(old), _flat(stage_settings(stage))
        for key in sorted(set(before) | set(now)):
            if before.get(key, "(unset)") != now.get(key, "(unset)"):
                changes.append(f"stage {k} {stage.name}: {key}: {before.get(key, '(unset)')!r} -> "
                               f"{now.get(key, '(unset)')!r}")
    return changes


ON_CHANGE = ("refuse", "continue", "restart")


def stage_label(index, of, name) -> str:
    """The progress label of a preset's stage: "stage 2/3 fine" ("stage 2 fine" when the count is unknown)."""
    return f"stage {index}/{of} {name}" if of else f"stage {index} {name}"


def _finish_stage(trainer, stage_dir: Path, stop: int, select: Selection | None, progress: bool,
                  until_iteration: int | None = None, label: str | None = None,
                  allow_species_mismatch: bool = False) -> dict:
    """Train the stage to its stop (or until_iteration, if sooner), then select if it reached it."""
    if trainer.iteration >= stop:
        res = {"run_dir": str(stage_dir), "skipped": "finished"}
    else:
        until = stop if until_iteration is None else min(stop, until_iteration)
        res = trainer.train(until_iteration=until, snapshot_every=select.every_iterations if select else None,
                            label=label)
    if select is not None and trainer.iteration >= stop:
        res["selected"] = str(selected(stage_dir, select)
                              or select_checkpoint(stage_dir, select, progress, allow_species_mismatch))
    return res


def resume_stage(stage_dir, progress: bool = True, until_iteration: int | None = None,
                 allow_species_mismatch: bool = False) -> dict:
    """Continue one stage of a curriculum run (a folder with stage.json) to its stop iteration,
    keeping its checkpoints and selecting as the curriculum would; until_iteration stops it sooner."""
    from taichi_insect.rl.ppo.trainer import Trainer

    stage_dir = Path(stage_dir)
    path = stage_dir / STAGE_RECORD
    try:
        record = json.loads(path.read_text())
        stop = record["stop_iteration"]
        select = Selection.from_dict(record["select"]) if record["select"] is not None else None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a stage record written by a curriculum run ({e})") from e
    if isinstance(stop, bool) or not isinstance(stop, int) or stop < 1:
        raise ValueError(f"{path}: stop_iteration must be an integer >= 1; got {stop!r}")
    trainer = Trainer.resume(stage_dir, progress=progress, allow_species_mismatch=allow_species_mismatch)
    label = stage_label(record.get("index", "?"), record.get("of"), record.get("name", stage_dir.name))
    return _finish_stage(trainer, stage_dir, stop, select, progress, until_iteration, label,
                         allow_species_mismatch)


def run_stages(run_dir, stages, progress: bool = True, init_from=None, start_stage: int = 1,
               on_change: str = "refuse", allow_species_mismatch: bool = False) -> dict:
    """Run every stage in order (see the module docstring); init_from warm-starts the first run.

    start_stage K > 1 runs stages K.. only, the first of them warm-started from init_from, which
    must then stand for what stages 1..K-1 produce (for example a shipped policy trained by them).
    A rerun into a RUN_DIR whose begun stages recorded other settings (settings_changes) does as
    `on_change` says: "refuse" (ValueError listing the differences), "continue" (the begun stages
    go on as they were recorded, their stop and selection included; the others run with the new
    settings) or "restart" (RUN_DIR is moved aside to RUN_DIR.replaced-<UTC time> and every stage
    starts anew). allow_species_mismatch: resume begun stages whose species files changed, with
    a warning (checkpoint.check_species).
    """
    from taichi_insect.rl.ppo import distributed, run_lock
    from taichi_insect.rl.ppo.trainer import Trainer

    if on_change not in ON_CHANGE:
        raise ValueError(f"on_change {on_change!r} unknown; allowed: {', '.join(ON_CHANGE)}")
    distributed.init()  # before is_main(): every rank would be "main" before it
    changes = settings_changes(run_dir, stages, start_stage)
    if changes and on_change == "refuse":
        listed = "\n  ".join(changes)
        raise ValueError(f"{run_dir} holds a run of these stages with other settings:\n  {listed}\n"
                         "continue it as recorded with --on-change continue, start it anew with --on-change "
                         "restart (the old run is moved aside), or choose another --run-dir")
    if changes and on_change == "restart" and distributed.is_main():
        _move_aside(Path(run_dir))
    distributed.barrier("the run dir's check")
    lock = run_lock.acquire(run_dir) if distributed.is_main() else None
    try:
        return _run_stages(run_dir, stages, progress, init_from, start_stage, Trainer,
                           on_change == "continue", allow_species_mismatch)
    finally:
        if lock is not None:
            run_lock.release(lock)


def _move_aside(run_dir: Path) -> Path:
    """Rename RUN_DIR to RUN_DIR.replaced-<UTC time>[-N] while holding its lock and every stage
    folder's (no trainer may be writing into any of them); returns the new path."""
    import time

    from taichi_insect.rl.ppo import run_lock

    run_dir = run_dir.resolve()
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    aside = run_dir.with_name(f"{run_dir.name}.replaced-{stamp}")
    n = 1
    while aside.exists():
        n += 1
        aside = run_dir.with_name(f"{run_dir.name}.replaced-{stamp}-{n}")
    keys = [run_lock.acquire(run_dir)]
    try:
        for d in sorted(p for p in run_dir.iterdir() if p.is_dir() and (p / STAGE_RECORD).exists()):
            keys.append(run_lock.acquire(d))
        run_dir.rename(aside)
    except OSError as exc:
        raise ValueError(f"cannot move {run_dir} aside to {aside}: {exc.strerror or exc}") from None
    finally:
        for key in reversed(keys):
            run_lock.release(key)
    print(f"train: {run_dir} moved aside to {aside}; starting anew", file=sys.stderr)
    return aside


def _run_stages(run_dir, stages, progress, init_from, start_stage, Trainer, keep_recorded: bool,
                allow_species_mismatch: bool) -> dict:
    if not 1 <= start_stage <= len(stages):
        raise ValueError(f"start_stage {start_stage} is outside 1..{len(stages)} (the preset's stages)")
    if start_stage > 1 and init_from is None:
        raise ValueError(f"start_stage {start_stage} needs init_from: the checkpoint stages "
                         f"1..{start_stage - 1} would have produced")
    prev, out = init_from, []
    for k, stage in enumerate(stages, 1):
        if k < start_stage:
            out.append({"stage": stage.name, "task": stage.env.get("task"),
                        "skipped": f"init_from {init_from}"})
            continue
        stage_dir = Path(run_dir) / f"{k}_{stage.name}"
        latest = stage_dir / "checkpoints" / "latest.pt"
        record = _read_record(stage_dir) if latest.exists() else None
        if latest.exists():
            trainer = Trainer.resume(stage_dir, progress=progress,
                                     allow_species_mismatch=allow_species_mismatch)
        else:
            start = stage.warm_start if prev is None else stage.warm_start.replace(init_from=str(prev))
            trainer = Trainer(stage_dir, stage.ppo, stage.env, stage.network, stage.weights, start,
                              progress=progress)
        stop, select = stage.stop_iteration(trainer.batch_size, trainer.num_iterations), stage.select
        recorded = recorded_settings(stage_dir) if record else None
        if keep_recorded and recorded not in (None, stage_settings(stage)):
            stop = record.get("stop_iteration", stop)  # a begun stage goes on as it was recorded
            select = Selection.from_dict(record["select"]) if record.get("select") else None
        _record_stage(stage_dir, k, stage, stop, len(stages), recorded)
        res = _finish_stage(trainer, stage_dir, stop, select, progress,
                            label=stage_label(k, len(stages), stage.name),
                            allow_species_mismatch=allow_species_mismatch)
        prev = Path(res["selected"]) if "selected" in res else stage_dir
        out.append({"stage": stage.name, "task": stage.env.get("task"), **res})
    return {"stages": out, "final": str(ckpt.resolve(prev)) if prev else None}


def _read_record(stage_dir: Path) -> dict | None:
    try:
        record = json.loads((stage_dir / STAGE_RECORD).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
