"""Scalars of a run: CSV (`scalars.csv`, one row per iteration) and TensorBoard (`tb/`).

CleanRL's names (charts/episodic_return, charts/SPS, losses/value_loss, ...): every column with
a "/" and a finite value becomes a TensorBoard scalar at the row's global step. tensorboard is a
dependency; where it cannot be imported, the CSV is still written and one warning says so. On
resume the CSV rows after the checkpoint's iteration are dropped and TensorBoard purges later
steps, so the logs continue without duplicates. `read_csv` reads a run's scalars back (the
`plot` command).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from taichi_insect.atomic import write_atomically
from taichi_insect.errors import DataFileError

_warned = False


def _summary_writer(log_dir, purge_step):
    """torch's SummaryWriter on log_dir, or None (with one warning per process) without tensorboard."""
    global _warned
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as exc:
        if not _warned:
            import sys

            print(f"warning: TensorBoard logs are off ({exc}); scalars.csv is still written "
                  "(pip install tensorboard)", file=sys.stderr, flush=True)
            _warned = True
        return None
    return SummaryWriter(str(log_dir), purge_step=purge_step)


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
        self.tb = _summary_writer(Path(run_dir) / "tb", resume_step)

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


def read_csv(run_dir) -> dict[str, list[float]]:
    """The columns of RUN_DIR/scalars.csv as floats (an empty cell: NaN), in row order; rows cut
    by a crash are skipped. A DataFileError naming the file when it is missing, empty or has no
    global_step column."""
    path = Path(run_dir) / "scalars.csv"
    if not path.is_file():
        raise DataFileError(path, None, "no such file (a training run writes one per run or stage)")
    try:
        with open(path, newline="", errors="replace") as fh:
            reader = csv.DictReader(fh)
            fields = list(reader.fieldnames or ())
            raw = list(reader)
    except (OSError, csv.Error) as exc:
        raise DataFileError(path, None, f"unreadable ({exc})") from None
    if "global_step" not in fields:
        raise DataFileError(path, "global_step", "no header with a global_step column "
                                                 "(an empty or foreign file)")
    cols: dict[str, list[float]] = {f: [] for f in fields}
    for r in raw:
        try:
            float(r["global_step"])
        except (TypeError, ValueError):
            continue
        for f in fields:
            cols[f].append(_number(r.get(f)))
    if not cols["global_step"]:
        raise DataFileError(path, "global_step", "no rows (the run logged no iteration yet)")
    return cols


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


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


def read_run(run_dir) -> list[tuple[str, dict[str, list[float]]]]:
    """[(label, columns)] of a run: RUN_DIR/scalars.csv (one run, labelled by the folder), or
    every stage folder of a preset's run (RUN_DIR/<k>_<name>/scalars.csv, in stage order,
    labelled "k_name"; stages not started yet are skipped). A DataFileError naming the folder or
    file when there is nothing to read."""
    import re

    root = Path(run_dir)
    if not root.is_dir():
        raise DataFileError(root, None, "no such run folder")
    if (root / "scalars.csv").exists():
        return [(root.name, read_csv(root))]
    stages = []
    for d in root.iterdir():
        m = re.fullmatch(r"(\d+)_(.+)", d.name)
        if m and d.is_dir() and (d / "scalars.csv").exists():
            stages.append((int(m.group(1)), d))
    if not stages:
        raise DataFileError(root, None, "neither a scalars.csv nor stage folders <k>_<name>/scalars.csv "
                                        "(give a run folder that train wrote)")
    return [(d.name, read_csv(d)) for _, d in sorted(stages)]
