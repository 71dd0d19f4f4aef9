"""Curricula: a sequence of training stages, each warm-started from the previous stage's last
checkpoint (networks and normaliser; fresh optimiser, reward weights and counters).

A `Stage` is one run's whole configuration. `run_stages(run_dir, stages)` runs stage k in
RUN_DIR/<k>_<name>/; rerunning it skips finished stages and resumes an unfinished one, so a
killed curriculum continues where it stopped. A stage with `select` keeps checkpoints along
the way and hands on the best of them on a selection seed (selection.py), not its last. Each
stage folder holds stage.json (its place in the curriculum, its stop iteration and selection),
so `resume_stage` (`train --resume STAGE_DIR`) continues one stage as the curriculum would.
Presets (presets.py) are curricula in data files; `ladder(...)` builds the paper's beginner ->
intermediate -> expert one (goal, track, avoid; the avoid level's depth encoder is new, its
trunk inputs start at zero so the warm-started policy first acts as before).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from taichi_insect.atomic import write_json
from taichi_insect.rl.env import tasks as task_registry
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.networks import NetworkConfig
from taichi_insect.rl.ppo.ppo_config import PPOConfig
from taichi_insect.rl.ppo.reward_weights import WeightLearning
from taichi_insect.rl.ppo.selection import Selection, select_checkpoint, selected
from taichi_insect.rl.ppo.warm_start import WarmStart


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


def ladder(ppo: PPOConfig, env: dict | None = None, tasks=None) -> list[Stage]:
    """The paper's levels as stages: each task at its level, the same settings for all."""
    names = tuple(tasks or ("goal", "track", "avoid"))
    return [Stage(f"{task_registry.get(t).level}_{t}", {**(env or {}), "task": t}, ppo) for t in names]


STAGE_RECORD = "stage.json"


def _record_stage(stage_dir: Path, index: int, stage: Stage, stop: int) -> None:
    """Write STAGE/stage.json: what `resume_stage` needs to continue the stage as run_stages does."""
    record = {"index": index, "name": stage.name, "stop_iteration": stop,
              "select": asdict(stage.select) if stage.select else None}
    write_json(stage_dir / STAGE_RECORD, record)


def _finish_stage(trainer, stage_dir: Path, stop: int, select: Selection | None, progress: bool,
                  until_iteration: int | None = None) -> dict:
    """Train the stage to its stop (or until_iteration, if sooner), then select if it reached it."""
    if trainer.iteration >= stop:
        res = {"run_dir": str(stage_dir), "skipped": "finished"}
    else:
        until = stop if until_iteration is None else min(stop, until_iteration)
        res = trainer.train(until_iteration=until, snapshot_every=select.every_iterations if select else None)
    if select is not None and trainer.iteration >= stop:
        res["selected"] = str(selected(stage_dir, select) or select_checkpoint(stage_dir, select, progress))
    return res


def resume_stage(stage_dir, progress: bool = True, until_iteration: int | None = None) -> dict:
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
    trainer = Trainer.resume(stage_dir, progress=progress)
    return _finish_stage(trainer, stage_dir, stop, select, progress, until_iteration)


def run_stages(run_dir, stages, progress: bool = True, init_from=None, start_stage: int = 1) -> dict:
    """Run every stage in order (see the module docstring); init_from warm-starts the first run.

    start_stage K > 1 runs stages K.. only, the first of them warm-started from init_from, which
    must then stand for what stages 1..K-1 produce (for example a shipped policy trained by them).
    """
    from taichi_insect.rl.ppo.trainer import Trainer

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
        if latest.exists():
            trainer = Trainer.resume(stage_dir, progress=progress)
        else:
            start = stage.warm_start if prev is None else stage.warm_start.replace(init_from=str(prev))
            trainer = Trainer(stage_dir, stage.ppo, stage.env, stage.network, stage.weights, start,
                              progress=progress)
        stop = stage.stop_iteration(trainer.batch_size, trainer.num_iterations)
        _record_stage(stage_dir, k, stage, stop)
        res = _finish_stage(trainer, stage_dir, stop, stage.select, progress)
        prev = Path(res["selected"]) if "selected" in res else stage_dir
        out.append({"stage": stage.name, "task": stage.env.get("task"), **res})
    return {"stages": out, "final": str(ckpt.resolve(prev)) if prev else None}
