"""Markdown for reports: the one table helper and the one number format every report uses."""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence


def fmt(x: Any) -> str:
    """A value as table text: 4 significant digits, booleans yes/no, missing as '–'."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, str):
        return x
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x == 0.0 or 0.1 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.3e}"


def table(header: Sequence[Any], rows: Iterable[Sequence[Any]]) -> list[str]:
    """The lines of a markdown table: ``header`` and one line per row; cells that are not
    strings go through :func:`fmt`; a ``|`` inside a cell is escaped."""

    def line(cells: Sequence[Any]) -> str:
        return "| " + " | ".join(fmt(c).replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + " --- |" * len(header)]
    out += [line(r) for r in rows]
    return out
