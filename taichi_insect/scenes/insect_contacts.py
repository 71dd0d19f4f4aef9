"""Insect against insect, each step: body contacts and the K nearest neighbours, via `InsectGrid`.

    grid = InsectGrid(bounds_min, bounds_max, radius_m, N, groups=...)   # radius >= max semi-axis
    grid.rebuild(position, present)
    contacts = InsectContacts(semi_axes_m, N).check(pose, grid, present)
    contacts.contact (N,) bool, contacts.partner (N,) int32, contacts.gap_m (N,)
    near = InsectNeighbours(N, k=4, range_m=1.0).query(state, grid, present)
    near.features (N, K, 7), near.ids (N, K) int32, near.distance_m (N, K)

pose: (N, >= 7) world centre of mass (m) and body->world quaternion (w, x, y, z); state: the
simulator's state (N, >= 10) with the world velocity (m/s) in columns 7:10 (kernels/layout.py), or
`query_parts(position, quaternion, velocity, ...)`. present (N,) bool (default all): the insects in
their worlds; the grid must have been rebuilt with the same present insects (or fewer). The body
model, the neighbours' order and their "none" encoding: `taichi_insect.kernels.insect_contact`.
Tensors live on the backend device; the outputs are reused between calls (the same storage).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from taichi_insect import backend
from taichi_insect.kernels.layout import VX


@dataclass
class InsectContactState:
    """Per insect (N,): contact bool (gap < 0: its body capsule overlaps another insect's);
    partner int32, the nearest other insect of its world within the margin (-1: none); gap_m,
    the signed gap to that body (m), exact up to margin_m and clipped to it."""

    contact: torch.Tensor
    partner: torch.Tensor
    gap_m: torch.Tensor


@dataclass
class Neighbours:
    """Per insect, its K nearest other insects of its world within range_m, nearest first:
    features (N, K, 7) float (relative position, body frame, m; relative velocity, body axes,
    m/s; presence flag 1/0; a slot without a neighbour reads (range_m, 0, 0, 0, 0, 0, 0));
    ids (N, K) int32 (-1: none); distance_m (N, K) centre distances (range_m: none)."""

    features: torch.Tensor
    ids: torch.Tensor
    distance_m: torch.Tensor


def _present(buffer: torch.Tensor, present) -> torch.Tensor:
    """The int32 presence array of the kernels, in `buffer` (all 1 when present is None)."""
    if present is None:
        return buffer.fill_(1)
    p = torch.as_tensor(present, device=buffer.device)
    if p.shape != buffer.shape:
        raise ValueError(f"present must be ({buffer.shape[0]},) bool, got {tuple(p.shape)}")
    return buffer.copy_(p.to(torch.int32))


def _check_grid(grid, n: int):
    if grid.n != n:
        raise ValueError(f"the insect grid holds {grid.n} insects, the query {n}")


class InsectContacts:
    """Body contacts between the insects of each world (semi_axes_m (3,) or (N, 3), body frame,
    m; margin_m >= 0: the gap is exact up to it)."""

    def __init__(self, semi_axes_m, n_insects: int, margin_m: float = 0.05):
        cfg = backend.ensure()
        dev, dt = cfg.torch_device, cfg.torch_dtype
        self.n = int(n_insects)
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise ValueError(f"InsectContacts: margin_m must be a finite number >= 0, got {margin_m!r}")
        self.margin = float(margin_m)
        axes = torch.as_tensor(np.asarray(semi_axes_m, float), dtype=dt, device=dev)
        self.semi_axes = (axes.expand(self.n, 3) if axes.ndim == 1 else axes).contiguous()
        if self.semi_axes.shape != (self.n, 3) or not bool((self.semi_axes > 0).all()):
            raise ValueError(f"InsectContacts: semi_axes_m must be (3,) or ({self.n}, 3), all > 0")
        self.bounding_radius_m = self.semi_axes.max(dim=1).values
        """(N,) m: the largest semi-axis, the radius the grid needs (it bounds the capsule)."""
        self._contact = torch.zeros(self.n, dtype=torch.int32, device=dev)
        self._partner = torch.full((self.n,), -1, dtype=torch.int32, device=dev)
        self._gap = torch.zeros(self.n, dtype=dt, device=dev)
        self._present = torch.ones(self.n, dtype=torch.int32, device=dev)

    def check(self, pose: torch.Tensor, grid, present=None) -> InsectContactState:
        """Contacts for pose (N, >= 7) [px, py, pz, qw, qx, qy, qz, ...] (world m) over `grid`."""
        from taichi_insect.kernels.insect_contact import insect_contacts

        _check_grid(grid, self.n)
        if pose.shape[0] != self.n or pose.shape[1] < 7:
            raise ValueError(f"pose must be ({self.n}, >= 7), got {tuple(pose.shape)}")
        if bool((grid.radius < self.bounding_radius_m.to(grid.radius) * (1 - 1e-6)).any()):
            raise ValueError("the insect grid's radius must bound each body (>= its largest semi-axis)")
        insect_contacts(pose.contiguous(), self.semi_axes, *grid.args(), _present(self._present, present),
                        self.margin, self._contact, self._partner, self._gap)
        return InsectContactState(self._contact.bool(), self._partner, self._gap)


class InsectNeighbours:
    """The K nearest other insects of each insect's world within range_m (m), K = k >= 1."""

    def __init__(self, n_insects: int, k: int = 4, range_m: float = 1.0):
        from taichi_insect.kernels.insect_contact import N_FEATURES

        cfg = backend.ensure()
        dev, dt = cfg.torch_device, cfg.torch_dtype
        if not (isinstance(k, (int, np.integer)) and k >= 1):
            raise ValueError(f"InsectNeighbours: k must be an integer >= 1, got {k!r}")
        if not (np.isfinite(range_m) and range_m > 0):
            raise ValueError(f"InsectNeighbours: range_m must be a finite number > 0, got {range_m!r}")
        self.n, self.k, self.range_m = int(n_insects), int(k), float(range_m)
        self.features = torch.zeros(self.n, self.k, N_FEATURES, dtype=dt, device=dev)
        self.ids = torch.full((self.n, self.k), -1, dtype=torch.int32, device=dev)
        self.distance = torch.zeros(self.n, self.k, dtype=dt, device=dev)
        self._present = torch.ones(self.n, dtype=torch.int32, device=dev)

    def query(self, state: torch.Tensor, grid, present=None) -> Neighbours:
        """Neighbours from the simulator's state (N, >= 10): position, quaternion, velocity."""
        from taichi_insect.kernels.insect_contact import insect_neighbours

        _check_grid(grid, self.n)
        if state.shape[0] != self.n or state.shape[1] < VX + 3:
            raise ValueError(f"state must be ({self.n}, >= {VX + 3}), got {tuple(state.shape)}")
        insect_neighbours(state.contiguous(), VX, *grid.args(), _present(self._present, present),
                          self.range_m, grid.max_radius_m, self.features, self.distance, self.ids)
        return Neighbours(self.features, self.ids, self.distance)

    def query_parts(self, position, quaternion, velocity, grid, present=None) -> Neighbours:
        """Neighbours from position (N, 3) m, quaternion (N, 4) (w, x, y, z), velocity (N, 3) m/s."""
        t = dict(dtype=self.features.dtype, device=self.features.device)
        parts = [torch.as_tensor(x, **t).reshape(self.n, -1) for x in (position, quaternion, velocity)]
        return self.query(torch.cat(parts, dim=1), grid, present)
