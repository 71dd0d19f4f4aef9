"""Seeded procedural obstacle generators: scattered pillars, trees and flowers.

A scene file asks for generated obstacles with `[[generate]]` tables; each names a
`kind` (pillars, trees, flowers), a `seed`, a `count`, a horizontal `region` and size
ranges. The same table always gives the same obstacles (numpy's PCG64 seeded from
`seed`). Obstacles stand on the ground, keep `min_spacing_m` between footprint centres
(rejection sampling) and, with `keep_clear`, stay off the spawn and goal regions.
Returned obstacles are plain dicts in the scene-file form, validated like hand-written
ones.
"""

from __future__ import annotations

import numpy as np

from taichi_insect.errors import DataFileError
from taichi_insect.validation import Field

_RANGE = dict(lo=1.0e-4, hi=1.0e3, length=2, unit="m")

_COMMON = {
    "kind": Field("str", choices=("pillars", "trees", "flowers")),
    "seed": Field("int", lo=0, hi=2**31 - 1),
    "count": Field("int", lo=0, hi=100000),
    "region_min_m": Field("numbers", lo=-1.0e4, hi=1.0e4, length=2, unit="m"),
    "region_max_m": Field("numbers", lo=-1.0e4, hi=1.0e4, length=2, unit="m"),
    "min_spacing_m": Field("number", lo=0.0, hi=1.0e3, unit="m", required=False, default=0.0),
    "keep_clear": Field("bool", required=False, default=True),
}

SCHEMAS = {
    "pillars": {**_COMMON,
                "radius_range_m": Field("numbers", **_RANGE),
                "height_range_m": Field("numbers", **_RANGE),
                "box_fraction": Field("number", lo=0.0, hi=1.0, required=False, default=0.5)},
    "trees": {**_COMMON,
              "trunk_height_range_m": Field("numbers", **_RANGE),
              "trunk_radius_range_m": Field("numbers", **_RANGE),
              "canopy_radius_range_m": Field("numbers", **_RANGE)},
    "flowers": {**_COMMON,
                "stem_height_range_m": Field("numbers", **_RANGE),
                "head_radius_range_m": Field("numbers", **_RANGE)},
}

MAX_TRIES_PER_OBSTACLE = 200


def _uniform(rng, pair, size=None):
    lo, hi = pair
    return rng.uniform(lo, hi, size)


def _places(spec, rng, clear, path, field):
    """(count, 2) footprint centres (m), spaced and outside the keep-clear discs."""
    lo = np.asarray(spec["region_min_m"], float)
    hi = np.asarray(spec["region_max_m"], float)
    if np.any(hi <= lo):
        raise DataFileError(path, field + ".region_max_m", "must exceed region_min_m on both axes")
    count, spacing = spec["count"], spec["min_spacing_m"]
    out = np.zeros((0, 2))
    tries = 0
    while len(out) < count:
        tries += 1
        if tries > MAX_TRIES_PER_OBSTACLE * max(count, 1):
            raise DataFileError(path, field + ".count", f"only {len(out)} of {count} obstacles fit in the "
                                f"region with min_spacing_m = {spacing}; lower count or spacing")
        c = rng.uniform(lo, hi)
        if spacing > 0 and len(out) and np.min(np.sum((out - c) ** 2, axis=1)) < spacing**2:
            continue
        if spec["keep_clear"] and any(np.sum((c - cc) ** 2) < rr**2 for cc, rr in clear):
            continue
        out = np.vstack([out, c])
    return out


def generate(spec: dict, ground_z: float, clear, path, field: str) -> list[dict]:
    """Obstacles (scene-file dicts) of one validated `[[generate]]` table.

    clear: list of ((2,) centre m, radius m) discs to keep free; field: e.g. "generate[0]".
    """
    rng = np.random.default_rng(spec["seed"])
    kind = spec["kind"]
    xy = _places(spec, rng, clear, path, field)
    obstacles = []
    for x, y in xy:
        yaw = float(rng.uniform(0.0, 360.0))
        base = [float(x), float(y), ground_z]
        if kind == "pillars":
            r = float(_uniform(rng, spec["radius_range_m"]))
            h = float(_uniform(rng, spec["height_range_m"]))
            if rng.uniform() < spec["box_fraction"]:
                obstacles.append({"kind": "box", "center_m": [base[0], base[1], ground_z + h / 2],
                                  "half_size_m": [r, r, h / 2], "yaw_deg": yaw})
            else:
                obstacles.append({"kind": "cylinder", "base_m": base, "radius_m": r, "height_m": h})
        elif kind == "trees":
            h = float(_uniform(rng, spec["trunk_height_range_m"]))
            r = float(_uniform(rng, spec["trunk_radius_range_m"]))
            c = float(_uniform(rng, spec["canopy_radius_range_m"]))
            obstacles.append({"kind": "tree", "base_m": base, "trunk_height_m": h, "trunk_radius_m": r,
                              "canopy_radius_m": c, "branches": int(rng.integers(2, 5)),
                              "branch_length_m": 0.8 * c + 0.3 * h, "branch_radius_m": 0.5 * r,
                              "yaw_deg": yaw})
        else:
            h = float(_uniform(rng, spec["stem_height_range_m"]))
            r = float(_uniform(rng, spec["head_radius_range_m"]))
            obstacles.append({"kind": "flower", "base_m": base, "stem_height_m": h,
                              "stem_radius_m": 0.15 * r, "head_radius_m": r,
                              "petals": int(rng.integers(4, 9)), "petal_length_m": 2.2 * r,
                              "petal_radius_m": 0.45 * r, "yaw_deg": yaw})
    return obstacles
