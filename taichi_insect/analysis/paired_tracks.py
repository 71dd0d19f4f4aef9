"""The track files of an evaluation on the `track` task, read as pairs (docs/saccades.md).

`eval --tracks-out SIM.csv` writes the simulated flights, one episode per obj_id (columns obj_id,
time_s, x_m, y_m, z_m: world frame, m, at the control steps, an episode's rows ending where it
ended), and beside it `SIM.reference.csv` with the same columns, obj_ids and times: the reference
point each episode was tracking. An obj_id names a pair: the flight and the reference it flew.
The rows are read by `fidelity.load_tracks` (its checks, its splitting at gaps in time); this
module checks the columns that pairing needs and names the file and the column it lacks.
"""

from __future__ import annotations

from pathlib import Path

from taichi_insect.analysis import fidelity
from taichi_insect.errors import DataFileError
from taichi_insect.validation import read_text_file

COLUMNS = ("obj_id", "time_s", "x_m", "y_m", "z_m")
reference_path = fidelity.reference_path
"""The reference file beside a candidate track CSV: SIM.csv -> SIM.reference.csv."""


def _check_columns(path: Path) -> None:
    text = read_text_file(path, 512 * 2**20, "track CSV")
    header = next((ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")), None)
    if header is None:
        raise DataFileError(path, None, f"empty; allowed: a header {','.join(COLUMNS)} and data rows")
    have = [c.strip() for c in header.split(",")]
    missing = [c for c in COLUMNS if c not in have]
    if missing:
        raise DataFileError(path, missing[0], f"missing column (the header has {','.join(have)}); "
                            f"required: {', '.join(COLUMNS)}")


def read_episodes(path) -> dict:
    """{obj_id: (t (k,) s, positions (k, 3) m)} of an eval track CSV (COLUMNS; an obj_id that a
    gap in time splits keeps its longest piece); DataFileError naming the file and the column."""
    path = Path(path)
    _check_columns(path)
    tracks = fidelity.load_tracks(path)
    out = {}
    for k, (t, p) in zip(tracks.ids, tracks.tracks):
        if k not in out or len(t) > len(out[k][0]):
            out[k] = (t, p)
    return out


def read_pairs(candidate, need_reference: bool = False):
    """(flights, references or None): the candidate's episodes and those of its reference file
    (reference_path), both as read_episodes gives them; the references are None when that file is
    absent, unless need_reference (then a DataFileError says where it was looked for)."""
    flights = read_episodes(candidate)
    ref = reference_path(candidate)
    if not ref.exists():
        if need_reference:
            raise DataFileError(ref, None, f"absent: the references of {candidate} are read from this file "
                                "(eval --tracks-out on the track task writes it beside the flights)")
        return flights, None
    return flights, read_episodes(ref)
