"""Cell arithmetic of the insects' grid (`taichi_insect.scenes.insect_grid`) for the kernels.

grid_f (6,): min corner xyz and cell sides xyz (m); grid_n (4,) int32: nx, ny, nz, G. Cell
(g, ix, iy, iz) has linear index g * C + (ix * ny + iy) * nz + iz with C = nx * ny * nz; the
CSR arrays cell_start (G C + 1,) and cell_items list the insects of each cell.
"""

import taichi as ti

from taichi_insect.kernels.raymarch import grid_cell

insect_cell = grid_cell
"""Integer cell coordinates (clamped to the lattice) of the world point p (m): the scene grid's
`grid_cell`, which reads the first three entries of grid_n."""


@ti.func
def insect_cell_index(g, c, grid_n: ti.template()):
    """Linear index of cell c (ivec3) of group g."""
    return g * (grid_n[0] * grid_n[1] * grid_n[2]) + (c[0] * grid_n[1] + c[1]) * grid_n[2] + c[2]
