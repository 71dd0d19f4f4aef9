"""The insects' per-step grid (scenes/insect_grid.py) against brute force."""

import itertools

import numpy as np
import pytest
import torch

from taichi_insect.scenes.insect_grid import InsectGrid


def _random_swarm(n, groups, seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-1, -1, 0], [1, 1, 1], size=(n, 3))
    pos[: n // 4] = rng.normal([0.2, 0.1, 0.5], 0.02, size=(n // 4, 3))  # a dense cluster
    pos[-3:] = [[-1.5, 0, 0.5], [0, 2.0, 0.5], [0, 0, -0.3]]  # outside the bounds
    radius = rng.uniform(0.005, 0.03, size=n)
    g = rng.integers(0, groups, size=n)
    return torch.tensor(pos), torch.tensor(radius), torch.tensor(g)


@pytest.mark.parametrize("groups,cell_m", [(1, None), (3, None), (2, 0.07)])
def test_overlapping_spheres_share_a_cell_and_groups_stay_apart(groups, cell_m):
    pos, radius, g = _random_swarm(300, groups, seed=groups)
    present = torch.ones(300, dtype=torch.bool)
    present[5] = False
    grid = InsectGrid([-1, -1, 0], [1, 1, 1], radius, 300, groups=g, cell_m=cell_m, dtype=torch.float64)
    grid.rebuild(pos, present)
    cells = {}
    for c in range(len(grid.cell_start) - 1):
        for i in grid.listed(c):
            cells.setdefault(i, set()).add(c)
    assert 5 not in cells, "an absent insect was listed"
    assert set(cells) == set(range(300)) - {5}
    for i, cs in cells.items():
        assert 1 <= len(cs) <= 8
        assert all(c // grid.cells_per_group == int(g[i]) for c in cs), "listed in another group's cells"
    # brute force: every pair of overlapping spheres of one group shares a cell
    d = torch.cdist(pos, pos)
    pairs = 0
    for i, j in itertools.combinations(range(300), 2):
        if i == 5 or j == 5 or g[i] != g[j] or d[i, j] > radius[i] + radius[j]:
            continue
        pairs += 1
        assert cells[i] & cells[j], f"overlapping insects {i}, {j} share no cell"
    assert pairs > 10


def test_every_cell_the_sphere_meets_lists_it():
    pos, radius, _ = _random_swarm(64, 1, seed=7)
    grid = InsectGrid([-1, -1, 0], [1, 1, 1], radius, 64, dtype=torch.float64).rebuild(pos)
    lo, cell, dims = grid.lo.numpy(), grid.cell.numpy(), grid.dims.numpy()
    inside = np.all((pos.numpy() > [-1, -1, 0]) & (pos.numpy() < [1, 1, 1]), axis=1)
    met_total = 0
    for i in np.flatnonzero(inside):
        p, r = pos[i].numpy(), float(radius[i])
        got = {c for c in range(grid.cells_per_group) if i in grid.listed(c)}
        for c in itertools.product(*(range(int(n)) for n in dims)):
            box_lo = lo + np.array(c) * cell
            gap = np.linalg.norm(np.maximum(np.maximum(box_lo - p, p - box_lo - cell), 0.0))
            lin = (c[0] * dims[1] + c[1]) * dims[2] + c[2]
            if gap <= r:  # the sphere meets this cell's box
                met_total += 1
                assert lin in got, f"insect {i} meets cell {c} but is not listed there"
    assert met_total >= int(inside.sum())


def test_cell_side_at_least_twice_the_radius_and_bad_input():
    grid = InsectGrid([0, 0, 0], [1, 1, 1], 0.2, 10, cell_m=0.05)
    assert float(grid.cell.min()) >= 0.4 - 1e-6
    with pytest.raises(ValueError, match="bounds"):
        InsectGrid([0, 0, 0], [1, 0, 1], 0.01, 4)
    with pytest.raises(ValueError, match="radius"):
        InsectGrid([0, 0, 0], [1, 1, 1], float("nan"), 4)
    with pytest.raises(ValueError, match="position must be"):
        InsectGrid([0, 0, 0], [1, 1, 1], 0.01, 4).rebuild(torch.zeros(3, 3))
