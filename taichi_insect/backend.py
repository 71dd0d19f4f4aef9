"""The one module that initialises Taichi.

`init()` picks the backend (CUDA when available, else CPU; overridable by the
`TAICHI_INSECT_ARCH` environment variable or an explicit `arch=` argument), the default
float precision, CPU thread count, seed and offline-cache location, and turns off
Taichi's network version check. When the offline cache holds no kernel yet (a machine's first
run), it prints one line to stderr saying that the kernels compile now and for about how long.
Calling it again with the same settings does nothing;
calling it with different settings re-initialises Taichi (kernels recompile, existing
Taichi fields become invalid, torch tensors are unaffected). Nothing here runs at import.

Several processes on one machine (torchrun sets LOCAL_WORLD_SIZE): the CPU threads default to
the cores / LOCAL_WORLD_SIZE each. On CUDA, Taichi opens device 0 of the visible ones (the rank's
own GPU: rl/ppo/distributed.py narrows CUDA_VISIBLE_DEVICES) and preallocates its memory pool there,
1 GB by default (ti.init's device_memory_GB); `TAICHI_INSECT_CUDA_MEMORY_FRACTION` (0-1) sets
ti.init(device_memory_fraction=...) instead, bounding Taichi's share so torch keeps the rest.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

ARCH_ENV = "TAICHI_INSECT_ARCH"
CUDA_MEMORY_ENV = "TAICHI_INSECT_CUDA_MEMORY_FRACTION"
PRECISIONS = ("f32", "f64")
ARCHS = ("auto", "cpu", "cuda", "vulkan")
CPU_MIN_BLOCK = 512
"""Taichi 1.7's CPU backend splits an outer range-for among its threads in blocks of at least
this many iterations (the pass make_cpu_multithreaded_range_for, a constant there), so a loop
over up to 512 insects runs on one thread (and up to 1,023 unevenly). The physics kernels loop over
items x stride slots and skip all but every stride-th (`BackendConfig.loop_stride`): each
thread then steps its share of the insects, each insect with the same arithmetic as before."""


@dataclass(frozen=True)
class BackendConfig:
    """What `init` chose. arch: "cpu" or "cuda"...; precision: "f32" or "f64"."""

    arch: str
    precision: str
    threads: int
    seed: int
    offline_cache_dir: str

    @property
    def torch_dtype(self):
        import torch

        return torch.float64 if self.precision == "f64" else torch.float32

    @property
    def torch_device(self) -> str:
        return "cuda" if self.arch == "cuda" else "cpu"

    def loop_stride(self, items: int) -> int:
        """Slots per item for a kernel whose outer loop runs over `items` (insects) and does one
        item's work on every stride-th slot (see CPU_MIN_BLOCK): 1 off the CPU or when the items
        alone fill every thread's block, else enough slots for each thread to get its share."""
        if self.arch != "cpu" or self.threads <= 1 or items <= 0:
            return 1
        return max(1, -(-CPU_MIN_BLOCK * self.threads // items))


_current: BackendConfig | None = None


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send what Taichi prints on import and init (its banner) to stderr, keeping stdout
    for the commands' JSON output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _cuda_available() -> bool:
    try:
        import torch

        return bool(torch.cuda.is_available())
    except Exception:  # pragma: no cover - torch import failure
        return False


def default_threads() -> int:
    """The cores, shared among the processes torchrun starts on this machine (LOCAL_WORLD_SIZE)."""
    return max(1, (os.cpu_count() or 1) // max(1, int(os.environ.get("LOCAL_WORLD_SIZE", "1") or 1)))


def default_cache_dir() -> str:
    env = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    if env:
        return env
    return str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "taichi_insect")


FIRST_COMPILE_MIN = (2, 4)
"""Minutes a machine's first run spends compiling Taichi kernels on a 2-core CPU: a first `trim`
took 222 s against 29 s once its kernels were cached, a first training run compiles a similar
set (the step, the camera, the state copies)."""
_notice_shown = False


def cache_is_empty(cache_dir) -> bool:
    """True when the offline cache folder holds no compiled kernel yet (Taichi writes one
    `<key>.tic` file per kernel beside a `ticache.tcb` index, in the folder or, for some
    backends, a subfolder of it): the next kernel launches compile from scratch."""
    d = Path(cache_dir)
    if not d.is_dir():
        return True
    return not any(True for pattern in ("*.tic", "*/*.tic") for _ in d.glob(pattern))


def first_compile_notice(cache_dir, arch: str) -> str | None:
    """The one-line notice `init` prints (stderr) before a machine's first kernel compile, or
    None when the cache already holds kernels."""
    if not cache_is_empty(cache_dir):
        return None
    lo, hi = FIRST_COMPILE_MIN
    cores = os.cpu_count() or 1
    where = "on this 2-core CPU" if cores <= 2 else f"on a 2-core CPU, less on this {cores}-core machine"
    return (f"taichi-insect: first run on this machine: compiling Taichi kernels ({arch}) into {cache_dir} "
            f"(about {lo}-{hi} min {where}; later runs reuse them)")


def _announce_first_compile(cache_dir, arch: str) -> None:
    """Print first_compile_notice once per process (local rank 0 only under torchrun)."""
    global _notice_shown
    if _notice_shown or os.environ.get("LOCAL_RANK", "0") not in ("", "0"):
        return
    _notice_shown = True
    notice = first_compile_notice(cache_dir, arch)
    if notice:
        print(notice, file=sys.stderr, flush=True)


def init(arch: str | None = None, precision: str = "f32", threads: int | None = None,
         seed: int = 0, offline_cache_dir: str | None = None) -> BackendConfig:
    """Initialise Taichi once; return the configuration in force."""
    global _current
    with _stdout_to_stderr():
        import taichi as ti

    arch = (arch or os.environ.get(ARCH_ENV) or "auto").lower()
    if arch not in ARCHS:
        raise ValueError(f"arch {arch!r} is not supported; allowed: {', '.join(ARCHS)} "
                         f"(also settable through ${ARCH_ENV})")
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not supported; allowed: {', '.join(PRECISIONS)}")
    if arch == "auto":
        arch = "cuda" if _cuda_available() else "cpu"
    threads = int(threads if threads is not None else default_threads())
    cache = offline_cache_dir or default_cache_dir()
    wanted = BackendConfig(arch, precision, threads, int(seed), cache)
    if _current == wanted:
        return _current
    ti_arch = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}[arch]
    kwargs = dict(
        arch=ti_arch,
        default_fp=ti.f64 if precision == "f64" else ti.f32,
        default_ip=ti.i32,
        random_seed=int(seed),
        offline_cache=True,
        offline_cache_file_path=cache,
        log_level=ti.WARN,
        check_out_of_bound=False,
    )
    if arch == "cpu":
        kwargs["cpu_max_num_threads"] = threads
    if arch == "cuda" and os.environ.get(CUDA_MEMORY_ENV):
        kwargs["device_memory_fraction"] = float(os.environ[CUDA_MEMORY_ENV])
    _announce_first_compile(cache, arch)
    with _stdout_to_stderr():
        ti.init(**kwargs)
    _current = wanted
    return _current


def current() -> BackendConfig:
    """The configuration in force, initialising with defaults if needed."""
    return _current if _current is not None else init()


def ensure(precision: str | None = None, arch: str | None = None) -> BackendConfig:
    """Initialise if needed; re-initialise only when a different precision/arch is asked."""
    cfg = _current
    if cfg is None:
        return init(arch=arch, precision=precision or "f32")
    if (precision and precision != cfg.precision) or (arch and arch != cfg.arch):
        return init(arch=arch or cfg.arch, precision=precision or cfg.precision,
                    threads=cfg.threads, seed=cfg.seed, offline_cache_dir=cfg.offline_cache_dir)
    return cfg
