"""One trainer per run directory: an advisory lock on RUN_DIR/.lock held while a trainer lives.

Two `train --resume RUN_DIR` at once would both append to scalars.csv and overwrite each other's
checkpoints. The lock is `fcntl.flock` on a file that also holds the holder's process id, so the
second trainer refuses naming it; the operating system drops the lock when the holder exits,
however it exits, so a killed run never leaves a stale lock. Within one process the lock is
re-entrant (a trainer resumed in the process that trained it, as the tests do): handles are
counted per directory and the file is unlocked when the last is released.
"""

from __future__ import annotations

import os
from pathlib import Path

LOCK_NAME = ".lock"
_HELD: dict[str, list] = {}
"""{resolved run dir: [open lock file, count of handles]} of this process."""


class RunDirLocked(ValueError):
    """Another process holds the run directory's lock."""


def _holder(path: Path) -> str:
    try:
        pid = path.read_text().strip()
    except OSError:
        pid = ""
    return f"pid {pid}" if pid.isdigit() else "another process"


def acquire(run_dir) -> str:
    """Lock RUN_DIR (made if missing) for this process; returns the key for release().
    Raises RunDirLocked naming the holder when another process has it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        return ""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    key = str(run_dir.resolve())
    if key in _HELD:
        _HELD[key][1] += 1
        return key
    path = run_dir / LOCK_NAME
    fh = open(path, "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise RunDirLocked(f"{run_dir} is in use by another trainer ({_holder(path)}, its lock {path}); "
                           "wait for it to finish or stop it, then run again") from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"{os.getpid()}\n")
    fh.flush()
    _HELD[key] = [fh, 1]
    return key


def release(key: str) -> None:
    """Give back one handle; the last one unlocks (the file stays, empty of meaning)."""
    held = _HELD.get(key)
    if held is None:
        return
    held[1] -= 1
    if held[1] <= 0:
        del _HELD[key]
        held[0].close()  # closing the descriptor releases the flock
