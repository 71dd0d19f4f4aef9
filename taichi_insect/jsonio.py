"""Strict JSON for everything the package writes or prints: every JSON file (through
`atomic.write_json`) and every `--json` report goes through `dumps`.

JSON (RFC 8259) has no NaN or infinity; Python's `json` writes them as the bare words `NaN`
and `Infinity` unless told not to, which most other parsers refuse. Here a non-finite number
means "not measured" (a time to goal with no success, the R^2 of a constant component), so it
becomes `null`; `dumps` then refuses any that is left (`allow_nan=False`). NumPy and torch
scalars and arrays become plain numbers and lists, tuples lists, paths strings. Readers of
these files get `None` where a number was not measured, and must accept it.
"""

from __future__ import annotations

import json
import math
from pathlib import PurePath


def json_ready(value):
    """A copy of `value` that strict JSON can hold: NaN and inf become None, NumPy and torch
    scalars and arrays plain numbers and lists, tuples lists, paths strings, dict keys strings;
    other numbers (anything with __float__) floats; anything else unchanged (json.dumps then
    refuses it)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, PurePath):
        return str(value)
    if hasattr(value, "tolist"):  # numpy and torch scalars and arrays
        return json_ready(value.tolist())
    if hasattr(value, "__float__"):
        return json_ready(float(value))
    return value


def dumps(value, **options) -> str:
    """`json.dumps` of `json_ready(value)` with allow_nan=False: always strict JSON (json_ready has
    already converted what a `default=float` would)."""
    return json.dumps(json_ready(value), allow_nan=False, **options)


def _refuse_constant(name):
    raise ValueError(f"not strict JSON: {name} (JSON has no NaN or infinity)")


def loads_strict(text: str):
    """`json.loads` that refuses NaN, Infinity and -Infinity (as strict parsers do)."""
    return json.loads(text, parse_constant=_refuse_constant)
