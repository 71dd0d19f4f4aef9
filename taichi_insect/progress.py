"""Progress bars on stderr (tqdm), with an ETA.

`progress_bar(total, desc)` gives a tqdm bar, or None when bars are off: when the caller was
told `enabled=False` (a command's --no-progress), when stderr is not a terminal (a log file, a
pipe, a test's captured stream), or without tqdm. Callers then stay quiet or print their own
plain lines. `TAICHI_INSECT_PROGRESS=1` forces bars on where stderr is not a terminal (tests,
`script`), `=0` forces them off everywhere.
"""

from __future__ import annotations

import os
import sys

PROGRESS_ENV = "TAICHI_INSECT_PROGRESS"
NO_PROGRESS_HELP = "no progress bars (they are off anyway when stderr is not a terminal)"


def bars_wanted(enabled: bool = True) -> bool:
    """Whether a bar would show: `enabled`, not forced off, and stderr a terminal (or forced on)."""
    if not enabled:
        return False
    forced = os.environ.get(PROGRESS_ENV, "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # a replaced or closed stderr
        return False


def progress_bar(total: int, desc: str, initial: int = 0, enabled: bool = True, unit: str = "it"):
    """A tqdm bar on stderr counting to `total` (ETA from its rate), or None when bars are off
    (see the module docstring)."""
    if not bars_wanted(enabled):
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                leave=True)


def close(bar) -> None:
    """Close a bar from progress_bar (None is fine)."""
    if bar is not None:
        bar.close()


def track(items, desc: str, enabled: bool = True, unit: str = "it"):
    """Yield the items of a sized iterable, with a bar over them when bars are on."""
    items = list(items)
    bar = progress_bar(len(items), desc, enabled=enabled, unit=unit)
    try:
        for item in items:
            yield item
            if bar is not None:
                bar.update(1)
    finally:
        close(bar)


def write(msg: str) -> None:
    """Print one line to stderr without breaking a bar that is showing (tqdm.write)."""
    try:
        from tqdm import tqdm
    except ImportError:
        print(msg, file=sys.stderr, flush=True)
        return
    tqdm.write(msg, file=sys.stderr)
    sys.stderr.flush()
