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
