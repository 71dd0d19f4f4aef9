"""A small declarative validator for TOML data files (species, scenes).

A schema is a dict mapping a key to a `Field` (a leaf) or to a nested schema dict.
`validate(data, schema, path)` checks every key, refuses unknown keys, and raises a
`DataFileError` naming the file, the dotted field and what is allowed. It never
returns partially checked data.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

from taichi_insect.errors import DataFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path) -> dict:
    """Parse a TOML data file; unreadable or malformed files raise DataFileError."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise DataFileError(path, None, f"cannot read file: {exc.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(path, None, f"not valid TOML: {exc}") from None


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
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataFileError(path, field, f"expected a number, got {type(value).__name__} "
                            f"({value!r}); allowed: {f.allowed()}")
    if f.kind == "int" and not isinstance(value, int):
        raise DataFileError(path, field, f"expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise DataFileError(path, field, f"value {value!r} is not finite; allowed: {f.allowed()}")
    if (f.lo is not None and value < f.lo) or (f.hi is not None and value > f.hi):
        raise DataFileError(path, field, f"value {value!r} is out of range; allowed: {f.allowed()}")
    return float(value) if f.kind == "number" else int(value)


def _check_leaf(value, f: Field, path, field):
    if f.kind in ("number", "int"):
        return _check_number(value, f, path, field)
    if f.kind == "str":
        if not isinstance(value, str):
            raise DataFileError(path, field, f"expected a string, got {value!r}")
        if f.choices and value not in f.choices:
            raise DataFileError(path, field, f"{value!r} is not allowed; allowed: {f.allowed()}")
        return value
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise DataFileError(path, field, f"expected true or false, got {value!r}")
        return value
    if f.kind in ("vec3", "numbers", "strs"):
        length = 3 if f.kind == "vec3" else f.length
        if not isinstance(value, list):
            raise DataFileError(path, field, f"expected a list, got {value!r}; allowed: {f.allowed()}")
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
            raise DataFileError(path, field, f"expected a list of tables ([[{field}]]), got {value!r}")
        return list(value)
    if f.kind == "table":
        if not isinstance(value, dict):
            raise DataFileError(path, field, f"expected a table, got {value!r}")
        return dict(value)
    raise AssertionError(f"unknown field kind {f.kind}")


def validate(data: dict, schema: dict, path, prefix: str = "") -> dict:
    """Return a checked copy of `data` (defaults filled in) or raise DataFileError."""
    if not isinstance(data, dict):
        raise DataFileError(path, prefix or None, f"expected a table, got {data!r}")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise DataFileError(path, f"{prefix}{unknown[0]}",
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
