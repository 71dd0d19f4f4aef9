"""`WindProbe`: one insect's wind field sampled at many points (for pictures and checks).

A field holds per-insect parameters (each insect's episode draws its own gusts, modes or
street); to see what one insect flies through, the probe builds the same field for P points and
gives every point that insect's parameters (from `state_dict`), so `velocity(points, t)` is the
insect's field at any points and time.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from taichi_insect.wind.build import build_wind


class WindProbe:
    """The field of `config` with the parameters of insect `insect` of a field built from the same
    config, given by its `state_dict()` (`state`), sampled anywhere."""

    def __init__(self, config: Mapping, state: dict, insect: int = 0):
        self.config = dict(config)
        self.one = {k: v[insect:insect + 1].clone() for k, v in state.items()}
        self._fields = {}

    def _field(self, count: int):
        if count not in self._fields:
            f = build_wind(self.config, count)
            f.load_state_dict({k: v.expand((count,) + v.shape[1:]).clone() for k, v in self.one.items()})
            self._fields[count] = f
        return self._fields[count]

    def velocity(self, points, time_s: float) -> np.ndarray:
        """(P, 3) world m/s: the air velocity at points (P, 3) world m at time_s (s)."""
        p = torch.as_tensor(np.asarray(points, float), dtype=torch.float64).reshape(-1, 3)
        t = torch.full((len(p),), float(time_s), dtype=torch.float64)
        return self._field(len(p)).sample(p, t).velocity.numpy()
