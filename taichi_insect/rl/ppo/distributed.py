"""Data-parallel PPO over processes (torchrun): one env shard per rank, gradients averaged every
minibatch. docs/distributed.md has the commands.

torchrun sets RANK, WORLD_SIZE, LOCAL_RANK, LOCAL_WORLD_SIZE, MASTER_ADDR and MASTER_PORT; `init()`
reads them. Without them the world is one process: every function here then does nothing and
returns its input unchanged, so a single-process run is bit for bit what it was without this module.

What is synchronised, and how:
- parameters: every rank starts from rank 0's (`broadcast_params`), then applies the same averaged
  gradient every minibatch (`sync_grads`: one all-reduce of the flattened gradients, as rsl_rl
  does), so Adam keeps them identical; `check_in_sync` verifies it (TAICHI_INSECT_DDP_CHECK=1);
- the observation normaliser: every rank merges the statistics of every rank's batch (`update_norm`);
- advantage normalisation and explained variance: the global batch's mean and SD (`mean_std`, `var`);
- scalars (approximate KL, the losses, the reward weights' objective): averaged (`all_reduce_mean`);
- the learnable reward weights: their objective's gradient averaged (`sync_grads`);
- the minibatch order: every rank permutes its own shard with the same generator (`shared_generator`).
Env seeds: rank r's shard resets with seed + r * num_envs (`env_seed`), so no sub-env seed repeats.

Failures: a collective that fails (a rank died, or hung past TAICHI_INSECT_DDP_TIMEOUT_S seconds,
default 1800) raises `RankFailure` naming the ranks that stopped answering; a rank that fails with
an exception of its own first records it for the others (`announce_failure`).

Devices: gloo on the CPU, NCCL for CUDA tensors (one process group "cpu:gloo,cuda:nccl" when CUDA
is there). Taichi's CUDA backend always opens device 0 (taichi/rhi/cuda/cuda_context.cpp), so on a
machine of several GPUs `init()` narrows CUDA_VISIBLE_DEVICES to the rank's GPU (LOCAL_RANK) before
torch or Taichi opens CUDA, and pins torch to it: both then share that one device.
"""

from __future__ import annotations

import datetime
import os
import re
import signal
import socket
import sys
import threading
import time
import warnings

import torch
import torch.distributed as tdist

CHECK_ENV = "TAICHI_INSECT_DDP_CHECK"
TIMEOUT_ENV = "TAICHI_INSECT_DDP_TIMEOUT_S"
GRACE_ENV = "TAICHI_INSECT_DDP_GRACE_S"
BACKEND_ENV = "TAICHI_INSECT_DDP_BACKEND"
_KEY = "taichi_insect"  # its keys in the rendezvous store


class RankFailure(RuntimeError):
    """Another rank died, hung, or failed: the message names it."""


class NullLogger:
    """The scalar logger of ranks other than 0: they write nothing."""

    def log(self, row: dict):
        pass

    def close(self):
        pass


# ---------------------------------------------------------------------------- the process group
def is_distributed() -> bool:
    return tdist.is_available() and tdist.is_initialized() and tdist.get_world_size() > 1


def world_size() -> int:
    return tdist.get_world_size() if is_distributed() else 1


def rank() -> int:
    return tdist.get_rank() if is_distributed() else 0


def is_main() -> bool:
    """Rank 0: the one that writes logs, config.json and checkpoints."""
    return rank() == 0


def init() -> None:
    """Join the process group torchrun describes (its environment variables); a no-op without
    them (WORLD_SIZE absent or 1) or when the group exists already."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or (tdist.is_available() and tdist.is_initialized()):
        return
    if not tdist.is_available():
        raise RuntimeError("WORLD_SIZE > 1 but this torch build has no torch.distributed")
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = pin_cuda_device(local_rank)
    backend = os.environ.get(BACKEND_ENV) or ("cpu:gloo,cuda:nccl" if cuda and tdist.is_nccl_available()
                                              else "gloo")
    timeout = datetime.timedelta(seconds=float(os.environ.get(TIMEOUT_ENV, "1800")))
    tdist.init_process_group(backend, timeout=timeout)
    _record_pid()
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _stopped)  # torchrun's stop when another rank failed: say so


def finish(ok: bool = True) -> None:
    """Leave the process group: after a success every rank first waits for the others (so none
    tears down its connections while another still reads from them); after a failure at once."""
    if not (tdist.is_available() and tdist.is_initialized()):
        return
    if ok:
        barrier("the final barrier")
    try:
        tdist.destroy_process_group()
    except Exception:  # a group a lost rank broke: the process ends anyway
        pass


def end_process(code: int) -> None:
    """End a rank of a multi-process run at once, once its work is done: flush its output, then
    os._exit(code). The trainer's own clean-up (checkpoint, logs, the run lock) and the group's
    leave (finish) have run by then; what is skipped is the interpreter's shutdown, where torch's
    communication threads are torn down and, now and then, end the process in std::terminate
    (SIGABRT, 'terminate called without an active exception') instead of with `code`: measured
    2026-12-24, once in a full suite run (the killed-rank test's survivor) and once in three runs
    of tests/test_distributed.py (a rank of an uninterrupted run)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def pin_cuda_device(local_rank: int) -> bool:
    """Give this rank one GPU for torch and Taichi (see the module docstring): CUDA_VISIBLE_DEVICES
    narrowed to GPU LOCAL_RANK of the visible ones (NVML counts them without opening CUDA, which
    would fix the visible set), then torch.cuda.set_device(0). Returns whether CUDA is used; does
    nothing on a CPU-only torch or with TAICHI_INSECT_ARCH=cpu/vulkan. Not run on a GPU here yet."""
    arch = os.environ.get("TAICHI_INSECT_ARCH", "auto").lower()
    if torch.version.cuda is None or arch in ("cpu", "vulkan"):
        return False
    if torch.cuda.is_initialized():  # too late to narrow: torch follows LOCAL_RANK, Taichi keeps GPU 0
        gpu = local_rank % max(1, torch.cuda.device_count())
        torch.cuda.set_device(gpu)
        warnings.warn(f"CUDA was opened before distributed.init(): torch uses GPU {gpu}, Taichi GPU 0; "
                      "set CUDA_VISIBLE_DEVICES per rank", stacklevel=2)
        return True
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    ids = [s.strip() for s in visible.split(",") if s.strip()] if visible is not None else \
        [str(i) for i in range(max(0, torch.cuda._device_count_nvml()))]
    if visible is None and not ids and int(os.environ.get("LOCAL_WORLD_SIZE", "1")) > 1:
        warnings.warn("cannot count the GPUs (no NVML): every rank of this machine opens GPU 0 unless "
                      "CUDA_VISIBLE_DEVICES is set per rank", stacklevel=2)
    if len(ids) > 1:
        if local_rank >= len(ids):
            warnings.warn(f"LOCAL_RANK {local_rank} but {len(ids)} GPUs: ranks share GPU "
                          f"{ids[local_rank % len(ids)]} (NCCL refuses two ranks on one GPU)", stacklevel=2)
        os.environ["CUDA_VISIBLE_DEVICES"] = ids[local_rank % len(ids)]
    if not torch.cuda.is_available():
        return False
    torch.cuda.set_device(0)
    return True


def env_seed(seed: int, num_envs: int) -> int:
    """The reset seed of this rank's shard: seed + rank * num_envs (sub-env i then has that + i)."""
    return int(seed) + rank() * int(num_envs)


def shared_generator(seed: int, device) -> torch.Generator | None:
    """A generator seeded alike on every rank (the minibatch permutations); None in one process,
    which keeps torch's global RNG there."""
    if not is_distributed():
        return None
    return torch.Generator(device=device).manual_seed(int(seed))


# ---------------------------------------------------------------------------- collectives
def _collective(op, what: str):
    try:
        return op()
    except RankFailure:
        raise
    except Exception as exc:  # a rank died (connection reset), hung past the timeout, or the network failed
        raise lost_contact(exc, what) from None


def all_reduce_mean(t: torch.Tensor) -> torch.Tensor:
    """The mean of `t` over ranks (a new tensor); `t` itself in one process."""
    if not is_distributed():
        return t
    out = t.detach().clone()
    _collective(lambda: tdist.all_reduce(out), "an all-reduce")
    return out / world_size()


def mean_of_stats(stats: dict) -> dict:
    """Every value of a dict of floats averaged over ranks (one all-reduce); `stats` in one process."""
    if not is_distributed():
        return stats
    mean = all_reduce_mean(torch.tensor([float(v) for v in stats.values()], dtype=torch.float64))
    return dict(zip(stats, mean.tolist()))


def mean_std(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, SD with Bessel's correction) of x over every rank's values: in one process x.mean(),
    x.std(); else two passes of all-reduced sums, as one process holding all values would get."""
    if not is_distributed():
        return x.mean(), x.std()
    mean, v = _global_mean_var(x)
    return mean, v.sqrt()


def var(x: torch.Tensor) -> torch.Tensor:
    """The variance (Bessel's correction) of x over every rank's values (x.var() in one process)."""
    return x.var() if not is_distributed() else _global_mean_var(x)[1]


@torch.no_grad()
def _global_mean_var(x: torch.Tensor):
    x64 = x.detach().double().reshape(-1)
    s = torch.stack([torch.tensor(float(x64.numel()), dtype=torch.float64, device=x.device), x64.sum()])
    _collective(lambda: tdist.all_reduce(s), "an all-reduce")
    n, mean = s[0], s[1] / s[0]
    ss = ((x64 - mean) ** 2).sum()
    _collective(lambda: tdist.all_reduce(ss), "an all-reduce")
    return mean.to(x.dtype), (ss / (n - 1)).to(x.dtype)


def barrier(what: str) -> None:
    """Wait until every rank is here (rank 0's checkpoint on disk before anyone reads it)."""
    if is_distributed():
        _collective(tdist.barrier, what)


def sync_grads(*modules) -> None:
    """Average the gradients over ranks: one all-reduce of all of them flattened (rsl_rl's way).
    Every rank has the same parameters without a gradient (None), so the layouts agree."""
    if not is_distributed():
        return
    grads = [p.grad for m in modules for p in m.parameters() if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    _collective(lambda: tdist.all_reduce(flat), "the gradient all-reduce")
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset:offset + g.numel()].view_as(g))
        offset += g.numel()


@torch.no_grad()
def broadcast_params(*modules) -> None:
    """Every rank takes rank 0's parameters and buffers."""
    if not is_distributed():
        return
    for m in modules:
        for t in m.state_dict().values():
            _collective(lambda t=t: tdist.broadcast(t, src=0), "the start-up broadcast of rank 0's networks")


@torch.no_grad()
def update_norm(norm, x: torch.Tensor) -> None:
    """norm.update(x) with the statistics of every rank's x: each rank's count, mean and M2 are
    gathered and combined (Chan et al.), then merged into the running ones (RunningNorm.merge), in
    rank order, so every rank's normaliser stays identical. In one process: norm.update(x)."""
    if not is_distributed():
        norm.update(x)
        return
    x = x.double().reshape(-1, norm.mean.shape[0])
    b = torch.tensor([float(x.shape[0])], dtype=torch.float64, device=x.device)
    local = torch.cat([b, x.mean(0), x.var(0, unbiased=False) * b])
    parts = [torch.empty_like(local) for _ in range(world_size())]
    _collective(lambda: tdist.all_gather(parts, local), "the normaliser's all-gather")
    s = x.shape[1]
    counts, means, m2 = (torch.stack([p[sl] for p in parts]) for sl in
                         (slice(0, 1), slice(1, 1 + s), slice(1 + s, 1 + 2 * s)))
    total = counts.sum()
    mean = (counts * means).sum(0) / total
    batch_var = (m2 + counts * (means - mean) ** 2).sum(0) / total
    norm.merge(mean.to(norm.mean.device), batch_var.to(norm.mean.device), total.to(norm.mean.device))


def _to_cpu(obj):
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_cpu(v) for v in obj)
    return obj


def all_gather_list(items: list) -> list:
    """Every rank's list concatenated in rank order, on every rank (tensors on the CPU); `items`
    in one process."""
    if not is_distributed():
        return items
    out = [None] * world_size()
    _collective(lambda: tdist.all_gather_object(out, _to_cpu(items)), "an all-gather")
    return [x for part in out for x in part]


def gather_to_main(obj) -> list | None:
    """[every rank's obj] (rank order, tensors on the CPU) on rank 0, None on the others."""
    if not is_distributed():
        return [obj]
    out = [None] * world_size() if is_main() else None
    _collective(lambda: tdist.gather_object(_to_cpu(obj), out, dst=0), "the checkpoint's gather")
    return out


@torch.no_grad()
def check_in_sync(*modules, where: str = "") -> None:
    """With TAICHI_INSECT_DDP_CHECK=1: all-gather a checksum of the modules' parameters and buffers
    and raise RuntimeError naming the ranks whose copy differs from rank 0's."""
    if not is_distributed() or os.environ.get(CHECK_ENV) != "1":
        return
    flat = torch.cat([t.detach().double().reshape(-1) for m in modules for t in m.state_dict().values()])
    weights = torch.cos(torch.arange(flat.numel(), dtype=torch.float64, device=flat.device))
    local = torch.stack([flat.sum(), (flat * weights).sum()])
    parts = [torch.empty_like(local) for _ in range(world_size())]
    _collective(lambda: tdist.all_gather(parts, local), "the parameter check")
    off = [r for r, p in enumerate(parts) if not torch.equal(p, parts[0])]
    if off:
        raise RuntimeError(f"rank {rank()}: the parameters of rank(s) {', '.join(map(str, off))} differ from "
                           f"rank 0's {where} (checksums {[p.tolist() for p in parts]})")


# ---------------------------------------------------------------------------- failures
def _store():
    return tdist.distributed_c10d._get_default_store()


def announce_failure(exc: BaseException) -> None:
    """Record this rank's own error where the other ranks look when they lose contact with it."""
    if not is_distributed() or isinstance(exc, RankFailure):
        return
    first = (str(exc).splitlines() or [""])[0][:200]
    try:
        _store().set(_key(f"failed/{rank()}"), f"{type(exc).__name__}: {first}")
    except Exception:  # the store itself is gone: nothing more to tell
        pass


def _key(name: str) -> str:
    return f"{_KEY}/{os.environ.get('TORCHELASTIC_RESTART_COUNT', '0')}/{name}"


def _record_pid() -> None:
    """Where this rank runs, for the others to check when they lose contact with it."""
    _store().set(_key(f"pid/{rank()}"), f"{socket.gethostname()}:{os.getpid()}")


def _dead_here(store, k: int) -> list[int]:
    """The ranks on this machine whose process has ended (gone, or a zombie not yet reaped)."""
    dead, host = [], socket.gethostname()
    for r in range(k):
        if not store.check([_key(f"pid/{r}")]):
            continue
        where, _, pid = store.get(_key(f"pid/{r}")).decode().rpartition(":")
        if where != host:
            continue
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] in ("Z", "X"):
                    dead.append(r)
        except FileNotFoundError:
            dead.append(r)
        except OSError:  # no /proc: leave it to the wait below
            pass
    return dead


def lost_contact(exc: BaseException, what: str) -> RankFailure:
    """A RankFailure for a collective that failed, naming the lost ranks: those on this machine
    whose process has ended without marking itself alive, or, when none has, those that do not
    mark themselves alive in the rendezvous store within TAICHI_INSECT_DDP_GRACE_S seconds
    (default 3; every surviving rank marks itself)."""
    me, k = rank(), world_size()
    cause = re.sub(r"^\[[^\]]*\]\s*", "", (str(exc).splitlines() or [""])[0]).split(". ")[0][:200]
    try:
        store = _store()
        store.set(_key(f"alive/{me}"), "1")
        # A killed rank's sockets close while the kernel tears it down, a little before /proc shows it
        # ended: so look for ended processes again on every pass of the wait, not only once.
        deadline, known = time.monotonic() + float(os.environ.get(GRACE_ENV, "3")), {me}
        while True:  # until every rank is alive, told its error or ended, or the grace is over
            dead = _dead_here(store, k)
            known |= set(dead) | {r for r in range(k) if store.check([_key(f"alive/{r}")])
                                  or store.check([_key(f"failed/{r}")])}
            if len(known) == k or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        alive = {r for r in range(k) if store.check([_key(f"alive/{r}")])}
        # a survivor that answered and has exited since is not lost; while an ended rank is
        # known, a survivor slow to answer is not blamed beside it
        gone = dict.fromkeys((r for r in dead if r not in alive), "its process ended")
        if not gone:
            gone = {r: "it did not answer: died or hung" for r in range(k) if r not in alive}
        for r in gone:  # its own error, when it could tell
            if store.check([_key(f"failed/{r}")]):
                gone[r] = store.get(_key(f"failed/{r}")).decode()
        who = ", ".join(f"rank {r} ({why})" for r, why in gone.items()) \
            or "no rank (all answered: a network failure?)"
    except RankFailure:  # the launcher's SIGTERM came first
        who = "another rank (the launcher stopped this one before it learnt which: its report names it)"
    except Exception:  # the store went with the rank that held it
        who = "rank 0 (it also held the rendezvous store)" if me != 0 else "the other ranks"
    return RankFailure(f"rank {me} of {k}: lost contact with {who} during {what} ({cause})")


def _stopped(signum, frame):
    raise RankFailure(f"rank {rank()} of {world_size()}: stopped by SIGTERM, which the launcher sends when "
                      "another rank failed (its report names that rank)")
