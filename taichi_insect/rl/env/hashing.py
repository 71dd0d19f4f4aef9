"""Counter-based random numbers: reproducible per (seed, sub-environment, episode, draw).

A draw depends only on its key, never on how many other environments exist or in which
order they reset, so sub-environment i seeded with seed + i gives the same episode
whatever N is. SplitMix64 finaliser (Steele, Lea & Flood 2014) on int64 torch tensors
(wrapping arithmetic).
"""

from __future__ import annotations

import numpy as np
import torch

_M1 = -4658895280553007687  # 0xBF58476D1CE4E5B9 as int64
_M2 = -7723592293110705685  # 0x94D049BB133111EB as int64
_GOLDEN = -7046029254386353131  # 0x9E3779B97F4A7C15 as int64


def _srl(x: torch.Tensor, k: int) -> torch.Tensor:
    """Logical right shift of int64 tensors."""
    return (x >> k) & ((1 << (64 - k)) - 1)


def mix64(x: torch.Tensor) -> torch.Tensor:
    x = x + _GOLDEN
    x = (x ^ _srl(x, 30)) * _M1
    x = (x ^ _srl(x, 27)) * _M2
    return x ^ _srl(x, 31)


def uniform(seed: torch.Tensor, episode: torch.Tensor, draws: int, stream: int = 0) -> torch.Tensor:
    """(N, draws) float64 uniforms in [0, 1) keyed by (seed[i], episode[i], stream, draw)."""
    seed = seed.to(torch.int64).reshape(-1, 1)
    episode = episode.to(torch.int64).reshape(-1, 1)
    k = torch.arange(draws, dtype=torch.int64, device=seed.device).reshape(1, -1)
    key = mix64(mix64(mix64(seed) ^ episode) ^ (k + (stream << 20)))
    return _srl(key, 11).to(torch.float64) / float(1 << 53)


def check_seed(seed, num_envs: int = 1) -> int:
    """A seed as an int in [0, 2^63 - num_envs) (sub-environment i gets seed + i), else a
    ValueError naming what is allowed (bools, floats, strings and NaN are refused)."""
    ok = isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_))
    if not ok or not 0 <= int(seed) < 2**63 - num_envs:
        raise ValueError(f"seed must be an integer in [0, 2^63 - num_envs) = [0, {2**63 - num_envs}); "
                         f"got {seed!r}")
    return int(seed)
