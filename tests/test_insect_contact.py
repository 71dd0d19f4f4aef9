"""Insect-insect contacts and neighbours (kernels/insect_contact.py through scenes/insect_contacts.py)
against a float64 NumPy brute force of the same capsule model, and closed forms."""

import numpy as np
import pytest
import torch

from taichi_insect.scenes.insect_contacts import InsectContacts, InsectNeighbours
from taichi_insect.scenes.insect_grid import InsectGrid

LO, HI = [-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]


def rotations(q):
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def capsules(pos, quat, axes):
    """(segment start (N, 3), segment vector (N, 3), radius (N,)) of the bounding capsules."""
    r = np.maximum(axes[:, 1], axes[:, 2])
    half = np.maximum(axes[:, 0] - r, 0.0)
    axis = rotations(quat)[:, :, 0]
    return pos - half[:, None] * axis, 2 * half[:, None] * axis, r


def point_segment(q, p, u):
    uu = np.einsum("...i,...i", u, u)
    t = np.where(uu > 0, np.einsum("...i,...i", q - p, u) / np.where(uu > 0, uu, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(q - p - t[..., None] * u, axis=-1)


def segment_distance_ref(p1, u, p2, v, iterations=200):
    """Closest distance between segments by ternary search over s of the point-to-segment
    distance (convex in s), float64: independent of the kernel's closed form."""
    lo, hi = np.zeros(len(p1)), np.ones(len(p1))
    for _ in range(iterations):
        a, b = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        fa = point_segment(p1 + a[:, None] * u, p2, v)
        fb = point_segment(p1 + b[:, None] * u, p2, v)
        lo, hi = np.where(fa > fb, a, lo), np.where(fa > fb, hi, b)
    s = (lo + hi) / 2
    ends = [point_segment(p1 + k * u, p2, v) for k in (0.0, 1.0)]
    return np.minimum(point_segment(p1 + s[:, None] * u, p2, v), np.minimum(*ends))


def contacts_ref(pos, quat, axes, groups, present, margin):
    n = len(pos)
    p, u, r = capsules(pos, quat, axes)
    i, j = np.nonzero(np.ones((n, n), bool) & ~np.eye(n, dtype=bool))
    keep = (groups[i] == groups[j]) & present[i] & present[j]
    i, j = i[keep], j[keep]
    gap_ij = segment_distance_ref(p[i], u[i], p[j], u[j]) - r[i] - r[j]
    gap, partner = np.full(n, margin), np.full(n, -1)
    for a, b, g in zip(i, j, gap_ij):  # j ascends for each i: a strict < keeps the smaller index
        if g < gap[a]:
            gap[a], partner[a] = g, b
    return gap < 0, partner, gap


def swarm(n, groups, seed, spread=0.6, cluster=0.03):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-spread, -spread, 0.5 - spread / 2], [spread, spread, 0.5 + spread / 2], (n, 3))
    pos[: n // 3] = rng.normal([0.1, -0.2, 0.4], cluster, (n // 3, 3))  # a dense cluster
    pos[-2:] = [[-1.3, 0.0, 0.5], [0.2, 0.0, -0.2]]  # outside the bounds
    quat = rng.normal(size=(n, 4))
    axes = np.column_stack([rng.uniform(0.004, 0.02, n), rng.uniform(0.001, 0.004, n),
                            rng.uniform(0.001, 0.004, n)])
    axes[::17, 0] = axes[::17, 1] * 0.8  # a <= r: a sphere (zero-length segment)
    g = rng.integers(0, groups, n)
    present = rng.uniform(size=n) > 0.1
    vel = rng.normal(0, 1, (n, 3))
    return pos, quat, axes, g, present, vel


def grid_for(pos, radius, g, present, cell_m=None):
    grid = InsectGrid(LO, HI, radius, len(pos), groups=torch.as_tensor(g), cell_m=cell_m, dtype=torch.float64)
    return grid.rebuild(torch.as_tensor(pos), torch.as_tensor(present))


def pose_of(pos, quat):
    return torch.as_tensor(np.column_stack([pos, quat]))


@pytest.mark.parametrize("groups,cell_m,margin", [(1, None, 0.02), (3, None, 0.05), (2, 0.05, 0.0)])
def test_contacts_equal_brute_force(ti64, groups, cell_m, margin):
    pos, quat, axes, g, present, _ = swarm(360, groups, seed=groups)
    grid = grid_for(pos, axes.max(1), g, present, cell_m)
    col = InsectContacts(axes, len(pos), margin_m=margin)
    got = col.check(pose_of(pos, quat), grid, torch.as_tensor(present))
    contact, partner, gap = contacts_ref(pos, quat, axes, g, present, margin)
    np.testing.assert_allclose(got.gap_m.numpy(), gap, atol=1e-10)
    np.testing.assert_array_equal(got.partner.numpy(), partner)
    np.testing.assert_array_equal(got.contact.numpy(), contact)
    assert 10 < contact.sum() < present.sum() - 10, "the swarm should hold some contacts, not only"
    assert not got.contact.numpy()[~present].any() and (got.partner.numpy()[~present] == -1).all()


def _pair_poses(centres, quats):
    return np.asarray(centres, float), np.asarray(quats, float)


YAW90 = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # body x along world y
LEVEL = [1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("gap", [1e-6, -1e-6, 0.003, -0.002])
def test_crossed_capsules_closed_form(ti64, gap):
    """Capsule 1 along x at the origin, capsule 2 along y above it at height r1 + r2 + gap: their
    segments' closest distance is the height (the segments cross in plan view)."""
    axes = np.array([[0.01, 0.002, 0.0015], [0.008, 0.001, 0.003]])
    z = 0.002 + 0.003 + gap
    pos, quat = _pair_poses([[0.0, 0.0, 0.5], [0.004, -0.003, 0.5 + z]], [LEVEL, YAW90])
    grid = grid_for(pos, axes.max(1), np.zeros(2, int), np.ones(2, bool))
    got = InsectContacts(axes, 2, margin_m=0.01).check(pose_of(pos, quat), grid)
    np.testing.assert_allclose(got.gap_m.numpy(), [gap, gap], atol=1e-12)
    assert got.contact.tolist() == [gap < 0, gap < 0]
    assert got.partner.tolist() == [1, 0]


@pytest.mark.parametrize("offset,gap", [(0.004, 1e-6), (0.004, -1e-6), (0.0, 0.001), (0.03, None)])
def test_parallel_capsules(ti64, offset, gap):
    """Two level capsules side by side along x (parallel segments), lateral distance D, axial
    offset o: the distance is D while the segments overlap (|o| <= 2 h), else
    sqrt(D^2 + (|o| - 2 h)^2); collinear end to end below."""
    axes = np.array([[0.01, 0.002, 0.002]] * 2)   # r = 0.002, h = 0.008
    d_lat = 0.004 + (gap if gap is not None else 0.0005)
    pos, quat = _pair_poses([[0.0, 0.0, 0.5], [offset, d_lat, 0.5]], [LEVEL, LEVEL])
    expect = d_lat - 0.004 if abs(offset) <= 0.016 else np.hypot(d_lat, abs(offset) - 0.016) - 0.004
    grid = grid_for(pos, axes.max(1), np.zeros(2, int), np.ones(2, bool))
    got = InsectContacts(axes, 2, margin_m=0.05).check(pose_of(pos, quat), grid)
    np.testing.assert_allclose(got.gap_m.numpy(), [expect, expect], atol=1e-12)
    assert got.contact.tolist() == [expect < 0] * 2
    # collinear, end to end: gap = centre distance - 2 (h + r)
    pos2, _ = _pair_poses([[0.0, 0.0, 0.5], [0.02 + 1e-6, 0.0, 0.5]], [LEVEL, LEVEL])
    grid.rebuild(torch.as_tensor(pos2))
    got = InsectContacts(axes, 2, margin_m=0.05).check(pose_of(pos2, quat), grid)
    np.testing.assert_allclose(got.gap_m.numpy(), [1e-6, 1e-6], atol=1e-12)
    assert not got.contact.any()


def test_groups_apart_absent_ignored_and_margin_clips(ti64):
    axes = np.array([[0.01, 0.002, 0.002]] * 4)
    pos, quat = _pair_poses([[0, 0, 0.5], [0, 0.001, 0.5], [0.5, 0, 0.5], [0.5, 0.001, 0.5]], [LEVEL] * 4)
    present = np.array([True, True, True, False])
    g = np.array([0, 1, 0, 0])   # 0 and 1 overlap but live in different worlds; 3 is absent
    grid = grid_for(pos, axes.max(1), g, present)
    got = InsectContacts(axes, 4, margin_m=0.01).check(pose_of(pos, quat), grid, torch.as_tensor(present))
    assert got.contact.tolist() == [False] * 4
    assert got.partner.tolist() == [-1] * 4
    np.testing.assert_allclose(got.gap_m.numpy(), 0.01)
    with pytest.raises(ValueError, match="radius must bound"):
        InsectContacts(axes * 2, 4).check(pose_of(pos, quat), grid)
    with pytest.raises(ValueError, match="margin_m"):
        InsectContacts(axes, 4, margin_m=-1.0)


def neighbours_ref(pos, quat, vel, g, present, k, range_m):
    n = len(pos)
    rot = rotations(quat)
    feats = np.zeros((n, k, 7))
    feats[:, :, 0] = range_m
    ids, dist = np.full((n, k), -1), np.full((n, k), range_m)
    d = np.linalg.norm(pos[None] - pos[:, None], axis=-1)
    for i in np.flatnonzero(present):
        cand = [j for j in range(n) if j != i and present[j] and g[j] == g[i] and d[i, j] < range_m]
        cand = sorted(cand, key=lambda j: (d[i, j], j))[:k]
        for s, j in enumerate(cand):
            ids[i, s], dist[i, s] = j, d[i, j]
            feats[i, s, :3] = rot[i].T @ (pos[j] - pos[i])
            feats[i, s, 3:6] = rot[i].T @ (vel[j] - vel[i])
            feats[i, s, 6] = 1.0
    return feats, ids, dist


@pytest.mark.parametrize("groups,cell_m,k,range_m", [(1, None, 4, 0.3), (3, 0.05, 6, 0.5),
                                                     (2, 0.6, 3, 0.1), (1, 0.05, 2, 2.0)])
def test_neighbours_equal_brute_force(ti64, groups, cell_m, k, range_m):
    pos, quat, axes, g, present, vel = swarm(300, groups, seed=10 + groups, spread=0.8, cluster=0.05)
    grid = grid_for(pos, axes.max(1), g, present, cell_m)
    assert float(grid.cell.min()) < range_m or cell_m == 0.6
    got = InsectNeighbours(len(pos), k=k, range_m=range_m).query_parts(pos, quat, vel, grid,
                                                                       torch.as_tensor(present))
    feats, ids, dist = neighbours_ref(pos, quat, vel, g, present, k, range_m)
    np.testing.assert_array_equal(got.ids.numpy(), ids)
    np.testing.assert_allclose(got.distance_m.numpy(), dist, atol=1e-12)
    np.testing.assert_allclose(got.features.numpy(), feats, atol=1e-12)
    full = (ids >= 0).all(1).sum()
    assert full > 0 and (full < present.sum()) == (range_m < 1.0), "K in range for some (all within 2 m)"


def test_neighbour_in_the_body_frame(ti64):
    """Insect 0 yawed 90 deg: a neighbour 0.1 m along world +y is 0.1 m ahead (body +x); one
    moving at world +x relative to it moves toward body -y."""
    pos = np.array([[0.0, 0.0, 0.5], [0.0, 0.1, 0.5], [0.9, 0.9, 0.9]])
    quat = np.array([YAW90, LEVEL, LEVEL])
    vel = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    grid = grid_for(pos, np.full(3, 0.01), np.zeros(3, int), np.ones(3, bool))
    got = InsectNeighbours(3, k=2, range_m=0.5).query_parts(pos, quat, vel, grid)
    np.testing.assert_allclose(got.features[0, 0].numpy(), [0.1, 0, 0, 0, -0.5, 0, 1], atol=1e-12)
    np.testing.assert_allclose(got.features[0, 1].numpy(), [0.5, 0, 0, 0, 0, 0, 0])   # none: R ahead
    assert got.ids[0].tolist() == [1, -1] and got.ids[2].tolist() == [-1, -1]
    with pytest.raises(ValueError, match="k must be"):
        InsectNeighbours(3, k=0)
    with pytest.raises(ValueError, match="range_m"):
        InsectNeighbours(3, range_m=0.0)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_nearest_just_across_a_cell_face_is_found(ti64, axis, sign):
    """Insect 0 sits 1 cm inside its cell's face; insect 1 lies 1.5 cm away across the face, insect
    2 2 cm away inside the cell: the scan must go on past the first shell to find insect 1."""
    start = np.array([0.0, 0.0, 0.5])[axis]
    pos = np.tile([0.05, 0.05, 0.55], (3, 1))
    pos[:, axis] = start + sign * np.array([0.09, 0.105, 0.07])
    grid = grid_for(pos, np.full(3, 0.001), np.zeros(3, int), np.ones(3, bool), cell_m=0.1)
    near = InsectNeighbours(3, k=1, range_m=0.5)
    got = near.query_parts(pos, np.tile(LEVEL, (3, 1)), np.zeros((3, 3)), grid)
    assert got.ids[0].tolist() == [1]
    np.testing.assert_allclose(got.distance_m[0].numpy(), [0.015], atol=1e-12)
