"""glibc's malloc settings for training: keep freed memory for reuse instead of giving it back.

A PPO iteration frees and allocates the same large tensors over and over (the update's
minibatch activations, 1-16 MB each). By default glibc serves blocks above a threshold that it
adapts as it goes with fresh `mmap`s, and gives the top of its heap back to the kernel once
more than twice that threshold is free; each such block is then page-faulted in and zeroed
again on its next use. Measured on this 2-core CPU, three rollouts and updates of the Morpho
`pillars` stage (64 envs, 32x32 depth) in one process: 3.45 M minor page faults and 9.7 s of
system time in 49.8 s with the defaults, 0.15 M and 1.0 s in 43.7 s with the settings below.

`keep_freed_memory()` sets what `MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=...`
would at start-up: blocks up to 32 MiB (glibc's upper limit for the threshold on 64-bit) come
from the heap, and the heap is trimmed only when 1 GiB at its top is free. The process's
resident memory then stays at its peak, which a training run reaches in its first iteration.
It changes no computed value. It does nothing outside glibc (macOS, Windows, musl), when
TAICHI_INSECT_MALLOC=default is set, or when the user set glibc's malloc variables themselves.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

M_TRIM_THRESHOLD = -1  # glibc malloc.h
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 1024 * 1024 * 1024
USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "GLIBC_TUNABLES")

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Apply the settings once per process; True when they are in effect."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if not sys.platform.startswith("linux") or os.environ.get("TAICHI_INSECT_MALLOC") == "default" \
            or any(k in os.environ for k in USER_SETTINGS):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _applied = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
        bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
