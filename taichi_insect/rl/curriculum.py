"""The curriculum ladder: beginner -> intermediate -> expert, each level warm-started from the
previous level's last checkpoint (networks and normaliser; fresh optimiser, weights, counters).

Default tasks: goal (beginner), track (intermediate), avoid (expert, depth vision: the encoder
is new, its trunk inputs start at zero so the warm-started policy first acts as before). Level
k runs in RUN_DIR/<k>_<level>_<task>/; rerunning the command skips finished levels and resumes
an unfinished one, so a killed ladder continues where it stopped.
"""

from __future__ import annotations

from pathlib import Path

from taichi_insect.rl import checkpoint as ckpt
from taichi_insect.rl.config import LEVELS
from taichi_insect.rl.ppo_config import PPOConfig

LADDER = (("beginner", "goal"), ("intermediate", "track"), ("expert", "avoid"))


def level_of(task: str) -> str:
    """The paper's level of a task (config.LEVELS); the point-mass stand-in counts as beginner."""
    return next((lv for lv, tasks in LEVELS.items() if task in tasks), "beginner")


def run_ladder(run_dir, ppo: PPOConfig, env_overrides: dict | None = None, tasks=None, progress=True,
               init_from=None) -> dict:
    from taichi_insect.rl.trainer import Trainer

    tasks = tuple(tasks or (t for _, t in LADDER))
    levels = [(level_of(t), t) for t in tasks]
    prev, out = init_from, []
    for k, (level, task) in enumerate(levels, 1):
        level_dir = Path(run_dir) / f"{k}_{level}_{task}"
        latest = level_dir / "checkpoints" / "latest.pt"
        if latest.exists():
            trainer = Trainer.resume(level_dir, progress=progress)
            if trainer.iteration >= trainer.num_iterations:
                out.append({"level": level, "task": task, "run_dir": str(level_dir), "skipped": "finished"})
                prev = level_dir
                continue
        else:
            trainer = Trainer(level_dir, ppo, task, env_overrides, init_from=prev, progress=progress)
        res = trainer.train()
        out.append({"level": level, "task": task, **res})
        prev = level_dir
    return {"ladder": out, "final": str(ckpt.resolve(prev)) if prev else None}
