"""Flight fidelity (seed paper Eqs 18-20) and the body metrics of flight tracks.

The two sides: `real`, the real flights scored against, and the `candidate`, the flights scored
(a policy's simulated flights, or, to give the metric its scale, other real flights: another
split, two halves, another species). For each metric kappa that both sides have, the pooled
values are scaled to [0, 1] by their joint min and max and binned with the Freedman-Diaconis bin
count of the pooled sample; P_kappa,i = |S_kappa,i| / |S_kappa| is the fraction of a side's
samples in bin i (Eq 20), and

    err_kappa = E_kappa = 1/2 || P_real - P_candidate ||_1   (Eq 19, the paper's "discrepancy":
                                     0 the same distribution, 1 disjoint supports; lower is better)
    E = 1 - mean over kappa of err_kappa                     (Eq 18, the fidelity score:
                                     1 indistinguishable; higher is better)

In results, tables and figures, `E` is always the score of Eq 18 and `err_<metric>` (the key
`errors`) the per-metric discrepancy of Eq 19.

Tracks with positions only (the flydra fly tracks, the mosquito tracks in ../shared/data) give
three body metrics, computed identically for real and simulated tracks: speed |v|,
acceleration |a| and the turning rate of the velocity direction (rad/s; a stand-in for the
body's angular speed |w|, which such data cannot give). The pipeline (`track_metrics`): resample
each track to one rate (`RATE_HZ`, the flydra rate), smooth the positions with a Gaussian of
`SMOOTH_S`, differentiate by central differences, and keep the flight segments (`flight_mask`:
speed above `MIN_SPEED_M_S` for at least `MIN_SEGMENT_S`, away from the edges of the tracked
volume by `EDGE_M`). All constants are module-level and documented where the choice was made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_insect.atomic import save_figure, write_json, write_text
from taichi_insect.errors import DataFileError
from taichi_insect.progress import close, progress_bar

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
DATASETS = {"flydra": SHARED / "flydra_tracks" / "data2smoothed.csv",
            "mosquito": SHARED / "mosquito_tracks" / "anopheles_coluzzii_tracks.csv"}
FLYDRA_RATE_HZ = 100.0  # flydra_tracks/README.md
RATE_HZ = 100.0
"""Every track, real or simulated, is resampled to this rate before differentiation."""
SMOOTH_S = 0.03
"""Standard deviation of the Gaussian smoothing of positions (s): 3 frames at 100 Hz, enough to
take out the 1 mm quantisation of the mosquito tracks' positions before two derivatives."""
MIN_SPEED_M_S = 0.1
"""Flight, not walking or hovering at a wall: the flydra README's median speed is 0.086 m/s."""
MIN_SEGMENT_S = 0.3
EDGE_M = 0.02
"""Samples within this distance of the tracked volume's extent (per axis) are dropped: the
walls and the floor, where flies land and walk."""
METRICS = ("speed_m_s", "acceleration_m_s2", "turn_rate_rad_s")
UNBOUNDED = (np.full(3, -np.inf), np.full(3, np.inf))
"""A tracked volume without walls (flight_samples keeps every flight sample)."""
SPLITS = ("train", "test", "all")
SPLIT_SEED, TRAIN_FRACTION = 0, 0.7
"""The fixed split of a dataset's track ids (the `track` task trains on `train` and is scored on
`test`): a seeded shuffle, TRAIN_FRACTION of the ids for training."""


def split_ids(ids) -> dict:
    """{"train": [...], "test": [...], "all": [...]} of track ids (seeded shuffle, fixed)."""
    ids = sorted(set(int(i) for i in ids))
    order = list(ids)
    np.random.default_rng(SPLIT_SEED).shuffle(order)
    cut = int(round(TRAIN_FRACTION * len(order)))
    return {"train": sorted(order[:cut]), "test": sorted(order[cut:]), "all": ids}


@dataclass
class Tracks:
    """Flight tracks: a list of (t (n,) s, positions (n, 3) m) per track id."""

    name: str
    ids: list
    tracks: list


def load_tracks(name_or_path) -> Tracks:
    """Tracks from a built-in dataset name (flydra, mosquito) or a CSV with an id column
    (`obj_id` or `track_id`), a time column (`time_s`, or `frame` at 100 frames/s) and x_m,
    y_m, z_m."""
    from taichi_insect.validation import read_text_file

    path = DATASETS.get(str(name_or_path), Path(name_or_path))
    if str(name_or_path) in DATASETS and not path.exists():
        raise DataFileError(path, None, "dataset absent: it lives in ../shared beside the checkout")
    text = read_text_file(path, 512 * 2**20, "track CSV")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(lines) < 2:
        raise DataFileError(path, None, "no header and data rows")
    header = [c.strip() for c in lines[0].split(",")]
    col = {c: i for i, c in enumerate(header)}
    id_col = next((c for c in ("obj_id", "track_id") if c in col), None)
    if id_col is None or not {"x_m", "y_m", "z_m"} <= set(col) or not ({"time_s", "frame"} & set(col)):
        raise DataFileError(path, "header", "needs obj_id or track_id, time_s or frame, and x_m, y_m, z_m")
    try:
        data = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    except ValueError:
        raise DataFileError(path, None, "a data row is not numeric") from None
    if data.ndim != 2 or data.shape[1] != len(header):
        raise DataFileError(path, None, "rows must have one value per header column")
    t_all = data[:, col["time_s"]] if "time_s" in col else data[:, col["frame"]] / FLYDRA_RATE_HZ
    xyz = data[:, [col["x_m"], col["y_m"], col["z_m"]]]
    # rows with a missing (NaN) time or position are gaps (the mosquito tracks have some): a
    # track is split there, and wherever its time step jumps beyond 1.5 of its median step
    present = np.isfinite(t_all) & np.isfinite(xyz).all(1) & np.isfinite(data[:, col[id_col]])
    ids, tracks = [], []
    for k in np.unique(data[present, col[id_col]]):
        sel = present & (data[:, col[id_col]] == k)
        order = np.argsort(t_all[sel], kind="stable")
        t, p = t_all[sel][order], xyz[sel][order]
        if len(t) < 3:
            continue
        step = np.diff(t)
        cuts = np.flatnonzero((step <= 0) | (step > 1.5 * np.median(step))) + 1
        for piece_t, piece_p in zip(np.split(t, cuts), np.split(p, cuts)):
            if len(piece_t) >= 3 and np.all(np.diff(piece_t) > 0):
                ids.append(int(k))
                tracks.append((piece_t, piece_p))
    if not tracks:
        raise DataFileError(path, None, "no track with 3 or more valid samples")
    _check_resampled_size(path, tracks)
    return Tracks(Path(path).stem if str(name_or_path) not in DATASETS else str(name_or_path), ids, tracks)


MAX_RESAMPLED_SAMPLES = 10**7
"""The most samples a file's tracks may give on the RATE_HZ grid (about 28 h of flight; the real
datasets give 3e4 and 1e5): a time column in the wrong unit would otherwise allocate without end."""


def _check_resampled_size(path, tracks) -> None:
    total, longest = 0.0, (0.0, 0)
    for k, (t, _) in enumerate(tracks):
        span = float(t[-1] - t[0])
        total += span * RATE_HZ
        longest = max(longest, (span, k))
    if total > MAX_RESAMPLED_SAMPLES:
        raise DataFileError(path, "time_s", f"the tracks span {total / RATE_HZ:.3g} s in all (track "
                            f"{longest[1] + 1}: {longest[0]:.3g} s), {total:.3g} samples at {RATE_HZ:g} Hz; "
                            f"allowed: at most {MAX_RESAMPLED_SAMPLES:.0e} samples (times are in seconds; "
                            "is the time column in another unit?)")


def gaussian_smooth(x: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge values extended (no shrinkage at the ends)."""
    if sigma_samples <= 0:
        return x.copy()
    half = int(math.ceil(3 * sigma_samples))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_samples) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], half, 0), x, np.repeat(x[-1:], half, 0)])
    return np.stack([np.convolve(pad[:, j], k, mode="valid") for j in range(x.shape[1])], 1)


def track_metrics(t: np.ndarray, pos: np.ndarray, rate_hz: float = RATE_HZ, smooth_s: float = SMOOTH_S):
    """(metrics {name: (m,)}, positions (m, 3)) of one track on a uniform grid at `rate_hz`:
    speed, acceleration magnitude and turning rate of the velocity direction."""
    grid = np.arange(t[0], t[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    grid = grid[grid <= t[-1]]
    p = np.stack([np.interp(grid, t, pos[:, j]) for j in range(3)], 1)
    p = gaussian_smooth(p, smooth_s * rate_hz)
    dt = 1.0 / rate_hz
    v = np.gradient(p, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    speed = np.linalg.norm(v, axis=1)
    # turning rate: |v x a| / |v|^2 (the rate of change of the velocity direction)
    with np.errstate(invalid="ignore", divide="ignore"):
        turn = np.linalg.norm(np.cross(v, a), axis=1) / np.maximum(speed, 1e-12) ** 2
    return {"speed_m_s": speed, "acceleration_m_s2": np.linalg.norm(a, axis=1), "turn_rate_rad_s": turn}, p


def flight_mask(speed: np.ndarray, pos: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                rate_hz: float = RATE_HZ) -> np.ndarray:
    """(m,) bool: samples in runs of at least MIN_SEGMENT_S above MIN_SPEED_M_S, at least
    EDGE_M inside the volume [lo, hi] (m) on every axis."""
    ok = (speed > MIN_SPEED_M_S) & np.all(pos > lo + EDGE_M, 1) & np.all(pos < hi - EDGE_M, 1)
    out = np.zeros_like(ok)
    start, need = None, int(math.ceil(MIN_SEGMENT_S * rate_hz))
    for i, flag in enumerate(np.append(ok, False)):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start >= need:
                out[start:i] = True
            start = None
    return out


def tracked_volume(tracks: Tracks):
    """(lo (3,), hi (3,)) m: the extent of all the tracks' samples."""
    every = np.concatenate([p for _, p in tracks.tracks])
    return every.min(0), every.max(0)


def flight_samples(tracks: Tracks, ids=None, volume=None) -> dict:
    """{metric: (K,)} pooled over the flight segments of the tracks (all, or those in `ids`);
    volume: (lo, hi) of the tracked volume (default: the extent of all the tracks' samples)."""
    if volume is None:
        volume = tracked_volume(tracks)
    out = {m: [] for m in METRICS}
    for k, (t, pos) in zip(tracks.ids, tracks.tracks):
        if ids is not None and k not in ids:
            continue
        metrics, p = track_metrics(t, pos)
        keep = flight_mask(metrics["speed_m_s"], p, *volume)
        for m in METRICS:
            out[m].append(metrics[m][keep])
    return {m: np.concatenate(v) if v else np.zeros(0) for m, v in out.items()}


def freedman_diaconis_bins(x: np.ndarray) -> int:
    """Freedman & Diaconis 1981: bin width 2 IQR n^(-1/3); the count over the sample's range
    (at least 1)."""
    x = np.asarray(x, float)
    iqr = np.subtract(*np.percentile(x, [75, 25]))
    span = x.max() - x.min()
    if iqr <= 0 or span <= 0:
        return 1
    return max(1, int(math.ceil(span / (2.0 * iqr * len(x) ** (-1.0 / 3.0)))))


def metric_error(real: np.ndarray, candidate: np.ndarray) -> float:
    """err_kappa (E_kappa of Eq 19) for one metric: pooled min-max scaling, Freedman-Diaconis
    bins of the pooled sample, half the L1 distance of the two histograms of Eq 20 (0 best, 1
    worst)."""
    real, candidate = np.asarray(real, float), np.asarray(candidate, float)
    if len(real) == 0 or len(candidate) == 0:
        raise ValueError("fidelity: both samples need values")
    pooled = np.concatenate([real, candidate])
    lo, hi = pooled.min(), pooled.max()
    if hi == lo:
        return 0.0
    bins = freedman_diaconis_bins((pooled - lo) / (hi - lo))
    edges = np.linspace(0.0, 1.0, bins + 1)
    p_real = np.histogram((real - lo) / (hi - lo), edges)[0] / len(real)
    p_candidate = np.histogram((candidate - lo) / (hi - lo), edges)[0] / len(candidate)
    return float(0.5 * np.abs(p_real - p_candidate).sum())


def fidelity(real: dict, candidate: dict) -> dict:
    """Eqs 18-20 over the metrics both {metric: values} have: {"errors": {metric: err_kappa of
    Eq 19}, "E": the score of Eq 18}."""
    common = [m for m in real if m in candidate and len(real[m]) and len(candidate[m])]
    if not common:
        raise ValueError("fidelity: the two samples share no metric with values")
    errors = {m: metric_error(real[m], candidate[m]) for m in common}
    return {"errors": errors, "E": 1.0 - float(np.mean(list(errors.values())))}


def bootstrap(real_tracks: Tracks, candidate_tracks: Tracks, real_ids, candidate_ids, samples: int = 200,
              seed: int = 0, volume=None, candidate_volume=None,
              progress: bool = False) -> dict:
    """Percentile interval (2.5, 97.5) of the score E, and of each metric's error (Eq 19:
    `errors_2.5`, `errors_97.5`, {metric: value}), over resamplings of whole tracks, with
    replacement, on both sides (a seeded generator); volume / candidate_volume: the tracked
    volumes of flight_samples (None: each side's own extent); progress: a bar over the resamples."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"bootstrap samples must be an integer >= 1; got {samples!r}")
    rng = np.random.default_rng(seed)
    per_real = {k: flight_samples(real_tracks, [k], volume) for k in sorted(set(real_ids))}
    if candidate_volume is None:  # one extent for every track of the side, as the point estimate takes
        candidate_volume = tracked_volume(candidate_tracks)
    per_cand = {k: flight_samples(candidate_tracks, [k], candidate_volume)
                for k in sorted(set(candidate_ids))}
    per_real = {k: v for k, v in per_real.items() if len(v["speed_m_s"])}
    per_cand = {k: v for k, v in per_cand.items() if len(v["speed_m_s"])}
    values = []
    bar = progress_bar(samples, "fidelity bootstrap", enabled=progress, unit="resample")
    for _ in range(samples):
        a = rng.choice(list(per_real), len(per_real))
        b = rng.choice(list(per_cand), len(per_cand))
        r = {m: np.concatenate([per_real[k][m] for k in a]) for m in METRICS}
        s = {m: np.concatenate([per_cand[k][m] for k in b]) for m in METRICS}
        values.append(fidelity(r, s))
        if bar is not None:
            bar.update(1)
    close(bar)
    lo, hi = np.percentile([v["E"] for v in values], [2.5, 97.5])
    errors = {m: np.percentile([v["errors"][m] for v in values], [2.5, 97.5]) for m in METRICS}
    return {"E_2.5": float(lo), "E_97.5": float(hi), "resamples": samples,
            "errors_2.5": {m: float(e[0]) for m, e in errors.items()},
            "errors_97.5": {m: float(e[1]) for m, e in errors.items()}}


def split_halves(tracks: Tracks, seed: int = 0):
    """Two disjoint halves of the track ids (a seeded shuffle)."""
    ids = sorted(set(tracks.ids))
    np.random.default_rng(seed).shuffle(ids)
    return sorted(ids[: len(ids) // 2]), sorted(ids[len(ids) // 2:])


def _dataset_and_split(name):
    """(name, split) of DATASET:SPLIT, else (name, None)."""
    if isinstance(name, str) and ":" in name and name.split(":", 1)[0] in DATASETS:
        return tuple(name.split(":", 1))
    return name, None


def reference_path(tracks_path) -> Path:
    """Where `eval --tracks-out SIM.csv` on the `track` task writes the references its episodes
    followed, beside the flights: SIM.reference.csv (same columns and obj_ids; analysis/paired_tracks.py)."""
    p = Path(str(tracks_path))
    return p.with_name(p.stem + ".reference" + (p.suffix or ".csv"))


def paired_flights(candidate) -> bool:
    """Whether a candidate CSV holds `track`-task flights of real references (SIM.reference.csv
    beside it). Their references are the real flight segments, already cut to the real rig's
    flight samples (its EDGE_M margins included: rl/env/trajectories.py), each moved to its
    episode's spawn point. The flights then take no wall cut of their own: the extent of the
    translated flights is set by the spawn draws, not by walls, and cutting at it made a perfect
    copy of the references score err_turn 0.05 to 0.14 by eval seed (docs/training.md)."""
    return reference_path(candidate).exists()


def _one_split(tracks: Tracks, split: str) -> Tracks:
    """The tracks of one split of the track ids (the track task's)."""
    if split not in SPLITS:
        raise ValueError(f"fidelity: split {split!r} unknown; allowed: {', '.join(SPLITS)}")
    keep = set(split_ids(tracks.ids)[split])
    pairs = [(k, tr) for k, tr in zip(tracks.ids, tracks.tracks) if k in keep]
    return Tracks(f"{tracks.name}:{split}", [k for k, _ in pairs], [tr for _, tr in pairs])


def compare(real: str, candidate: str | None = None, halves: bool = False, bootstrap_samples: int = 200,
            seed: int = 0, progress: bool = False) -> dict:
    """The fidelity report of the `candidate` tracks against the `real` ones (dataset names,
    DATASET:SPLIT for one split of its track ids as the track task splits them, or CSV paths);
    halves=True compares two disjoint halves of the real tracks (the ceiling a perfect model
    could reach on this data). The candidate may be real too: another split of the real dataset
    (`flydra:train` against `flydra:test`: real flights as a perfect model of them would fly,
    scored on the same held-out flights as a simulation; both sides then share the tracked
    volume) or another dataset. Simulated `track` flights with their references beside them take
    no wall cut (`paired_flights`). Returns (report, real samples, candidate samples): the report
    holds the score E (Eq 18), the per-metric `errors` (Eq 19), E's bootstrap interval, the
    sides' names (`sides`; `candidate_is_real` when the candidate is a real dataset or half of
    one), `candidate_wall_cut` and their sample and track counts; the samples are for the figure.
    progress: a bar over the bootstrap's resamples."""
    if isinstance(bootstrap_samples, bool) or not isinstance(bootstrap_samples, int) or bootstrap_samples < 1:
        raise ValueError(f"--bootstrap must be an integer >= 1 (resamples of E); got {bootstrap_samples!r}")
    real, split = _dataset_and_split(real)
    real_tracks = load_tracks(real)
    volume = tracked_volume(real_tracks)
    if split is not None:  # one split of the track ids (the track task's): the held-out flights
        real_tracks = _one_split(real_tracks, split)
    candidate_volume = volume if halves else None
    if halves:
        a, b = split_halves(real_tracks, seed)
        candidate_tracks, real_ids, candidate_ids = real_tracks, a, b
        sides = {"real": f"{real_tracks.name} (half A)", "candidate": f"{real_tracks.name} (half B)"}
        candidate_is_real = True
    else:
        if candidate is None:
            raise ValueError("fidelity: give --candidate TRACKS or --halves")
        candidate, candidate_split = _dataset_and_split(candidate)
        candidate_is_real = str(candidate) in DATASETS
        candidate_tracks = load_tracks(candidate)
        if not candidate_is_real and paired_flights(candidate):
            candidate_volume = UNBOUNDED
        if candidate_split is not None:
            candidate_tracks = _one_split(candidate_tracks, candidate_split)
            candidate_volume = volume if candidate == real else None
        real_ids, candidate_ids = sorted(set(real_tracks.ids)), sorted(set(candidate_tracks.ids))
        sides = {"real": real_tracks.name, "candidate": candidate_tracks.name}
    r = flight_samples(real_tracks, real_ids, volume)
    s = flight_samples(candidate_tracks, candidate_ids, candidate_volume)
    result = fidelity(r, s)
    result.update({"comparison": f"{sides['real']} vs {sides['candidate']}", "sides": sides,
                   "candidate_is_real": candidate_is_real, "metrics": list(result["errors"]),
                   "candidate_wall_cut": candidate_volume is not UNBOUNDED,
                   "flight_samples": {"real": int(len(r["speed_m_s"])),
                                      "candidate": int(len(s["speed_m_s"]))},
                   "tracks": {"real": len(set(real_ids)), "candidate": len(set(candidate_ids))},
                   "bootstrap": bootstrap(real_tracks, candidate_tracks, real_ids, candidate_ids,
                                          bootstrap_samples, seed, volume, candidate_volume, progress),
                   "definitions": {"E": "seed paper Eq 18: 1 - mean of the errors; higher is better",
                                   "errors": "seed paper Eqs 19-20: half the L1 distance of the two sides' "
                                             "histograms per metric; lower is better"},
                   "pipeline": {"rate_hz": RATE_HZ, "smooth_s": SMOOTH_S, "min_speed_m_s": MIN_SPEED_M_S,
                                "min_segment_s": MIN_SEGMENT_S, "edge_m": EDGE_M,
                                "turn_rate": "stand-in for |w|: the turning rate of the velocity direction"}})
    return result, r, s


def write_figure(path, real: dict, candidate: dict, result: dict):
    """Fig 14-style picture: per metric, the real and the candidate distributions on the pooled
    min-max scale with the Freedman-Diaconis bins of Eq 19, each side named (`result["sides"]`),
    and the metric's error (Eq 19, lower is better); the title gives the score E (Eq 18)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sides = result.get("sides", {"real": "real", "candidate": "candidate"})
    names = result["metrics"]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for ax, m in zip(axes[0], names):
        pooled = np.concatenate([real[m], candidate[m]])
        lo, hi = pooled.min(), pooled.max()
        bins = freedman_diaconis_bins((pooled - lo) / (hi - lo)) if hi > lo else 1
        edges = np.linspace(lo, hi, bins + 1)
        ax.hist(real[m], edges, weights=np.full(len(real[m]), 1 / len(real[m])), alpha=0.55,
                label=f"real: {sides['real']}")
        ax.hist(candidate[m], edges, weights=np.full(len(candidate[m]), 1 / len(candidate[m])), alpha=0.55,
                label=f"candidate: {sides['candidate']}")
        ax.set_title(f"{m}: err = {result['errors'][m]:.3f} (Eq 19, lower is better)", fontsize=9)
        ax.set_xlabel(m)
    axes[0][0].set_ylabel("fraction of flight samples")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{result['comparison']}: fidelity E = {result['E']:.3f} (Eq 18, higher is better)")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def table_header(first: str, metrics, *extra) -> list[str]:
    """The two header lines of a fidelity table: `first`, E (Eq 18), its bootstrap interval,
    err_<metric> (Eq 19) per metric, then the `extra` columns."""
    cols = [first, "E (Eq 18, higher is better)", "bootstrap 2.5-97.5 %",
            *(f"err_{m} (Eq 19, lower is better)" for m in metrics), *extra]
    return ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]


def table_row(label: str, e: float, interval: dict, errors: dict, metrics, *extra) -> str:
    """One markdown table row: label, the score E, its bootstrap interval (E_2.5-E_97.5), the
    error of each metric, then any `extra` cells."""
    cells = [label, f"{e:.3f}", f"{interval['E_2.5']:.3f}-{interval['E_97.5']:.3f}"]
    return "| " + " | ".join(cells + [f"{errors[m]:.3f}" for m in metrics] + list(extra)) + " |"


SCALE_COMPARISONS = (
    ("halves", "flydra", None, True,
     "two disjoint halves of the fly tracks: the ceiling a perfect model reaches"),
    ("train_vs_test", "flydra:test", "flydra:train", False,
     "the real training flights against the held-out ones the track task is scored on"),
    ("fly_vs_mosquito", "flydra", "mosquito", False, "another species: what a wrong model scores"),
)
"""The scale of E on real data alone, every candidate real: (name, real, candidate, halves, what it
shows)."""


def scale_report(out_dir, bootstrap_samples: int = 200, seed: int = 0) -> dict:
    """Write the scale of E on the real datasets (SCALE_COMPARISONS) under out_dir: one Fig
    14-style picture per comparison (<name>.png), scale.json and scale.md (the per-metric
    table). Returns {name: {comparison, sides, E, errors, bootstrap, tracks, what}}; a DataFileError when the
    datasets (../shared) are absent."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for name, real, candidate, halves, what in SCALE_COMPARISONS:
        result, r, s = compare(real, candidate, halves=halves, bootstrap_samples=bootstrap_samples, seed=seed)
        write_figure(out / f"{name}.png", r, s, result)
        rows[name] = {"comparison": result["comparison"], "sides": result["sides"], "E": result["E"],
                      "errors": result["errors"], "bootstrap": result["bootstrap"],
                      "tracks": result["tracks"], "what": what}
    lines = table_header("real vs candidate (both real)", METRICS)
    lines += [table_row(f"{row['comparison']} ({row['what']})", row["E"], row["bootstrap"], row["errors"],
                        METRICS) for row in rows.values()]
    write_json(out / "scale.json", rows, indent=1)
    write_text(out / "scale.md", "\n".join(lines) + "\n")
    return rows
