"""Scalars of a run: CSV (`scalars.csv`, one row per iteration) and TensorBoard when installed.

CleanRL's names (charts/episodic_return, charts/SPS, losses/value_loss, ...). On resume the
CSV rows after the checkpoint's iteration are dropped and TensorBoard purges later steps, so
the logs continue without duplicates.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from taichi_insect.atomic import write_atomically


class ScalarLogger:
    def __init__(self, run_dir, resume_iteration: int | None = None, resume_step: int | None = None):
        """resume_step: TensorBoard drops events at this step and later (the first step not kept)."""
        self.path = Path(run_dir) / "scalars.csv"
        self.fields = None
        if resume_iteration is not None and self.path.exists():
            rows = _readable_rows(self.path)
            keep = [r for r in rows if int(float(r["iteration"])) <= resume_iteration]
            if rows:
                self.fields = list(rows[0].keys())
                fields = self.fields

                def write(fh):  # atomic: a crash here must not lose the rows kept
                    w = csv.DictWriter(fh, fields)
                    w.writeheader()
                    w.writerows(keep)
                write_atomically(self.path, write)
        elif self.path.exists():
            self.path.unlink()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=resume_step)
        except Exception:  # tensorboard not installed
            self.tb = None

    def log(self, row: dict):
        step = int(row["global_step"])
        if self.fields is None:
            self.fields = list(row.keys())
            with open(self.path, "w", newline="") as fh:
                csv.DictWriter(fh, self.fields).writeheader()
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, self.fields, extrasaction="ignore").writerow(row)
        if self.tb is not None:
            for k, v in row.items():
                if "/" in k and isinstance(v, (int, float)) and math.isfinite(v):
                    self.tb.add_scalar(k, v, step)

    def close(self):
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()


def read_csv(run_dir) -> list[dict]:
    with open(Path(run_dir) / "scalars.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _readable_rows(path) -> list[dict]:
    """The rows of a scalars.csv whose iteration parses, in order up to the first that does
    not (a row cut by a crash, or a corrupt file: the log restarts there, with a warning)."""
    import sys

    rows = []
    try:
        with open(path, newline="", errors="replace") as fh:
            for r in csv.DictReader(fh):
                try:
                    float(r["iteration"])
                except (KeyError, TypeError, ValueError):
                    print(f"resume: {path} has an unreadable row after iteration "
                          f"{rows[-1]['iteration'] if rows else 'none'}; later rows dropped", file=sys.stderr)
                    break
                rows.append(r)
    except (OSError, csv.Error) as exc:
        print(f"resume: {path} unreadable ({exc}); the log restarts", file=sys.stderr)
    return rows
