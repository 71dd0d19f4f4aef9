"""Uniform grid over obstacle bounding boxes: the camera's acceleration structure.

Built once per scene in NumPy. The scene bounds are cut into cubic cells of side
`cell_m` (chosen so that there are about `cells_per_obstacle` cells per obstacle,
capped at `max_cells`); every cell lists, in CSR form, the obstacles whose bounding
box (grown by `margin_m`) overlaps it. A ray then evaluates only the obstacles of the
cell it is in and steps at most to that cell's exit (`taichi_insect.kernels.raymarch`),
so its cost depends on the obstacles near it, not on how many the scene holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class UniformGrid:
    """CSR uniform grid. Cell (ix, iy, iz) has linear index (ix * ny + iy) * nz + iz.

    lo: (3,) world min corner (m); cell: (3,) cell sides (m); dims: (3,) int32 cell counts;
    cell_start: (C + 1,) int32 offsets into cell_items; cell_items: (max(K, 1),) int32
    obstacle indices (K real entries; a padding entry when the grid is empty).
    """

    lo: np.ndarray
    cell: np.ndarray
    dims: np.ndarray
    cell_start: np.ndarray
    cell_items: np.ndarray

    @property
    def meta(self) -> np.ndarray:
        """(6,) float: lo xyz, cell sides xyz (m), the kernels' `grid_f` argument."""
        return np.concatenate([self.lo, self.cell])

    def stats(self) -> dict:
        counts = np.diff(self.cell_start)
        return {"dims": self.dims.tolist(), "cell_m": self.cell.tolist(), "entries": int(counts.sum()),
                "max_per_cell": int(counts.max(initial=0)),
                "mean_per_occupied_cell": float(counts[counts > 0].mean()) if np.any(counts) else 0.0}


def build_grid(boxes: np.ndarray, lo, hi, cells_per_obstacle: float = 4.0, max_cells: int = 1 << 20,
               margin_m: float = 1e-3) -> UniformGrid:
    """Grid over the box [lo, hi] (world m) binning obstacle boxes (M, 2, 3) (world m)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    extent = hi - lo
    m = len(boxes)
    target = int(np.clip(cells_per_obstacle * m, 1, max_cells))
    side = float(np.cbrt(np.prod(extent) / target))
    dims = np.maximum(np.ceil(extent / side - 1e-9), 1).astype(np.int64)
    while np.prod(dims) > max_cells:
        side *= 1.1
        dims = np.maximum(np.ceil(extent / side - 1e-9), 1).astype(np.int64)
    cell = extent / dims
    if m == 0:
        return UniformGrid(lo, cell, dims.astype(np.int32), np.zeros(int(np.prod(dims)) + 1, np.int32),
                           np.zeros(1, np.int32))
    first = np.clip(np.floor((boxes[:, 0] - margin_m - lo) / cell), 0, dims - 1).astype(np.int64)
    last = np.clip(np.floor((boxes[:, 1] + margin_m - lo) / cell), 0, dims - 1).astype(np.int64)
    cells, owners = [], []
    for i in range(m):
        ix, iy, iz = (np.arange(first[i, k], last[i, k] + 1) for k in range(3))
        lin = ((ix[:, None, None] * dims[1] + iy[None, :, None]) * dims[2] + iz[None, None, :]).ravel()
        cells.append(lin)
        owners.append(np.full(lin.size, i))
    cells = np.concatenate(cells)
    owners = np.concatenate(owners)
    order = np.argsort(cells, kind="stable")
    counts = np.bincount(cells, minlength=int(np.prod(dims)))
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return UniformGrid(lo, cell, dims.astype(np.int32), start, owners[order].astype(np.int32))
