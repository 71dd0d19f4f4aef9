"""Progress bars on stderr: tqdm when it is installed, else none (callers then stay quiet or
print their own lines)."""

from __future__ import annotations

import sys


def progress_bar(total: int, desc: str, initial: int = 0):
    """A tqdm bar on stderr, or None without tqdm."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc=desc, file=sys.stderr, dynamic_ncols=True)
