"""Force cases for coefficient fitting: prescribed wing kinematics plus measured loads.

A `ForceCase` holds, for one tethered insect, the time samples, the body orientation,
the wind, the blade elements of the wing and, per wing, the recorded angles and the
measured force (global frame) and moment (about the body centre, global frame).

Two sources:
- `load_wabbit_case(dir)`: the WABBIT bumblebee CFD set (../shared/data/bumblebee_cfd),
  read from its own files: PARAMS.ini (hinges, body orientation, mean flow),
  bumblebee_wing_shape.ini (Fourier outline), kinematics.t, forces_*wing.t,
  moments_*wing.t. Non-dimensional (R = 1, f = 1, rho = 1).
- `load_csv_case(path)`: a user's own data, layout documented in `CSV_LAYOUT`.

Conventions (WABBIT, see frames.py): body orientation M_global->body = Rx(psi) Ry(beta)
Rz(gamma) (passive); left wing body->wing = Ry(alpha) Rz(theta) Rx(phi) Ry(eta), right
wing mirrored. In our names stroke = phi, deviation = theta, rotation = alpha.

Moments in moments_{left,right}wing.t: columns 1-3 are the wing's aerodynamic moment
about its hinge, global frame (verified: the aerodynamic power column of aero_power.t
equals -(M_l . omega_l + M_r . omega_r) with correlation 1.0000, and moments.t equals
moments_body.t + sum over wings of (M_hinge + x_hinge x F) to 2e-8). Columns 4-6 match
neither the body-centre moment nor the hinge moment in the body or wing frame; they are
not used. The moment about the body centre is built as M_hinge + x_hinge x F.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_insect.atomic import write_atomically
from taichi_insect.errors import DataFileError
from taichi_insect.physics import frames
from taichi_insect.physics.planform import BladeElements, Planform
from taichi_insect.validation import read_text_file

BOMBUS_SCALE = {"length_m": 0.0132, "frequency_hz": 152.0, "rho_kg_m3": 1.225}
"""Bombus terrestris dimensions used to express non-dimensional loads in SI."""

SIDES = {"left": 0, "right": 1}
MAX_CSV_BYTES = 256 * 2**20
"""The largest force CSV read (a CSV of 10^6 samples of two wings is about 200 MB)."""

MAX_ELEMENTS = 1000
"""Most blade elements per wing a case may use (the basis holds samples x elements x terms x 3 floats)."""

MIN_WINDOW_SAMPLES = 2
"""Fewest samples the fit window and the held-out window must each hold."""


@dataclass
class WingRecord:
    """One wing's prescribed kinematics and measured loads (n samples).

    side: 0 left, 1 right.
    angles, rates, accs: (n, 3) stroke, deviation, rotation (rad, rad/T, rad/T^2).
    hinge: (3,) hinge position in the body frame (length unit of the case).
    force: (n, 3) measured aerodynamic force, global frame.
    moment: (n, 3) measured moment about the body centre, global frame, or None.
    """

    side: int
    angles: np.ndarray
    rates: np.ndarray
    accs: np.ndarray
    hinge: np.ndarray
    force: np.ndarray
    moment: np.ndarray | None = None

    @property
    def name(self) -> str:
        return "left" if self.side == 0 else "right"


@dataclass
class ForceCase:
    """A tethered insect with prescribed wing motion and measured loads.

    t: (n,) time; eta: (n,) stroke plane angle (rad); body_matrix: (n, 3, 3) passive
    global->body rotation; wind: (3,) air velocity, global frame; elements: blade
    elements of one wing (wing frame, case length unit); rho: fluid density;
    scale: {"length_m", "frequency_hz", "rho_kg_m3"} to express loads in SI when the case
    is non-dimensional (None when the case is already SI); train, test: (t0, t1) windows.
    """

    name: str
    t: np.ndarray
    eta: np.ndarray
    body_matrix: np.ndarray
    wind: np.ndarray
    elements: BladeElements
    rho: float
    wings: list[WingRecord]
    train: tuple[float, float]
    test: tuple[float, float]
    scale: dict | None = None
    meta: dict = field(default_factory=dict)

    def window(self, which) -> np.ndarray:
        """(n,) bool samples of "train", "test", or a given (n,) bool mask (returned as is)."""
        if not isinstance(which, str):
            return np.asarray(which, bool)
        t0, t1 = self.train if which == "train" else self.test
        return (self.t >= t0) & (self.t < t1)

    def force_unit_N(self) -> float:
        """SI force of one unit of the case's force (N)."""
        if self.scale is None:
            return 1.0
        s = self.scale
        return s["rho_kg_m3"] * s["length_m"] ** 4 * s["frequency_hz"] ** 2


def window_weights(t: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Trapezoid time weights of the samples inside `mask` (zero elsewhere), (n,): each
    interval between two neighbouring samples that are both inside counts, so a mask of
    several separate runs (half-strokes) weighs each run over its own span only."""
    w = np.zeros_like(t)
    mask = np.asarray(mask, bool)
    both = mask[:-1] & mask[1:]
    dt = np.where(both, np.diff(t), 0.0)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w


def element_count_problem(value) -> str | None:
    """Why `value` is not a blade-element count (a whole number in [1, MAX_ELEMENTS]), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return f"must be a whole number in [1, {MAX_ELEMENTS}], got {value!r}"
    if not np.isfinite(value) or value != int(value) or not 1 <= value <= MAX_ELEMENTS:
        return f"must be a whole number in [1, {MAX_ELEMENTS}], got {value:g}"
    return None


def _checked_elements(n_elements, path, field: str) -> int:
    """`n_elements` as an int; DataFileError naming `path` and `field` when it is no element count."""
    problem = element_count_problem(n_elements)
    if problem:
        raise DataFileError(str(path), field, problem)
    return int(n_elements)


def check_window(t: np.ndarray, window, path, field: str):
    """Refuse a fit or held-out window [t0, t1) (case time unit) that is not two finite times
    t0 < t1 holding at least MIN_WINDOW_SAMPLES of the samples t; DataFileError names the file."""
    t0, t1 = (float(x) for x in window)
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise DataFileError(str(path), field, f"must be two finite times t0 < t1, got {t0:g} {t1:g}")
    n = int(((t >= t0) & (t < t1)).sum())
    if n < MIN_WINDOW_SAMPLES:
        raise DataFileError(str(path), field, f"[{t0:g}, {t1:g}) holds {n} sample(s); it needs at least "
                            f"{MIN_WINDOW_SAMPLES} of the data's time range [{t[0]:g}, {t[-1]:g}]")


MAX_ABS_VALUE = 1e12
"""No time, angle, force or moment of a data file may exceed this magnitude (in the file's
units): beyond it squares overflow or the values are corrupt."""
ANGLE_COLUMNS = ("eta", "alpha_l", "phi_l", "theta_l", "alpha_r", "phi_r", "theta_r")
MAX_ANGLE_RAD = 4.0 * np.pi


def _check_finite(data: np.ndarray, path, names, rows=None):
    """Refuse any NaN or inf, or magnitude above MAX_ABS_VALUE, in the (n, k) table `data`, and
    angles (named columns in ANGLE_COLUMNS) beyond MAX_ANGLE_RAD; the error names the column
    (names[k]) and the line (rows[i], 1-based line numbers of the file, or the data row)."""
    bad = ~np.isfinite(data)
    if bad.any():
        i, k = np.argwhere(bad)[0]
        where = f"line {rows[i]}" if rows is not None else f"data row {i + 1}"
        raise DataFileError(str(path), names[k], f"{data[i, k]} on {where} ({int(bad.sum())} non-finite "
                            "value(s) in all); every value must be a finite number")
    limit = np.array([MAX_ANGLE_RAD if n in ANGLE_COLUMNS else MAX_ABS_VALUE for n in names])
    big = np.abs(data) > limit
    if big.any():
        i, k = np.argwhere(big)[0]
        where = f"line {rows[i]}" if rows is not None else f"data row {i + 1}"
        raise DataFileError(str(path), names[k], f"{data[i, k]:g} on {where}; allowed: magnitudes up to "
                            f"{limit[k]:g}" + (" rad" if names[k] in ANGLE_COLUMNS else ""))


def differentiate(t: np.ndarray, angles: np.ndarray):
    """Rates and accelerations of (n, 3) angles on a non-uniform grid (2nd order)."""
    rates = np.gradient(angles, t, axis=0)
    return rates, np.gradient(rates, t, axis=0)


# --------------------------------------------------------------------------- WABBIT case
def _ini_values(path: Path) -> dict:
    """key -> raw string of a WABBIT ini file (`key=value;`, comments after ';')."""
    text = read_text_file(path, kind="WABBIT ini file")
    out = {}
    for line in text.splitlines():
        m = re.match(r"\s*([A-Za-z0-9_]+)\s*=\s*([^;]*)", line)
        if m and not line.lstrip().startswith((";", "%", "#", "[")):
            out[m.group(1)] = m.group(2).strip()
    return out


def _floats(raw: str, path=None, key=None, n=None) -> np.ndarray:
    """The finite numbers of a setting (space-, comma- or Fortran (/ /)-separated); DataFileError
    naming `path` and `key` when one is not a finite number or when there are not `n` of them."""
    try:
        v = np.array([float(x) for x in raw.replace("(/", " ").replace("/)", " ").replace(",", " ").split()])
    except ValueError:
        raise DataFileError(str(path), key, f"not a list of numbers: {raw!r}") from None
    if n is not None and len(v) != n:
        raise DataFileError(str(path), key, f"expected {n} number(s), got {len(v)}")
    if not np.isfinite(v).all():
        raise DataFileError(str(path), key, f"must be finite numbers, got {raw!r}")
    return v


def _need(d: dict, key: str, path: Path) -> str:
    if key not in d or not d[key]:
        raise DataFileError(str(path), key, "missing")
    return d[key]


def wabbit_planform(shape_ini: Path, length: float = 1.0) -> Planform:
    """Planform from WABBIT's Fourier wing outline (r = a0/2 + sum a_n cos + b_n sin)."""
    d = _ini_values(shape_ini)
    a0 = float(_floats(_need(d, "a0_wings", shape_ini), shape_ini, "a0_wings", 1)[0])
    a = _floats(_need(d, "ai_wings", shape_ini), shape_ini, "ai_wings")
    b = _floats(_need(d, "bi_wings", shape_ini), shape_ini, "bi_wings")
    center = tuple(float(_floats(_need(d, k, shape_ini), shape_ini, k, 1)[0]) for k in ("x0w", "y0w"))
    return Planform.from_fourier_outline(length, a0, a, b, center)


def load_wabbit_case(directory, n_elements: int = 40, train=(1.0, 2.0), test=(2.0, 3.0)) -> ForceCase:
    """The WABBIT CFD case in `directory` (PARAMS.ini, *.t files), non-dimensional.

    n_elements: blade elements per wing, in [1, MAX_ELEMENTS]; train, test: fit and held-out
    windows [t0, t1) in wingbeats, each holding at least MIN_WINDOW_SAMPLES samples. Every
    table must be finite, with kinematics.t's time strictly increasing and the load tables
    on the same time samples. Raises DataFileError naming the file otherwise (ValueError for a bad
    n_elements)."""
    d = Path(directory)
    params = _ini_values(d / "PARAMS.ini")
    problem = element_count_problem(n_elements)
    if problem:
        raise ValueError(f"n_elements (--elements) {problem}")
    shape_file = _need(params, "WingShape", d / "PARAMS.ini").split("::")[-1]
    planform = wabbit_planform(d / shape_file, 1.0)
    kin = _load_table(d / "kinematics.t", 26)
    t = kin[:, 0]
    if len(t) < 3 or np.any(np.diff(t) <= 0):
        raise DataFileError(str(d / "kinematics.t"), "column 0 (time)",
                            "must increase strictly over at least 3 rows")
    check_window(t, train, d / "kinematics.t", "train window")
    check_window(t, test, d / "kinematics.t", "test window")
    body_matrix = frames.rx(kin[:, 4]) @ frames.ry(kin[:, 5]) @ frames.rz(kin[:, 6])
    wind = _floats(_need(params, "u_mean_set", d / "PARAMS.ini"), d / "PARAMS.ini", "u_mean_set", 3)
    wings = []
    for name, side in SIDES.items():
        key = f"x_pivot_{name[0]}"
        hinge = _floats(_need(params, key, d / "PARAMS.ini"), d / "PARAMS.ini", key, 3)
        c0 = 8 + 3 * side  # alpha, phi, theta
        angles = np.stack([kin[:, c0 + 1], kin[:, c0 + 2], kin[:, c0]], -1)
        rates, accs = differentiate(t, angles)
        force = _load_samples(d / f"forces_{name}wing.t", 4, t)[:, 1:]
        m_hinge = _load_samples(d / f"moments_{name}wing.t", 7, t)[:, 1:4]
        hinge_g = np.einsum("nji,j->ni", body_matrix, hinge)
        moment = m_hinge + np.cross(hinge_g, force)
        wings.append(WingRecord(side, angles, rates, accs, hinge, force, moment))
    return ForceCase(name="bumblebee-cfd", t=t, eta=kin[:, 7], body_matrix=body_matrix, wind=wind,
                     elements=planform.blade_elements(int(n_elements)), rho=1.0, wings=wings,
                     train=tuple(train), test=tuple(test), scale=dict(BOMBUS_SCALE),
                     meta={"source": str(d), "recorded_omega": (kin[:, 14:17], kin[:, 17:20]),
                           "planform": planform})


def _load_table(path: Path, width: int) -> np.ndarray:
    """A WABBIT *.t table ('%' comments) of at least `width` columns, every value finite."""
    text = read_text_file(path, MAX_CSV_BYTES, "WABBIT table")
    try:
        data = np.loadtxt(io.StringIO(text), comments="%", ndmin=2)
    except ValueError as exc:
        raise DataFileError(str(path), None, f"not a numeric table: {str(exc).splitlines()[0]}") from None
    if data.ndim != 2 or data.shape[1] < width:
        raise DataFileError(str(path), None, f"expected at least {width} columns")
    _check_finite(data, path, [f"column {k}" for k in range(data.shape[1])])
    return data


def _load_samples(path: Path, width: int, t: np.ndarray) -> np.ndarray:
    """`_load_table` of a load table whose column 0 must be the kinematics' time samples t."""
    data = _load_table(path, width)
    if len(data) != len(t):
        raise DataFileError(str(path), None, f"{len(data)} rows but kinematics.t has {len(t)}")
    if not np.allclose(data[:, 0], t, rtol=1e-9, atol=1e-9):
        raise DataFileError(str(path), "column 0 (time)", "differs from the time of kinematics.t")
    return data


# --------------------------------------------------------------------------- CSV case
CSV_LAYOUT = """\
taichi-insect force CSV (one tethered insect, prescribed wing angles, measured forces).

Header lines start with '#' and hold `key = value` settings (vectors space-separated):
  species = bumblebee          planform source: built-in species name or species TOML path
  length = 1.0                 wing length the planform is scaled to (case length unit)
  rho = 1.0                    fluid density (case unit)
  wind = 1.246 0 0             air velocity, global frame
  body_psi_beta_gamma = 0 -0.4276 3.1416   WABBIT body angles (rad): M_g->b = Rx Ry Rz, passive
  hinge_left = 0.3 0.23 0.23   left hinge, body frame (the right one is mirrored in y)
  train = 1 2                  fit window [t0, t1)
  test = 2 3                   held-out window [t0, t1)
  nondimensional = true        optional; with R, f, rho in SI below, MSE is also given in mN^2
  scale = 0.0132 152 1.225     optional: wing length (m), frequency (Hz), air density (kg/m^3)
  elements = 40                optional: blade elements per wing
Then one comma-separated header row of column names and numeric rows. Columns:
  time, eta (stroke plane, rad),
  alpha_l, phi_l, theta_l (rotation, stroke, deviation of the left wing, rad),
  fx_l, fy_l, fz_l (left wing force, global frame),
  optional mx_l, my_l, mz_l (left wing moment about the body centre, global frame),
  and the same with _r for a right wing (optional).
Rates are obtained by differentiating the angles (non-uniform steps allowed).
Every value must be a finite number; time increases strictly; length, rho and the scale are
> 0; elements is a whole number in [1, 1000]; the train and test windows are t0 < t1 and each
holds at least 2 samples. A file breaking one of these is refused with its file and field.
"""


def load_csv_case(path, n_elements: int | None = None) -> ForceCase:
    """A ForceCase from the CSV layout in `CSV_LAYOUT`.

    n_elements: blade elements per wing in [1, MAX_ELEMENTS] (None: the file's `elements`
    setting, default 40). Every value must be finite, time strictly increasing, length, rho
    and the scale positive, and each window must hold at least MIN_WINDOW_SAMPLES samples;
    raises DataFileError naming the file and the column or setting otherwise.
    """
    from taichi_insect.physics.species import load_species

    p = Path(path)
    lines = read_text_file(p, MAX_CSV_BYTES, "force CSV").splitlines()
    meta, rows, line_numbers, header = {}, [], [], None
    for k, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if "=" in s:
                key, val = s[1:].split("=", 1)
                meta[key.strip()] = val.split("  ")[0].strip() if "  " in val.strip() else val.strip()
            continue
        if header is None:
            header = [c.strip().lower() for c in s.split(",")]
            continue
        try:
            row = [float(x) for x in s.split(",")]
        except ValueError:
            raise DataFileError(str(p), f"line {k + 1}", "not numeric") from None
        if len(row) != len(header):
            raise DataFileError(str(p), f"line {k + 1}", f"{len(row)} values but {len(header)} column names")
        rows.append(row)
        line_numbers.append(k + 1)
    if header is None or not rows:
        raise DataFileError(str(p), None, "no header row or no data rows")
    duplicates = sorted({name for name in header if header.count(name) > 1})
    if duplicates:
        raise DataFileError(str(p), duplicates[0], "column named more than once")
    data = np.array(rows)
    _check_finite(data, p, header, line_numbers)
    col = {name: data[:, i] for i, name in enumerate(header)}
    for need in ("time", "eta", "alpha_l", "phi_l", "theta_l", "fx_l", "fy_l", "fz_l"):
        if need not in col:
            raise DataFileError(str(p), need, "missing column (see CSV_LAYOUT)")
    for sfx in ("l", "r"):  # a wing's columns come complete (moments optional, all three)
        wing_cols = [f"{c}_{sfx}" for c in ("alpha", "phi", "theta", "fx", "fy", "fz")]
        moment_cols = [f"{c}_{sfx}" for c in ("mx", "my", "mz")]
        present = [name for name in wing_cols + moment_cols if name in col]
        needed = wing_cols + (moment_cols if any(name in col for name in moment_cols) else [])
        missing = [name for name in needed if name not in col]
        if present and missing:
            raise DataFileError(str(p), missing[0], f"missing column: this wing has {', '.join(present)} "
                                "(see CSV_LAYOUT)")

    def vec(key, n, default=None, positive=False):
        if key not in meta:
            if default is None:
                raise DataFileError(str(p), key, "missing header setting (see CSV_LAYOUT)")
            return np.asarray(default, float)
        v = _floats(meta[key], p, key, n)
        if positive and np.any(v <= 0):
            raise DataFileError(str(p), key, f"must be > 0, got {meta[key]}")
        return v

    t = col["time"]
    if len(t) < 3 or np.any(np.diff(t) <= 0):
        raise DataFileError(str(p), "time", "must increase strictly over at least 3 rows")
    half = 0.5 * (t[0] + t[-1])
    train = tuple(float(x) for x in vec("train", 2, [t[0], half]))
    test = tuple(float(x) for x in vec("test", 2, [half, t[-1] + 1e-12]))
    check_window(t, train, p, "train")
    check_window(t, test, p, "test")
    if n_elements is not None:
        problem = element_count_problem(n_elements)
        if problem:
            raise ValueError(f"n_elements (--elements) {problem}")
        k_el = int(n_elements)
    else:
        k_el = _checked_elements(vec("elements", 1, [40])[0], p, "elements")
    rho = float(vec("rho", 1, [1.225], positive=True)[0])
    wind = vec("wind", 3, [0, 0, 0])
    ang = vec("body_psi_beta_gamma", 3, [0.0, 0.0, 0.0])
    hinge_l = vec("hinge_left", 3)
    scale = None
    if "scale" in meta:
        s = vec("scale", 3, positive=True)
        scale = {"length_m": float(s[0]), "frequency_hz": float(s[1]), "rho_kg_m3": float(s[2])}
    species = load_species(meta.get("species", "bumblebee"))
    length = float(vec("length", 1, [species.wing_pairs[0].length_m], positive=True)[0])
    planform = _scaled_planform(species, length)
    n = len(t)
    psi, beta, gamma = (np.full(n, a) for a in ang)
    body_matrix = frames.rx(psi) @ frames.ry(beta) @ frames.rz(gamma)
    wings = []
    for side, sfx in ((0, "l"), (1, "r")):
        if f"alpha_{sfx}" not in col:
            continue
        angles = np.stack([col[f"phi_{sfx}"], col[f"theta_{sfx}"], col[f"alpha_{sfx}"]], -1)
        rates, accs = differentiate(t, angles)
        force = np.stack([col[f"{c}_{sfx}"] for c in ("fx", "fy", "fz")], -1)
        moment = (np.stack([col[f"{c}_{sfx}"] for c in ("mx", "my", "mz")], -1)
                  if f"mx_{sfx}" in col else None)
        hinge = hinge_l * np.array([1.0, 1.0 - 2.0 * side, 1.0])
        wings.append(WingRecord(side, angles, rates, accs, hinge, force, moment))
    return ForceCase(name=p.stem, t=t, eta=col["eta"], body_matrix=body_matrix, wind=wind,
                     elements=planform.blade_elements(k_el), rho=rho,
                     wings=wings, train=train, test=test, scale=scale,
                     meta={"source": str(p), "planform": planform})


def _scaled_planform(species, length: float) -> Planform:
    """The species' first wing planform scaled to wing length `length`."""
    pf = species.wing_pairs[0].planform
    k = length / pf.length
    return Planform(pf.span * k, pf.x_le * k, pf.x_te * k, length)


def write_csv_case(path, t, eta, wings: dict, settings: dict):
    """Write a CSV in `CSV_LAYOUT` (used by tests and as an example).

    wings: {"l": {"alpha", "phi", "theta", "fx", "fy", "fz"[, "mx", "my", "mz"]}, "r": ...}.
    settings: header `key = value` pairs (values: str, number or sequence).
    """
    names, cols = ["time", "eta"], [t, eta]
    for sfx, d in wings.items():
        for key in ("alpha", "phi", "theta", "fx", "fy", "fz", "mx", "my", "mz"):
            if key in d:
                names.append(f"{key}_{sfx}")
                cols.append(d[key])

    def write(fh):
        fh.write("# taichi-insect force CSV v1\n")
        for k, v in settings.items():
            v = " ".join(str(float(x)) for x in v) if isinstance(v, (list, tuple, np.ndarray)) else v
            fh.write(f"# {k} = {v}\n")
        fh.write(",".join(names) + "\n")
        for row in np.stack(cols, -1):
            fh.write(",".join(f"{x:.12g}" for x in row) + "\n")
    write_atomically(path, write)
