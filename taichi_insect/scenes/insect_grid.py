"""`InsectGrid`: a uniform grid of the insects' bounding spheres, rebuilt every step.

The insects' own acceleration structure, beside the scene's static `scenes.grid`: the depth
camera traces other insects through it, and the insect-insect contact and neighbour queries
scan only the cells near each insect, so every query's cost depends on the insects near it,
not on how many fly.

Groups: every insect belongs to one group (N,) int64 in [0, G); insects of different groups
never see or touch each other (independent worlds that share one scene, e.g. the swarm task's
K-insect worlds, or one group when every insect shares one world). Each group has its own
cells, so the grid is G stacked copies of one lattice over the scene's bounds:

    cell (g, ix, iy, iz) has linear index g * C + (ix * ny + iy) * nz + iz, C = nx * ny * nz.

Every present insect is listed in each cell its bounding sphere (centre, radius r_n) overlaps,
so two overlapping spheres always share a cell, and a ray meets an insect's sphere only inside
cells that list it. The cell side is at least twice the largest radius, so an insect is listed
in at most 8 cells. Positions outside the bounds clamp to the border cells (such insects are
out of bounds and end their episodes; a ray is traced only inside the bounds).

Built in torch (sort by cell, CSR offsets) on the insects' device: O(N log N) in the sort,
no Python loop over insects. Arrays (the kernels' arguments, `args()`):
- grid_f (6,) float: min corner xyz (m), cell sides xyz (m);
- grid_n (4,) int32: nx, ny, nz, G;
- cell_start (G * C + 1,) int32: CSR offsets into cell_items;
- cell_items (8 N,) int32: insect indices, cell by cell (entries past cell_start[-1] unused);
- groups (N,) int32; radius (N,) float (m).
"""

from __future__ import annotations

import math

import numpy as np
import torch

MAX_CELLS_PER_AXIS = 64
MAX_CELLS = 1 << 22
"""Cap on G * C (cell_start has one more entry)."""

_CORNERS = torch.tensor([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=torch.int64)


CELLS_PER_INSECT = 6
"""Cells per insect of a group over the bounds of the default cell side. Measured on the depth camera
(`bench camera`, 4,096 hoverflies in pillars, with the walk clipped to the swarm's box): 2 cost
1.4x the camera without insects spread over the scene and 1.7x in a dense 2 x 2 x 1 m swarm, 6
about 1.45x in both."""


def default_cell_side_m(extent_m, insects_per_group: int, max_radius_m: float) -> float:
    """A cell side (m) giving about CELLS_PER_INSECT cells per insect of a group over the bounds'
    extent (3,), never below twice the largest bounding radius and within MAX_CELLS_PER_AXIS per axis."""
    extent = np.asarray(extent_m, float)
    side = float(np.cbrt(np.prod(extent) / max(CELLS_PER_INSECT * insects_per_group, 1)))
    side = max(side, float(extent.max()) / MAX_CELLS_PER_AXIS, 2.0 * max_radius_m)
    return side


class InsectGrid:
    """Per-step grid of N insects' bounding spheres in G groups (see the module docstring).

    bounds_min, bounds_max: (3,) world m, the scene's bounds; radius_m: (N,) or scalar bounding
    radius (m); groups: (N,) group of each insect (default: all in group 0); cell_m: cell side
    (m, default `default_cell_side_m`), raised to twice the largest radius if smaller.
    """

    def __init__(self, bounds_min, bounds_max, radius_m, n_insects: int, groups=None,
                 cell_m: float | None = None, device=None, dtype=torch.float32):
        self.n = int(n_insects)
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.dtype = dtype
        lo = np.asarray(bounds_min, float)
        hi = np.asarray(bounds_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise ValueError(f"InsectGrid: bounds must be (3,) with max > min, got {lo} and {hi}")
        radius = torch.as_tensor(radius_m, dtype=torch.float64).expand(self.n).contiguous()
        if self.n and (not bool(torch.isfinite(radius).all()) or float(radius.min()) <= 0):
            raise ValueError("InsectGrid: radius_m must be finite and > 0")
        g = torch.zeros(self.n, dtype=torch.int64) if groups is None else torch.as_tensor(groups).long().cpu()
        if g.shape != (self.n,) or (self.n and int(g.min()) < 0):
            raise ValueError(f"InsectGrid: groups must be ({self.n},) non-negative integers")
        self.n_groups = int(g.max()) + 1 if self.n else 1
        r_max = float(radius.max()) if self.n else 0.0
        per_group = int(torch.bincount(g).max()) if self.n else 1
        side = (default_cell_side_m(hi - lo, per_group, r_max) if cell_m is None
                else max(float(cell_m), 2 * r_max))
        dims = np.maximum(np.floor((hi - lo) / side + 1e-9), 1).astype(np.int64)
        while np.prod(dims) * self.n_groups > MAX_CELLS or dims.max() > MAX_CELLS_PER_AXIS:
            side *= 1.1
            dims = np.maximum(np.floor((hi - lo) / side + 1e-9), 1).astype(np.int64)
        cell = (hi - lo) / dims
        self.cells_per_group = int(np.prod(dims))
        self.max_radius_m = r_max
        t = dict(device=self.device)
        self.lo = torch.as_tensor(lo, dtype=dtype, **t)
        self.cell = torch.as_tensor(cell, dtype=dtype, **t)
        self.dims = torch.as_tensor(dims, dtype=torch.int64, **t)
        self.grid_f = torch.as_tensor(np.concatenate([lo, cell]), dtype=dtype, **t)
        """(6,) min corner xyz, cell sides xyz (m)."""
        self.grid_n = torch.as_tensor([*dims, self.n_groups], dtype=torch.int32, **t)
        """(4,) int32 nx, ny, nz, G."""
        self.groups = g.to(torch.int32).to(self.device).contiguous()
        """(N,) int32 group of each insect."""
        self._groups64 = g.to(self.device)
        self.radius = radius.to(dtype=dtype, device=self.device).contiguous()
        """(N,) bounding radius (m)."""
        total = self.n_groups * self.cells_per_group
        self.cell_start = torch.zeros(total + 1, dtype=torch.int32, **t)
        """(G C + 1,) int32 CSR offsets of the last rebuild."""
        self.cell_items = torch.zeros(max(8 * self.n, 1), dtype=torch.int32, **t)
        """(8 N,) int32 insect indices, cell by cell, of the last rebuild."""
        self._corners = _CORNERS.to(self.device)
        self._owner = torch.arange(self.n, device=self.device).repeat_interleave(8)

    def cells_of(self, position: torch.Tensor, present: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 8) int64 linear cells each insect's sphere overlaps (G C where unused or absent).

        position: (N, 3) world m; present: (N,) bool, the insects listed (default all)."""
        p = position.to(device=self.device, dtype=self.dtype)
        r = self.radius[:, None]
        top = self.dims - 1
        c_lo = torch.minimum(torch.clamp(torch.floor((p - r - self.lo) / self.cell).long(), min=0), top)
        c_hi = torch.minimum(torch.clamp(torch.floor((p + r - self.lo) / self.cell).long(), min=0), top)
        c = c_lo[:, None, :] + self._corners[None]
        valid = (c <= c_hi[:, None, :]).all(dim=-1)
        if present is not None:
            valid &= present.to(self.device).bool()[:, None]
        ny, nz = int(self.dims[1]), int(self.dims[2])
        lin = self._groups64[:, None] * self.cells_per_group + (c[..., 0] * ny + c[..., 1]) * nz + c[..., 2]
        return torch.where(valid, lin, torch.full_like(lin, self.n_groups * self.cells_per_group))

    def rebuild(self, position: torch.Tensor, present: torch.Tensor | None = None):
        """List the present insects (N,) bool (default all) at position (N, 3) world m."""
        if position.shape != (self.n, 3):
            raise ValueError(f"InsectGrid.rebuild: position must be ({self.n}, 3), "
                             f"got {tuple(position.shape)}")
        if self.n == 0:
            return self
        flat = self.cells_of(position, present).reshape(-1)
        total = self.n_groups * self.cells_per_group
        order = torch.argsort(flat, stable=True)
        counts = torch.bincount(flat, minlength=total + 1)[:total]
        self.cell_start[1:] = torch.cumsum(counts, 0).to(torch.int32)
        self.cell_items.copy_(self._owner[order].to(torch.int32))
        return self

    def listed(self, cell: int) -> list:
        """Insect indices listed in linear cell `cell` by the last rebuild (for tests and tools)."""
        a, b = int(self.cell_start[cell]), int(self.cell_start[cell + 1])
        return self.cell_items[a:b].tolist()

    def args(self):
        """The insect arguments of the kernels, in their order: grid_f, grid_n, cell_start,
        cell_items, groups, radius."""
        return self.grid_f, self.grid_n, self.cell_start, self.cell_items, self.groups, self.radius

    def stats(self) -> dict:
        counts = torch.diff(self.cell_start.long())
        return {"dims": self.dims.tolist(), "groups": self.n_groups, "cell_m": self.cell.tolist(),
                "entries": int(counts.sum()), "max_per_cell": int(counts.max()) if counts.numel() else 0,
                "cells": self.n_groups * self.cells_per_group,
                "cell_volume_m3": float(math.prod(self.cell.tolist()))}
