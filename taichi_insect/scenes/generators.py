"""Seeded procedural obstacle generators: scattered pillars, trees and flowers.

A scene file asks for generated obstacles with `[[generate]]` tables; each names a
`kind` (pillars, trees, flowers), a `seed`, a `count`, a horizontal `region` and size
ranges. The same table always gives the same obstacles (numpy's PCG64 seeded from
`seed`). Obstacles stand on the ground, keep `min_spacing_m` between footprint centres
(rejection sampling, with a uniform grid of cells one spacing wide so that each try
looks at the few neighbours only) and, with `keep_clear`, stay off the spawn and goal
regions. A count that cannot fit (more than an area estimate of how many spaced
footprints random placement packs in) is refused before any sampling. Returned
obstacles are plain dicts in the scene-file form, validated like hand-written ones.
"""

from __future__ import annotations

import math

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
# Most footprint centres per min_spacing_m^2 that random placement reaches: rejection
# sampling (random sequential adsorption) jams once discs of diameter min_spacing_m cover
# 0.547 of the plane, 0.70 centres per spacing^2, and at 0.748 centres per spacing along a
# thin strip (Renyi's parking constant); 0.75 lies above both, so only counts that cannot be
# placed are refused early.
PLACEMENT_DENSITY = 0.75
FREE_AREA_SAMPLES = 256       # grid points per axis on which the keep-clear share is measured
_MIN_BATCH = 256              # candidate centres drawn at a time


def _uniform(rng, pair, size=None):
    lo, hi = pair
    return rng.uniform(lo, hi, size)


def range_fields(spec: dict) -> list[str]:
    """The [min, max] size-range keys (`*_range_m`) of a generator table."""
    return [key for key in spec if key.endswith("_range_m")]


def check_ranges(spec: dict, path, field: str):
    """Every `*_range_m` of a validated generator table must be [min, max] with min <= max."""
    for key in range_fields(spec):
        lo, hi = spec[key]
        if not lo <= hi:
            raise DataFileError(path, f"{field}.{key}", f"needs [min, max] with min <= max, got {[lo, hi]}")


def _keep_clear_mask(xy: np.ndarray, clear) -> np.ndarray:
    """(K,) bool: which centres xy (K, 2) lie outside every keep-clear disc ((2,) centre, radius)."""
    ok = np.ones(len(xy), bool)
    for cc, rr in clear:
        ok &= ~(np.sum((xy - cc) ** 2, axis=1) < rr**2)
    return ok


def placement_capacity(lo, hi, spacing: float, clear) -> tuple[float, float]:
    """(estimated most centres that fit, free share of the region) for a region [lo, hi] (2,) m,
    min_spacing_m and the keep-clear discs (empty if keep_clear is off). The free share is
    measured on a FREE_AREA_SAMPLES^2 grid; without spacing any count fits a free region."""
    n = FREE_AREA_SAMPLES
    axes = [lo[k] + (np.arange(n) + 0.5) / n * (hi[k] - lo[k]) for k in range(2)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    free = float(np.mean(_keep_clear_mask(grid, clear))) if clear else 1.0
    if free == 0.0:
        return 0.0, 0.0
    if spacing <= 0.0:
        return math.inf, free
    # the discs of diameter `spacing` around the centres lie in the region grown by spacing / 2
    area = float((hi[0] - lo[0] + spacing) * (hi[1] - lo[1] + spacing))
    estimate = PLACEMENT_DENSITY * free * (area / spacing) / spacing
    if not estimate < 1e15:  # a spacing far below the region's size: no limit in practice
        return math.inf, free
    return max(1.0, math.floor(estimate)), free


def _too_close(cells: dict, x: float, y: float, cell: float, spacing_sq: float) -> bool:
    """Whether a placed centre in the 3 x 3 cells around (x, y) is nearer than the spacing."""
    i, j = math.floor(x / cell), math.floor(y / cell)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            for px, py in cells.get((i + di, j + dj), ()):
                dx, dy = px - x, py - y
                if dx * dx + dy * dy < spacing_sq:
                    return True
    return False


def _places(spec, rng, clear, path, field):
    """(count, 2) footprint centres (m), spaced and outside the keep-clear discs.

    Each try draws one centre uniformly in the region (two doubles of `rng`, in the order of
    one `rng.uniform(lo, hi)` call per try) and keeps it if no placed centre is nearer than
    min_spacing_m and it is off the keep-clear discs. Candidates are drawn in batches; the
    generator is rewound to just after the last try used, so that the draws after placement
    are those of one try at a time.
    """
    lo = np.asarray(spec["region_min_m"], float)
    hi = np.asarray(spec["region_max_m"], float)
    if np.any(hi <= lo):
        raise DataFileError(path, field + ".region_max_m", "must exceed region_min_m on both axes")
    count, spacing = spec["count"], spec["min_spacing_m"]
    if count == 0:
        return np.zeros((0, 2))
    clear = list(clear) if spec["keep_clear"] else []
    capacity, free = placement_capacity(lo, hi, spacing, clear)
    if free == 0.0:
        raise DataFileError(path, field + ".region_min_m", "the keep-clear discs around the spawn boxes "
                            "and goals cover the whole region; move the region or set keep_clear = false")
    if count > capacity:
        share = f", {100 * free:.0f} % of it off the keep-clear discs" if free < 1.0 else ""
        raise DataFileError(path, field + ".count", f"{count} obstacles cannot be placed: at most about "
                            f"{capacity:.0f} fit in the {hi[0] - lo[0]:g} m x {hi[1] - lo[1]:g} m region"
                            f"{share} with min_spacing_m = {spacing:g}; lower count or min_spacing_m, or "
                            "enlarge the region")
    max_tries = MAX_TRIES_PER_OBSTACLE * count
    # cells a little wider than the spacing: rounding never hides a neighbour two cells away
    cell = max(1.001 * spacing, 1e-6)
    spacing_sq = spacing**2
    cells: dict = {}
    placed: list = []
    tries = 0
    while len(placed) < count:
        if tries >= max_tries:
            raise DataFileError(path, field + ".count", f"only {len(placed)} of {count} obstacles fit in "
                                f"the region with min_spacing_m = {spacing} after {max_tries} random "
                                "tries; lower count or spacing")
        state = rng.bit_generator.state
        batch = min(max_tries - tries, max(_MIN_BATCH, 2 * (count - len(placed))))
        candidates = rng.uniform(lo, hi, size=(batch, 2))
        usable = _keep_clear_mask(candidates, clear) if clear else np.ones(batch, bool)
        used = batch
        for k, ((x, y), ok) in enumerate(zip(candidates.tolist(), usable.tolist())):
            if not ok or (spacing > 0 and _too_close(cells, x, y, cell, spacing_sq)):
                continue
            placed.append((x, y))
            cells.setdefault((math.floor(x / cell), math.floor(y / cell)), []).append((x, y))
            if len(placed) == count:
                used = k + 1
                break
        tries += used
        if used < batch:  # rewind: later draws follow the last try used, as if drawn one by one
            rng.bit_generator.state = state
            rng.uniform(lo, hi, size=(used, 2))
    return np.array(placed, float).reshape(-1, 2)


def generate(spec: dict, ground_z: float, clear, path, field: str) -> list[dict]:
    """Obstacles (scene-file dicts) of one validated `[[generate]]` table.

    clear: list of ((2,) centre m, radius m) discs to keep free; field: e.g. "generate[0]".
    """
    check_ranges(spec, path, field)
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
