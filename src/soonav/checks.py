"""Type checks for values read from input files: each returns the value or raises a located DataError.

JSON has no schema, and Python's ``float("1.5")``, ``bool("no")`` and ``str([1])`` would turn a
wrong type into a silently wrong value; the readers use these instead.
"""

from __future__ import annotations

import math
import sys

from soonav.errors import DataError


def is_number(value: object) -> bool:
    """An int or float (a bool is not a number here)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def number(value: object, file: str | None, item: object, field: str) -> float:
    """A finite number."""
    if not is_number(value):
        raise DataError(f"expected a number, not {_shown(value)}", file=file, item=item, field=field)
    out = float(value)  # type: ignore[arg-type]
    if not math.isfinite(out):
        raise DataError(f"expected a finite number, not {out}", file=file, item=item, field=field)
    return out


def text(value: object, file: str | None, item: object, field: str, empty: bool = True) -> str:
    """A string (non-empty unless ``empty``)."""
    if not isinstance(value, str) or (not empty and not value):
        kind = "a string" if empty else "a non-empty string"
        raise DataError(f"expected {kind}, not {_shown(value)}", file=file, item=item, field=field)
    return value


def identifier(value: object, file: str | None, item: object, field: str) -> int | str:
    """An id: an integer or a non-empty string."""
    if isinstance(value, bool) or not isinstance(value, int | str) or value == "":
        raise DataError(f"expected an integer or a string id, not {_shown(value)}", file=file, item=item, field=field)
    return value


def viewpoints(value: object, file: str | None, item: object, field: str) -> tuple[str, ...]:
    """A non-empty list of viewpoint ids (strings)."""
    if not isinstance(value, list) or not value:
        raise DataError("expected a non-empty list of viewpoint ids", file=file, item=item, field=field)
    bad = next((v for v in value if not isinstance(v, str) or not v), None)
    if bad is not None:
        raise DataError(f"expected viewpoint ids (strings), not {_shown(bad)}", file=file, item=item, field=field)
    return tuple(sys.intern(v) for v in value)  # one string per viewpoint id, however many paths name it


def _shown(value: object) -> str:
    """A short description of a wrong value for an error message."""
    shown = repr(value)
    return f"{type(value).__name__} {shown if len(shown) <= 40 else shown[:37] + '...'}"
