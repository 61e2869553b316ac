"""Plain-text and markdown tables of metric rows."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

PERCENT = {"OSR", "SR", "SPL", "SFPL", "det_SR"}


def format_value(name: str, value: object) -> str:
    """Rates as percentages with 2 decimals, distances with 2 decimals, counts as integers."""
    if isinstance(value, str):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if name in PERCENT:
        return f"{100.0 * float(value):.2f}"
    return f"{float(value):.2f}"


def format_table(rows: Sequence[Mapping[str, object]], columns: Sequence[str], markdown: bool = False) -> str:
    """Align rows (dicts) under the given columns; rates print as percentages."""
    cells = [[format_value(c, row.get(c)) for c in columns] for row in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]
    if markdown:
        head = "| " + " | ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)) + " |"
        rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
        body = ["| " + " | ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) + " |" for r in cells]
        return "\n".join([head, rule, *body])
    head = "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(columns, widths, strict=True)))
    body = [
        "  ".join(v.rjust(w) if i else v.ljust(w) for i, (v, w) in enumerate(zip(r, widths, strict=True)))
        for r in cells
    ]
    return "\n".join([head, "-" * len(head), *body])
