"""Obstacle kinds on the NumPy side: schema per kind, packing into the obstacle table, bounds.

A scene file lists obstacles as `[[obstacle]]` tables with a `kind` and the fields of
that kind below (SI units, world frame, angles in degrees where the key says `_deg`).
`pack(obstacle)` turns one validated obstacle into its row of the obstacle table
(layout in `taichi_insect.kernels.sdf_layout`); `bounding_boxes(kinds, params)` gives
the world-frame axis-aligned box (M, 2, 3) of every row (min corner, max corner, m),
which the uniform grid bins and the loader checks against the scene bounds.
"""

from __future__ import annotations

import math

import numpy as np

from taichi_insect.kernels import sdf_layout as L
from taichi_insect.validation import Field

_POS = dict(lo=-1.0e4, hi=1.0e4, unit="m")
_SIZE = dict(lo=1.0e-6, hi=1.0e3, unit="m")
_YAW = Field("number", lo=-360.0, hi=360.0, unit="deg", required=False, default=0.0)

SCHEMAS = {
    "sphere": {"center_m": Field("vec3", **_POS), "radius_m": Field("number", **_SIZE)},
    "box": {"center_m": Field("vec3", **_POS), "half_size_m": Field("vec3", **_SIZE), "yaw_deg": _YAW},
    "cylinder": {"base_m": Field("vec3", **_POS), "radius_m": Field("number", **_SIZE),
                 "height_m": Field("number", **_SIZE)},
    "oriented_cylinder": {"start_m": Field("vec3", **_POS), "end_m": Field("vec3", **_POS),
                          "radius_m": Field("number", **_SIZE)},
    "capsule": {"start_m": Field("vec3", **_POS), "end_m": Field("vec3", **_POS),
                "radius_m": Field("number", **_SIZE)},
    "tree": {"base_m": Field("vec3", **_POS), "trunk_height_m": Field("number", **_SIZE),
             "trunk_radius_m": Field("number", **_SIZE), "canopy_radius_m": Field("number", **_SIZE),
             "branches": Field("int", lo=0, hi=L.MAX_BRANCHES, required=False, default=3),
             "branch_length_m": Field("number", **_SIZE, required=False, default=0.5),
             "branch_radius_m": Field("number", **_SIZE, required=False, default=0.05),
             "yaw_deg": _YAW},
    "flower": {"base_m": Field("vec3", **_POS), "stem_height_m": Field("number", **_SIZE),
               "stem_radius_m": Field("number", **_SIZE), "head_radius_m": Field("number", **_SIZE),
               "petals": Field("int", lo=0, hi=L.MAX_PETALS, required=False, default=5),
               "petal_length_m": Field("number", **_SIZE, required=False, default=0.05),
               "petal_radius_m": Field("number", **_SIZE, required=False, default=0.01),
               "yaw_deg": _YAW},
}
for _schema in SCHEMAS.values():
    _schema["kind"] = Field("str", choices=L.KIND_NAMES)

KIND_CODES = {name: code for code, name in enumerate(L.KIND_NAMES)}


def pack(ob: dict) -> tuple[int, np.ndarray]:
    """(kind code, params row (N_PARAMS,)) of one validated obstacle table."""
    row = np.zeros(L.N_PARAMS)
    kind = ob["kind"]
    deg = math.pi / 180.0
    if kind == "sphere":
        row[:4] = [*ob["center_m"], ob["radius_m"]]
    elif kind == "box":
        row[:7] = [*ob["center_m"], *ob["half_size_m"], ob["yaw_deg"] * deg]
    elif kind == "cylinder":
        row[:5] = [*ob["base_m"], ob["radius_m"], ob["height_m"]]
    elif kind in ("oriented_cylinder", "capsule"):
        row[:7] = [*ob["start_m"], *ob["end_m"], ob["radius_m"]]
    elif kind == "tree":
        row[:10] = [*ob["base_m"], ob["trunk_height_m"], ob["trunk_radius_m"], ob["canopy_radius_m"],
                    ob["branches"], ob["branch_length_m"], ob["branch_radius_m"], ob["yaw_deg"] * deg]
    elif kind == "flower":
        row[:10] = [*ob["base_m"], ob["stem_height_m"], ob["stem_radius_m"], ob["head_radius_m"],
                    ob["petals"], ob["petal_length_m"], ob["petal_radius_m"], ob["yaw_deg"] * deg]
    else:  # pragma: no cover - the schema refuses other kinds
        raise ValueError(kind)
    return KIND_CODES[kind], row


def _segment_box(a, b, r):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.minimum(a, b) - r, np.maximum(a, b) + r


def _spokes(root, count, length, radius, yaw, elevation):
    """Boxes of `count` capsules leaving `root` (3,) evenly in azimuth from yaw."""
    lo, hi = [], []
    for k in range(int(count)):
        th = yaw + 2.0 * math.pi * k / count
        tip = root + length * np.array([math.cos(th) * math.cos(elevation),
                                        math.sin(th) * math.cos(elevation), math.sin(elevation)])
        a, b = _segment_box(root, tip, radius)
        lo.append(a)
        hi.append(b)
    return lo, hi


def bounding_box(kind: int, p: np.ndarray) -> np.ndarray:
    """(2, 3) world box (min, max corners, m) containing obstacle (kind, params row p)."""
    c = p[:3]
    if kind == L.SPHERE:
        lo, hi = c - p[3], c + p[3]
    elif kind == L.BOX:
        cy, sy = abs(math.cos(p[6])), abs(math.sin(p[6]))
        h = np.array([cy * p[3] + sy * p[4], sy * p[3] + cy * p[4], p[5]])
        lo, hi = c - h, c + h
    elif kind == L.CYLINDER:
        lo = c - np.array([p[3], p[3], 0.0])
        hi = c + np.array([p[3], p[3], p[4]])
    elif kind in (L.OCYLINDER, L.CAPSULE):
        lo, hi = _segment_box(p[:3], p[3:6], p[6])
    elif kind in (L.TREE, L.FLOWER):
        height, stem_r, top_r, count, length, radius, yaw = p[3:10]
        top = c + np.array([0.0, 0.0, height])
        los = [c - np.array([stem_r, stem_r, 0.0]), top - top_r]
        his = [c + np.array([stem_r, stem_r, height]), top + top_r]
        if kind == L.TREE:
            root = c + np.array([0.0, 0.0, L.BRANCH_HEIGHT * height])
            a, b = _spokes(root, count, length, radius, yaw, L.BRANCH_ELEVATION)
        else:
            a, b = _spokes(top, count, length, radius, yaw, L.PETAL_ELEVATION)
        lo, hi = np.min(los + a, axis=0), np.max(his + b, axis=0)
    else:  # pragma: no cover
        raise ValueError(kind)
    return np.stack([lo, hi])


def bounding_boxes(kinds: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(M, 2, 3) world boxes of the obstacle table (m)."""
    if len(kinds) == 0:
        return np.zeros((0, 2, 3))
    return np.stack([bounding_box(int(k), p) for k, p in zip(kinds, params)])


def _point_box_distance(p, lo, hi) -> float:
    """Distance (m) from point p to the axis-aligned box [lo, hi] (0 inside); any dimension."""
    return float(np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0)))


def _segment_box_distance(a, b, lo, hi) -> float:
    """Distance (m) from the segment a-b to the axis-aligned box [lo, hi]. The distance to a
    convex set is convex along the segment, so a golden-section search finds its minimum."""
    def dist(t):
        return _point_box_distance(a + t * (b - a), lo, hi)

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    t0, t1 = 0.0, 1.0
    u, v = t1 - ratio * (t1 - t0), t0 + ratio * (t1 - t0)
    du, dv = dist(u), dist(v)
    for _ in range(60):  # shrinks the bracket by 0.618^60, about 3e-13 of the segment
        if du == 0.0:
            return 0.0
        if du <= dv:
            t1, v, dv = v, u, du
            u = t1 - ratio * (t1 - t0)
            du = dist(u)
        else:
            t0, u, du = u, v, dv
            v = t0 + ratio * (t1 - t0)
            dv = dist(v)
    return min(du, dv, dist(0.0), dist(1.0))


def _yawed_rect_overlaps(c, h, yaw, lo, hi) -> bool:
    """Whether the rectangle centred at c (2,) with half sizes h (2,) turned by yaw (rad) and
    the axis-aligned rectangle [lo, hi] (2,) share area (separating-axis test)."""
    m, e = 0.5 * (lo + hi), 0.5 * (hi - lo)
    cy, sy = math.cos(yaw), math.sin(yaw)
    d = m - c
    world = np.array([abs(cy) * h[0] + abs(sy) * h[1], abs(sy) * h[0] + abs(cy) * h[1]])
    if np.any(np.abs(d) >= world + e):
        return False
    for axis, half in ((np.array([cy, sy]), h[0]), (np.array([-sy, cy]), h[1])):
        if abs(d @ axis) >= half + abs(axis[0]) * e[0] + abs(axis[1]) * e[1]:
            return False
    return True


def _spoke_tips(root, count, length, yaw, elevation):
    """Tips (3,) of `count` spokes of `length` leaving `root` evenly in azimuth from yaw."""
    count = int(count)
    return [root + length * np.array([math.cos(yaw + 2.0 * math.pi * k / count) * math.cos(elevation),
                                      math.sin(yaw + 2.0 * math.pi * k / count) * math.cos(elevation),
                                      math.sin(elevation)]) for k in range(count)]


def _primitives(kind: int, p: np.ndarray) -> list[tuple]:
    """The convex parts of obstacle (kind, params row p): ("sphere", c, r), ("box", c, h, yaw),
    ("vcylinder", base, r, height), ("capsule", a, b, r). An oriented cylinder is given as its
    capsule, which holds it (larger by up to its radius past the flat ends)."""
    c = p[:3]
    if kind == L.SPHERE:
        return [("sphere", c, p[3])]
    if kind == L.BOX:
        return [("box", c, p[3:6], p[6])]
    if kind == L.CYLINDER:
        return [("vcylinder", c, p[3], p[4])]
    if kind in (L.OCYLINDER, L.CAPSULE):
        return [("capsule", p[:3], p[3:6], p[6])]
    height, stem_r, top_r, count, length, radius, yaw = p[3:10]
    top = c + np.array([0.0, 0.0, height])
    parts = [("vcylinder", c, stem_r, height), ("sphere", top, top_r)]
    if kind == L.TREE:
        root = c + np.array([0.0, 0.0, L.BRANCH_HEIGHT * height])
        tips = _spoke_tips(root, min(count, L.MAX_BRANCHES), length, yaw, L.BRANCH_ELEVATION)
    else:
        root = top
        tips = _spoke_tips(root, min(count, L.MAX_PETALS), length, yaw, L.PETAL_ELEVATION)
    return parts + [("capsule", root, tip, radius) for tip in tips]


def overlaps_box(kind: int, p: np.ndarray, lo, hi) -> bool:
    """Whether obstacle (kind, params row p) and the axis-aligned box [lo, hi] (3,) (world m)
    share volume: exact for every part but an oriented cylinder's flat ends (tested as its
    capsule). Used to keep the spawn boxes clear of obstacles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    for part, *args in _primitives(int(kind), np.asarray(p, float)):
        if part == "sphere":
            c, r = args
            hit = _point_box_distance(c, lo, hi) < r
        elif part == "capsule":
            a, b, r = args
            near = np.all(np.minimum(a, b) - r < hi) and np.all(np.maximum(a, b) + r > lo)
            hit = bool(near) and _segment_box_distance(a, b, lo, hi) < r
        elif part == "vcylinder":
            base, r, height = args
            hit = base[2] < hi[2] and base[2] + height > lo[2] \
                and _point_box_distance(base[:2], lo[:2], hi[:2]) < r
        else:
            c, h, yaw = args
            hit = c[2] - h[2] < hi[2] and c[2] + h[2] > lo[2] and _yawed_rect_overlaps(c[:2], h[:2], yaw,
                                                                                        lo[:2], hi[:2])
        if hit:
            return True
    return False
