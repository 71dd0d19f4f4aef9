"""Species as data: load, validate and derive the parameters of one insect species.

A species file (TOML, SI units, other units carry a suffix such as `_deg`) holds the body
(mass, dimensions for the prolate-spheroid inertia of Eq 11), one or two wing pairs
(hinge, length, planform, stroke plane, baseline wingbeat as a Fourier series, Eq 1),
the commanded amplitude and frequency ranges, aerodynamic coefficients (Eqs 4, 7) and
the real-data statistics used by the rewards (Eqs 14-15). Every number cites its source
in the `[sources]` table (dotted field path -> citation, or "estimate").

Derived quantities (wing area, second moment of area, aspect ratio, inertia tensor,
wing loading, baseline amplitude) are computed here, never typed in.

Frames: body frame x forward (head), y left, z dorsal (up), origin at the body-frame
reference point; `center_of_mass_m` is the centre of mass in that frame. Only the left
wing of each pair is described; the right wing is its mirror image (y -> -y).
"""

from __future__ import annotations

import functools
import importlib.resources
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_insect.errors import DataFileError
from taichi_insect.physics import qsm as qsm_model
from taichi_insect.physics import species_schema as schema
from taichi_insect.physics.planform import BladeElements, Planform
from taichi_insect.physics.species_schema import (
    ANGLES,
    CYCLE_SAMPLES,
    MAX_ASPECT_RATIO,
    MAX_HARMONICS,
    MAX_PEAK_TO_PEAK_DEG,
    MAX_WING_PAIRS,
    SCHEMA,
)
from taichi_insect.validation import data_file_stems, read_toml, validate

GRAVITY_M_S2 = 9.80665

@dataclass(frozen=True)
class FourierSeries:
    """W(t) = a0 + sum_n a_n cos(2 pi n t) + b_n sin(2 pi n t), t in wingbeats, radians."""

    a0: float
    a: np.ndarray
    b: np.ndarray

    def __call__(self, t):
        t = np.asarray(t, float)[..., None]
        n = np.arange(1, len(self.a) + 1)
        w = 2.0 * np.pi * n * t
        return self.a0 + (self.a * np.cos(w) + self.b * np.sin(w)).sum(-1)

    def padded(self, harmonics=MAX_HARMONICS):
        """(2 * harmonics + 1,) array [a0, a_1..a_H, b_1..b_H], zero padded."""
        out = np.zeros(2 * harmonics + 1)
        out[0] = self.a0
        out[1:1 + len(self.a)] = self.a
        out[1 + harmonics:1 + harmonics + len(self.b)] = self.b
        return out


@dataclass(frozen=True)
class WingPair:
    """One wing pair; the left wing is described, the right one is its mirror image."""

    name: str
    hinge_left_m: np.ndarray          # (3,) body frame, relative to the centre of mass, m
    length_m: float
    stroke_plane_rad: float           # WABBIT eta0: body->stroke plane is Ry(eta0)
    planform: Planform
    elements: BladeElements
    stroke: FourierSeries             # radians
    deviation: FourierSeries
    rotation: FourierSeries
    mass_kg: float = 0.0              # one wing; 0 = massless (the first milestone's wings)

    @functools.cached_property
    def mass_properties(self):
        """(centre of mass (3,) m from the hinge, inertia (3, 3) kg m^2 about it), wing frame of
        the left wing, for a uniform areal density over the planform (Planform.mass_properties)."""
        return self.planform.mass_properties(self.mass_kg)

    @property
    def area_m2(self) -> float:
        return self.planform.area()

    @property
    def s2_m4(self) -> float:
        return self.planform.moment(2)


def ellipsoid_inertia(mass_kg, length_m, width_m, depth_m) -> np.ndarray:
    """(3, 3) inertia of a solid ellipsoid about its centre, axes along body x, y, z (kg m^2)."""
    a, b, c = length_m / 2, width_m / 2, depth_m / 2
    m = mass_kg
    return np.diag([m / 5 * (b * b + c * c), m / 5 * (a * a + c * c), m / 5 * (a * a + b * b)])


def body_semi_axes_m(species, species_index=None) -> np.ndarray:
    """The body ellipsoids' semi-axes along body x, y, z (m): L/2, W/2, D/2 of each species, (S, 3)
    for a sequence of S species (or (3,) for one), then rows species_index (N,) when given.

    The one source of the body's shape for everything that sees or touches it: the depth camera's
    view of other insects, the contact checker and the third-person renderer."""
    one = isinstance(species, Species)
    table = np.array([[s.body_length_m / 2, s.body_width_m / 2, s.body_depth_m / 2]
                      for s in ([species] if one else species)], float).reshape(-1, 3)
    if species_index is not None:
        return table[np.asarray(species_index)]
    return table[0] if one else table


@dataclass(frozen=True)
class BodySegment:
    """A solid ellipsoid part of the body (thorax, abdomen...): its share of the body's mass
    (without wings), centre (3,) m in the body frame relative to the centre of mass, axes (m)."""

    name: str
    mass_fraction: float
    center_m: tuple
    length_m: float
    width_m: float
    depth_m: float


def _segments(specs, path):
    """Validated segments and the body's centre of mass (3,) in the file's body frame."""
    segs = [validate(spec, schema.SEGMENT, path, f"body.segment[{i}].") for i, spec in enumerate(specs)]
    total = sum(sg["mass_fraction"] for sg in segs)
    if abs(total - 1.0) > 1e-6:
        raise DataFileError(path, "body.segment.mass_fraction",
                            f"the segments' mass fractions must add up to 1 (got {total:.6g})")
    com = sum(sg["mass_fraction"] * np.asarray(sg["center_m"]) for sg in segs)
    return tuple(BodySegment(sg["name"], sg["mass_fraction"], tuple(np.asarray(sg["center_m"]) - com),
                             sg["length_m"], sg["width_m"], sg["depth_m"]) for sg in segs), com


@dataclass(frozen=True)
class Species:
    """A validated species with its derived quantities (SI units)."""

    name: str
    latin_name: str
    path: str
    raw: dict = field(repr=False)
    mass_kg: float = 0.0
    body_length_m: float = 0.0
    body_width_m: float = 0.0
    body_depth_m: float = 0.0
    body_pitch_rad: float = 0.0
    segments: tuple = ()              # BodySegment, centres relative to the centre of mass
    wing_pairs: tuple = ()
    baseline_frequency_hz: float = 0.0
    amplitude_range_rad: tuple = (0.0, 0.0)
    frequency_range_hz: tuple = (0.0, 0.0)
    transition_fraction: float = 0.5
    transition_gamma: float = 10.0
    substeps_per_wingbeat: int = 32
    amplitude_scaled: tuple = (True, True, True)
    C_Pa: float = 0.0
    C_D0: float = 0.0
    C_r: float = 0.0
    C_am: float = 1.0
    qsm: dict | None = None           # [aerodynamics.qsm] coefficients, None: paper-equivalent
    air_density: float = 1.225
    body_drag_coefficient: float = 0.0
    induced_flow: bool = False        # the coefficients fly with the induced flow (v3)
    statistics: dict = field(default_factory=dict)

    @property
    def qsm_coefficients(self) -> dict:
        """The qsm model's coefficients: the species file's, or the paper-equivalent set."""
        if self.qsm is not None:
            return dict(self.qsm)
        return qsm_model.paper_equivalent(self.C_Pa, self.C_D0, self.C_r, self.C_am)

    @property
    def n_wings(self) -> int:
        return 2 * len(self.wing_pairs)

    @property
    def inertia_kg_m2(self) -> np.ndarray:
        """Inertia (3, 3) of the whole insect as one rigid body (the rigid-body step's).

        Without segments, a solid ellipsoid (Eq 11) of the species' mass with semi-axes L/2,
        W/2, D/2 (Lu et al. Eq 11 writes I_x = m/5 (b_w^2 + b_d^2) with b the semi-axes of the
        prolate spheroid; the body length, width and depth are full axes, hence /2). With
        segments, the body's inertia scaled to the whole mass.
        """
        if self.segments:
            return self.body_inertia_kg_m2 * (self.mass_kg / self.body_mass_kg)
        return ellipsoid_inertia(self.mass_kg, self.body_length_m, self.body_width_m, self.body_depth_m)

    @property
    def wing_mass_kg(self) -> float:
        """All wings together (both sides, all pairs)."""
        return 2.0 * sum(p.mass_kg for p in self.wing_pairs)

    @property
    def body_mass_kg(self) -> float:
        """The body alone: the species' mass (the whole insect's) less its wings."""
        return self.mass_kg - self.wing_mass_kg

    @property
    def body_inertia_kg_m2(self) -> np.ndarray:
        """Inertia (3, 3) of the body alone (without its wings) about its own centre of mass:
        the Eq 11 ellipsoid at the body's mass, or the sum of the segments' ellipsoids with
        their parallel-axis terms. The coupled dynamics add the wings as bodies of their own."""
        m_b = self.body_mass_kg
        if not self.segments:
            return ellipsoid_inertia(m_b, self.body_length_m, self.body_width_m, self.body_depth_m)
        total = np.zeros((3, 3))
        for seg in self.segments:
            m = seg.mass_fraction * m_b
            d = np.asarray(seg.center_m)
            total += ellipsoid_inertia(m, seg.length_m, seg.width_m, seg.depth_m) \
                + m * (d @ d * np.eye(3) - np.outer(d, d))
        return total

    @property
    def stroke_disk_radius_m(self) -> float:
        """Radius of the insect's one actuator disk (physics/flow_terms.py): its longest wing (m)."""
        return max(wp.length_m for wp in self.wing_pairs)

    @property
    def body_drag_areas_m2(self) -> np.ndarray:
        """(3,) C_D S of the body along its x, y, z axes (m^2): the body drag coefficient times
        the projected areas of the length x width x depth ellipsoid, pi/4 (w d, l d, l w)."""
        l, w, d = self.body_length_m, self.body_width_m, self.body_depth_m
        return self.body_drag_coefficient * 0.25 * np.pi * np.array([w * d, l * d, l * w])

    @property
    def wing_area_m2(self) -> float:
        """Area of all wings together (both sides, all pairs)."""
        return 2.0 * sum(p.area_m2 for p in self.wing_pairs)

    @property
    def wing_loading_n_m2(self) -> float:
        return self.mass_kg * GRAVITY_M_S2 / self.wing_area_m2

    @property
    def baseline_amplitude_rad(self) -> float:
        """A_b of Eq 1: peak-to-peak stroke angle of the first pair's baseline cycle."""
        return _peak_to_peak(self.wing_pairs[0].stroke)

    def summary(self) -> dict:
        fore = self.wing_pairs[0]
        return {
            "name": self.name,
            "latin_name": self.latin_name,
            "path": self.path,
            "mass_kg": self.mass_kg,
            "n_wings": self.n_wings,
            "wing_pairs": [p.name for p in self.wing_pairs],
            "wing_length_m": fore.length_m,
            "wing_area_m2": fore.area_m2,
            "wing_area_total_m2": self.wing_area_m2,
            "second_moment_of_area_m4": fore.s2_m4,
            "nondimensional_s2": fore.s2_m4 / (fore.area_m2 * fore.length_m**2),
            "aspect_ratio": fore.length_m**2 / fore.area_m2,
            "inertia_kg_m2": np.diag(self.inertia_kg_m2).tolist(),
            "wing_mass_kg": [p.mass_kg for p in self.wing_pairs],
            "wing_mass_fraction": self.wing_mass_kg / self.mass_kg,
            "body_mass_kg": self.body_mass_kg,
            "body_inertia_kg_m2": self.body_inertia_kg_m2.tolist(),
            "body_segments": [sg.name for sg in self.segments],
            "hinges_from_center_of_mass_m": [p.hinge_left_m.tolist() for p in self.wing_pairs],
            "wing_loading_n_m2": self.wing_loading_n_m2,
            "baseline_frequency_hz": self.baseline_frequency_hz,
            "baseline_amplitude_deg": math.degrees(self.baseline_amplitude_rad),
            "amplitude_range_deg": [math.degrees(a) for a in self.amplitude_range_rad],
            "frequency_range_hz": list(self.frequency_range_hz),
            "aerodynamics": {"C_Pa": self.C_Pa, "C_D0": self.C_D0, "C_r": self.C_r, "C_am": self.C_am,
                             "qsm": self.qsm_coefficients, "qsm_fitted": self.qsm is not None},
            "blade_elements": [len(p.elements.r) for p in self.wing_pairs],
        }


def builtin_species_names() -> list[str]:
    root = importlib.resources.files("taichi_insect") / "data" / "species"
    return data_file_stems(root)


FROZEN_PHYSICS = ("v1", "v2")
"""Physics versions whose built-in species files are frozen in data/species/legacy/VERSION: v1's
(the first milestone's), and v2's, byte for byte the files its shipped policies learnt on (the
current files add flight dynamics v3's fields, which v2 does not read)."""


def species_for_physics(name_or_path, physics: str):
    """What a species name means under a physics version: for a frozen one (FROZEN_PHYSICS), the
    built-in species file frozen with it (data/species/legacy/VERSION/NAME.toml) where one exists;
    otherwise unchanged."""
    text = str(name_or_path)
    if physics not in FROZEN_PHYSICS or text.endswith(".toml") or "/" in text or "\\" in text:
        return name_or_path
    legacy = Path(str(importlib.resources.files("taichi_insect") / "data" / "species" / "legacy" / physics))
    path = legacy / f"{text}.toml"
    return str(path) if text in builtin_species_names() and path.exists() else name_or_path


def _species_path(name_or_path) -> Path:
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or "\\" in text:
        return Path(text)
    root = importlib.resources.files("taichi_insect") / "data" / "species"
    path = Path(str(root / f"{text}.toml"))
    if text not in builtin_species_names():  # no file-system look-up of an odd name
        raise DataFileError(path, None, f"no built-in species named {text!r}; "
                            f"built-in species: {', '.join(builtin_species_names())}")
    return path


def _peak_to_peak(series: FourierSeries) -> float:
    """Peak-to-peak (max - min) of a series over one wingbeat, on CYCLE_SAMPLES points (radians)."""
    w = series(np.linspace(0.0, 1.0, CYCLE_SAMPLES))
    return float(w.max() - w.min())


def _series(spec: dict, path, field: str) -> FourierSeries:
    if len(spec["a"]) != len(spec["b"]):
        raise DataFileError(path, field, f"'a' and 'b' must have the same length "
                            f"(got {len(spec['a'])} and {len(spec['b'])})")
    if len(spec["a"]) > MAX_HARMONICS:
        raise DataFileError(path, field, f"at most {MAX_HARMONICS} harmonics are allowed, "
                            f"got {len(spec['a'])}")
    deg = math.pi / 180.0
    return FourierSeries(spec["a0"] * deg, np.asarray(spec["a"]) * deg, np.asarray(spec["b"]) * deg)


def _check_angle_excursion(series: FourierSeries, angle: str, path, field: str):
    """Refuse a baseline cycle whose peak-to-peak exceeds MAX_PEAK_TO_PEAK_DEG[angle]."""
    span_deg = math.degrees(_peak_to_peak(series))
    limit = MAX_PEAK_TO_PEAK_DEG[angle]
    if span_deg > limit:
        raise DataFileError(path, field, f"the baseline {angle} angle sweeps {span_deg:.1f} deg peak to "
                            f"peak over a wingbeat; allowed: at most {limit:g} deg (stroke "
                            f"{MAX_PEAK_TO_PEAK_DEG['stroke']:g}, deviation "
                            f"{MAX_PEAK_TO_PEAK_DEG['deviation']:g}, rotation "
                            f"{MAX_PEAK_TO_PEAK_DEG['rotation']:g} deg)")


def _outline_min_radius(spec: dict) -> float:
    """Smallest radius of a Fourier outline around its centre (units of the wing length),
    with Planform.from_fourier_outline's series argument n (t + pi)."""
    t = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
    n = np.arange(1, len(spec["a"]) + 1)[:, None]
    phase = n * (t + np.pi)
    radius = spec["a0"] / 2.0 + (np.asarray(spec["a"])[:, None] * np.cos(phase)
                                 + np.asarray(spec["b"])[:, None] * np.sin(phase)).sum(0)
    return float(radius.min())


def _planform(spec: dict, length: float, path, field: str) -> Planform:
    kind = spec.get("kind")
    if kind == "table":
        spec = validate(spec, schema.TABLE_PLANFORM, path, field + ".")
        s, c = spec["span_fraction"], spec["chord_m"]
        if len(s) != len(c):
            raise DataFileError(path, field + ".chord_m",
                                f"needs one chord per span_fraction ({len(s)}), got {len(c)}")
        if any(b <= a for a, b in zip(s, s[1:])):
            raise DataFileError(path, field + ".span_fraction", "must be strictly increasing")
        planform = Planform.from_table(length, s, c, spec["axis_from_leading_edge"])
    elif kind == "fourier_outline":
        spec = validate(spec, schema.OUTLINE_PLANFORM, path, field + ".")
        if len(spec["a"]) != len(spec["b"]):
            raise DataFileError(path, field + ".b", "'a' and 'b' must have the same length")
        r_min = _outline_min_radius(spec)
        if not r_min > 0.0:
            raise DataFileError(path, field + ".a0", f"the outline's radius a0/2 + sum(a_n cos + b_n sin) "
                                f"must be positive at every angle; its smallest is {r_min:.4g}")
        planform = Planform.from_fourier_outline(length, spec["a0"], spec["a"], spec["b"],
                                                 spec["center"])
    else:
        raise DataFileError(path, field + ".kind",
                            f"unknown planform kind {kind!r}; allowed: table, fourier_outline")
    if planform.area() <= 0.0:
        raise DataFileError(path, field, "planform has zero area")
    aspect_ratio = length**2 / planform.area()
    if aspect_ratio > MAX_ASPECT_RATIO:
        raise DataFileError(path, field, f"aspect ratio R^2/S = {aspect_ratio:.4g} is not plausible "
                            f"(area {planform.area():.4g} m^2); allowed: at most {MAX_ASPECT_RATIO:g}")
    if planform.root < -0.05 * length:
        raise DataFileError(path, field, f"outline starts at {planform.root:.4g} m, inboard of the "
                            f"hinge; allowed: from -5 % of the wing length ({-0.05 * length:.4g} m) out")
    if planform.max_chord() > 2.0 * length:
        raise DataFileError(path, field + ".chord_m",
                            f"maximum chord {planform.max_chord():.4g} m is not plausible: "
                            f"allowed at most 2 x wing length ({2 * length:.4g} m)")
    if planform.tip > 1.05 * length:
        raise DataFileError(path, field, f"outline reaches {planform.tip:.4g} m, beyond the "
                            f"wing length {length:.4g} m")
    return planform


def _wing_pair(spec, com, path, index) -> WingPair:
    prefix = f"wing_pair[{index}]"
    spec = validate(spec, schema.WING_PAIR, path, prefix + ".")
    length = spec["length_m"]
    planform = _planform(spec["planform"], length, path, prefix + ".planform")
    if spec["hinge_left_m"][1] < 0.0:
        raise DataFileError(path, prefix + ".hinge_left_m",
                            "the left hinge must have y >= 0 (body y axis points left)")
    series = {a: _series(spec[f"{a}_deg"], path, f"{prefix}.{a}_deg") for a in ANGLES}
    for angle, w in series.items():
        _check_angle_excursion(w, angle, path, f"{prefix}.{angle}_deg")
    return WingPair(
        name=spec["name"],
        hinge_left_m=np.asarray(spec["hinge_left_m"]) - np.asarray(com),
        length_m=length,
        stroke_plane_rad=math.radians(spec["stroke_plane_deg"]),
        planform=planform,
        elements=planform.blade_elements(spec["blade_elements"]),
        mass_kg=spec["mass_kg"],
        **series,
    )


def load_species(name_or_path) -> Species:
    """Load a species by built-in name (`hoverfly`) or by path; raise DataFileError if bad."""
    path = _species_path(name_or_path)
    raw = read_toml(path)
    data = validate(raw, SCHEMA, path)
    pairs_raw = data["wing_pair"]
    if not 1 <= len(pairs_raw) <= MAX_WING_PAIRS:
        raise DataFileError(path, "wing_pair", f"expected 1 to {MAX_WING_PAIRS} [[wing_pair]] tables, "
                            f"got {len(pairs_raw)}")
    body, beat, aero, stats = data["body"], data["wingbeat"], data["aerodynamics"], data["statistics"]
    segments, com = (), body["center_of_mass_m"]
    if body["segment"]:
        if "center_of_mass_m" in raw.get("body", {}):
            raise DataFileError(path, "body.center_of_mass_m", "give either center_of_mass_m or "
                                "[[body.segment]] tables (the segments give the centre of mass), not both")
        segments, com = _segments(body["segment"], path)
    pairs = tuple(_wing_pair(p, com, path, i) for i, p in enumerate(pairs_raw))
    names = [p.name for p in pairs]
    if len(set(names)) != len(names):
        raise DataFileError(path, "wing_pair.name", f"wing pair names must differ, got {names}")
    for key in ("amplitude_range_deg", "frequency_range_hz"):
        lo, hi = beat[key]
        if not lo < hi:
            raise DataFileError(path, f"wingbeat.{key}", f"needs [min, max] with min < max, got {[lo, hi]}")
    f_lo, f_hi = beat["frequency_range_hz"]
    if f_lo <= 0.0:
        raise DataFileError(path, "wingbeat.frequency_range_hz", "minimum frequency must be > 0 Hz")
    for key in ("speed_range_m_s", "acceleration_range_m_s2", "power_perfect_storage_W_kg",
                "power_zero_storage_W_kg"):
        if stats[key] is None:
            continue
        lo, hi = stats[key]
        if not lo <= hi:
            raise DataFileError(path, f"statistics.{key}",
                                f"needs [min, max] with min <= max, got {[lo, hi]}")
    deg = math.pi / 180.0
    species = Species(
        name=data["species"]["name"],
        latin_name=data["species"]["latin_name"],
        path=str(path),
        raw=raw,
        mass_kg=body["mass_kg"],
        body_length_m=body["length_m"],
        body_width_m=body["width_m"],
        body_depth_m=body["depth_m"],
        body_pitch_rad=body["pitch_deg"] * deg,
        segments=segments,
        wing_pairs=pairs,
        baseline_frequency_hz=beat["baseline_frequency_hz"],
        amplitude_range_rad=(beat["amplitude_range_deg"][0] * deg, beat["amplitude_range_deg"][1] * deg),
        frequency_range_hz=(f_lo, f_hi),
        transition_fraction=beat["transition_fraction"],
        transition_gamma=beat["transition_gamma"],
        substeps_per_wingbeat=beat["substeps_per_wingbeat"],
        amplitude_scaled=tuple(a in beat["amplitude_scaled_angles"] for a in ANGLES),
        C_Pa=aero["C_Pa"],
        C_D0=aero["C_D0"],
        C_r=aero["C_r"],
        C_am=aero["C_am"],
        qsm=None if aero["qsm"] is None else validate(aero["qsm"], schema.QSM, path, "aerodynamics.qsm."),
        air_density=aero["air_density_kg_m3"],
        body_drag_coefficient=aero["body_drag_coefficient"],
        induced_flow=aero["induced_flow"],
        statistics=stats,
    )
    if not species.wing_mass_kg < 0.5 * species.mass_kg:
        raise DataFileError(path, "wing_pair.mass_kg",
                            f"the wings together weigh {species.wing_mass_kg:.4g} kg; allowed: less "
                            f"than half of body.mass_kg ({species.mass_kg:.4g} kg, the whole insect)")
    if species.baseline_amplitude_rad <= 0.0:
        raise DataFileError(path, "wing_pair[0].stroke_deg", "baseline stroke has zero amplitude")
    _check_baseline_in_ranges(species, path)
    return species


def _check_baseline_in_ranges(species: Species, path):
    """The baseline wingbeat (frequency, first pair's stroke amplitude) must lie within the
    commanded ranges of the file's [wingbeat] table, or a trimmed insect could not fly it."""
    f_b, (f_lo, f_hi) = species.baseline_frequency_hz, species.frequency_range_hz
    if not f_lo <= f_b <= f_hi:
        raise DataFileError(path, "wingbeat.baseline_frequency_hz",
                            f"{f_b:g} Hz is outside wingbeat.frequency_range_hz; allowed: "
                            f"{f_lo:g} to {f_hi:g} Hz")
    a_b = math.degrees(species.baseline_amplitude_rad)
    a_lo, a_hi = (math.degrees(a) for a in species.amplitude_range_rad)
    # the range is typed in degrees and the amplitude sampled: a part in a million of slack
    if not a_lo * (1.0 - 1e-6) <= a_b <= a_hi * (1.0 + 1e-6):
        raise DataFileError(path, "wing_pair[0].stroke_deg",
                            f"the baseline stroke amplitude (peak to peak) is {a_b:.2f} deg, outside "
                            f"wingbeat.amplitude_range_deg; allowed: {a_lo:g} to {a_hi:g} deg")
