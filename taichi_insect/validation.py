"""A small declarative validator for TOML data files (species, scenes).

A schema is a dict mapping a key to a `Field` (a leaf) or to a nested schema dict.
`validate(data, schema, path)` checks every key, refuses unknown keys, and raises a
`DataFileError` naming the file, the dotted field and what is allowed. It never
returns partially checked data.

`read_toml(path)` reads only regular files of at most `MAX_DATA_FILE_BYTES`, so that a
named pipe, a device or a huge file is refused before anything is read; every problem
(unreadable, not UTF-8, not TOML, nested too deeply) is a `DataFileError`.
"""

from __future__ import annotations

import math
import os
import stat
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from taichi_insect.errors import DataFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MAX_DATA_FILE_BYTES = 4 * 1024 * 1024   # 4 MiB: the shipped data files are a few kB
_SHOWN_CHARS = 60                       # longest repr of a bad value quoted in an error


def _show(value) -> str:
    """repr of a value for a one-line error message, shortened past _SHOWN_CHARS."""
    try:
        text = repr(value)
    except RecursionError:  # pragma: no cover - tomllib refuses such nesting first
        text = f"<deeply nested {type(value).__name__}>"
    return text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS - 3] + "..."


def _file_kind(mode: int) -> str:
    """What a non-regular file is, in words (for the error message)."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _read_bytes(path: Path, limit: int = None, kind: str = "TOML file") -> bytes:
    """The bytes of a regular file of at most `limit` bytes (default MAX_DATA_FILE_BYTES);
    checked before reading."""
    limit = MAX_DATA_FILE_BYTES if limit is None else int(limit)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise DataFileError(path, None, f"cannot read file: {exc.strerror}") from None
    except ValueError as exc:  # e.g. an embedded NUL character in the path
        raise DataFileError(path, None, f"cannot read file: {exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise DataFileError(path, None, f"is {_file_kind(info.st_mode)}; allowed: a regular {kind}")
    too_big = f"data files may be at most {limit} bytes"
    if limit >= 2**20:
        too_big += f" ({limit / 2**20:g} MiB)"
    if info.st_size > limit:
        raise DataFileError(path, None, f"file is {info.st_size} bytes; {too_big}")
    try:
        # non-blocking, so that a file swapped for a named pipe since the check cannot hang here
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not stat.S_ISREG(mode):
                raise DataFileError(path, None, f"is {_file_kind(mode)}; allowed: a regular {kind}")
            data = fh.read(limit + 1)
    except OSError as exc:
        raise DataFileError(path, None, f"cannot read file: {exc.strerror}") from None
    if len(data) > limit:  # the file grew after the check
        raise DataFileError(path, None, f"file is over {limit} bytes; {too_big}")
    return data


def data_file_stems(folder, suffix: str = ".toml") -> list[str]:
    """Sorted names, without `suffix`, of the files in `folder` (a Path or an importlib
    resource) that end in it. Hidden files are left out: atomic.py writes a file as a hidden
    temporary beside it first, with the same suffix."""
    return sorted(p.name[:-len(suffix)] for p in folder.iterdir()
                  if p.name.endswith(suffix) and not p.name.startswith("."))


def read_text_file(path, limit: int = None, kind: str = "text file") -> str:
    """The UTF-8 text of a regular file of at most `limit` bytes (default
    MAX_DATA_FILE_BYTES): anything else (missing, a pipe or device, too big, not UTF-8)
    raises DataFileError naming the file. Used by every data-file reader."""
    path = Path(path)
    data = _read_bytes(path, limit, kind)
    try:
        return data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise DataFileError(path, None, f"not UTF-8 text (byte {data[exc.start]:#04x} at offset "
                            f"{exc.start}); allowed: a {kind} saved as UTF-8") from None


def read_toml(path) -> dict:
    """Parse a TOML data file (UTF-8, at most MAX_DATA_FILE_BYTES); any problem raises
    DataFileError naming the file."""
    path = Path(path)
    data = _read_bytes(path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataFileError(path, None, f"not UTF-8 text (byte {data[exc.start]:#04x} at offset "
                            f"{exc.start}); allowed: a TOML file saved as UTF-8") from None
    text = text.removeprefix("\ufeff")  # a byte-order mark some editors write
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise DataFileError(path, None, "not valid TOML: arrays or tables nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(path, None, f"not valid TOML: {' '.join(str(exc).split())}") from None
    except ValueError:  # Python refuses to read an integer of more than 4300 digits
        raise DataFileError(path, None, "not valid TOML: an integer has too many digits") from None


@dataclass(frozen=True)
class Field:
    """One leaf of a schema.

    kind: "number", "int", "str", "bool", "vec3", "numbers" (list of numbers),
          "strs" (list of strings), "table" (free-form dict, for `sources`),
          "tables" (list of free-form dicts, checked by the caller).
    lo, hi: inclusive bounds for numbers (each element of a list).
    length: exact list length (None: any), min_length: lower bound.
    choices: allowed strings.
    required: whether the key must be present; default is used when absent.
    """

    kind: str
    lo: float | None = None
    hi: float | None = None
    required: bool = True
    default: Any = None
    length: int | None = None
    min_length: int = 0
    choices: tuple[str, ...] | None = None
    unit: str = ""

    def allowed(self) -> str:
        parts = [self.kind]
        if self.lo is not None or self.hi is not None:
            lo = self.lo if self.lo is not None else "-inf"
            hi = self.hi if self.hi is not None else "inf"
            parts.append(f"in [{lo}, {hi}]" + (f" {self.unit}" if self.unit else ""))
        if self.length is not None:
            parts.append(f"of length {self.length}")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        return " ".join(parts)


def _check_number(value, f: Field, path, field):
    """A finite number (booleans refused) within [f.lo, f.hi]: float for "number", int for "int"."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataFileError(path, field, f"expected a number, got {type(value).__name__} "
                            f"({_show(value)}); allowed: {f.allowed()}")
    if f.kind == "int" and not isinstance(value, int):
        raise DataFileError(path, field, f"expected an integer, got {_show(value)}; allowed: {f.allowed()}")
    if isinstance(value, float) and not math.isfinite(value):
        raise DataFileError(path, field, f"value {value!r} is not finite; allowed: {f.allowed()}")
    # Python compares an int with a float exactly: a huge TOML integer is simply out of range
    if (f.lo is not None and value < f.lo) or (f.hi is not None and value > f.hi):
        raise DataFileError(path, field, f"value {_show(value)} is out of range; allowed: {f.allowed()}")
    if f.kind == "int":
        return int(value)
    try:
        return float(value)
    except OverflowError:  # an unbounded field given an integer beyond float range
        raise DataFileError(path, field, f"value {_show(value)} is too large for a number; "
                            f"allowed: {f.allowed()}") from None


def _check_leaf(value, f: Field, path, field):
    if f.kind in ("number", "int"):
        return _check_number(value, f, path, field)
    if f.kind == "str":
        if not isinstance(value, str):
            raise DataFileError(path, field, f"expected a string, got {_show(value)}")
        if f.choices and value not in f.choices:
            raise DataFileError(path, field, f"{_show(value)} is not allowed; allowed: {f.allowed()}")
        return value
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise DataFileError(path, field, f"expected true or false, got {_show(value)}")
        return value
    if f.kind in ("vec3", "numbers", "strs"):
        length = 3 if f.kind == "vec3" else f.length
        if not isinstance(value, list):
            raise DataFileError(path, field, f"expected a list, got {_show(value)}; allowed: {f.allowed()}")
        if length is not None and len(value) != length:
            raise DataFileError(path, field, f"expected {length} entries, got {len(value)}")
        if len(value) < f.min_length:
            raise DataFileError(path, field, f"expected at least {f.min_length} entries, got {len(value)}")
        if f.kind == "strs":
            sub = Field("str", choices=f.choices)
        else:
            sub = Field("number", lo=f.lo, hi=f.hi, unit=f.unit)
        return [_check_leaf(v, sub, path, f"{field}[{i}]") for i, v in enumerate(value)]
    if f.kind == "tables":
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise DataFileError(path, field, f"expected a list of tables ([[{field}]]), got {_show(value)}")
        return list(value)
    if f.kind == "table":
        if not isinstance(value, dict):
            raise DataFileError(path, field, f"expected a table, got {_show(value)}")
        return dict(value)
    raise AssertionError(f"unknown field kind {f.kind}")


def validate(data: dict, schema: dict, path, prefix: str = "") -> dict:
    """Return a checked copy of `data` (defaults filled in) or raise DataFileError."""
    if not isinstance(data, dict):
        raise DataFileError(path, prefix.rstrip(".") or None, f"expected a table, got {_show(data)}")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        key = unknown[0] if unknown[0].isprintable() else repr(unknown[0])
        raise DataFileError(path, f"{prefix}{key}",
                            f"unknown key; allowed keys here: {', '.join(sorted(schema))}")
    out = {}
    for key, spec in schema.items():
        field = f"{prefix}{key}"
        if key not in data:
            if isinstance(spec, Field) and not spec.required:
                out[key] = spec.default
                continue
            raise DataFileError(path, field, "missing required field"
                                + (f"; allowed: {spec.allowed()}" if isinstance(spec, Field) else ""))
        value = data[key]
        if isinstance(spec, dict):
            out[key] = validate(value, spec, path, field + ".")
        else:
            out[key] = _check_leaf(value, spec, path, field)
    return out
