"""Markdown for reports: the one table helper and the one number format every report uses.

Numbers are shown to 4 significant digits, and to what the model resolves: a value whose
magnitude is below the :data:`RESOLUTION` of its unit shows as 0. The model computes in float64
with forces of tens of newtons and torques of hundreds of newton metres, so its sums carry
round-off of about 1e-14 of those (a friction margin of exactly zero comes out as -3.6e-15 N); a
nanonewton, a nano-newton-metre, a nanometre or a nanoradian is far below anything the model or a
sensor resolves and far above that round-off. The files the reports read (``metrics.json``) keep
every value unrounded.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

#: What the model resolves, per unit: a value whose magnitude is below shows as 0.
RESOLUTION = {
    "N": 1e-9,
    "N m": 1e-9,
    "N m/s": 1e-9,
    "m": 1e-9,
    "m/s": 1e-9,
    "rad": 1e-9,
    "rad/s": 1e-9,
}

#: Column alignment of :func:`table`: left, right, centre.
_RULES = {"l": ":---", "r": "---:", "c": ":---:", "-": "---"}


def fmt(x: Any, unit: str | None = None) -> str:
    """A value as table text: 4 significant digits, booleans yes/no, missing as '–'; a number in
    ``unit`` whose magnitude is below that unit's :data:`RESOLUTION` as 0."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, str):
        return x
    try:
        x = float(x)
    except (TypeError, ValueError):  # a count per reason (dict), a list: as Python writes it
        return str(x)
    if not math.isfinite(x):
        return str(x)
    if abs(x) < RESOLUTION.get(unit, 0.0):
        return "0"
    if x == 0.0 or 0.1 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.3e}"


def load_drop(run: Mapping, unit: str = "") -> str:
    """The load's fall of a run's metrics: when it left the grasp (a ``drop`` event,
    ``drop_t_s``) 'dropped at t = 2.32 s', else its drop below the grasp height
    (``load_drop_m``) followed by ``unit`` (e.g. ' m')."""
    t = run.get("drop_t_s")
    if t is not None:
        return f"dropped at t = {fmt(t)} s"
    drop = run.get("load_drop_m")
    return fmt(drop, "m") + (unit if drop is not None else "")


def table(
    header: Sequence[Any], rows: Iterable[Sequence[Any]], align: str | None = None
) -> list[str]:
    """The lines of a markdown table: ``header`` and one line per row; cells that are not
    strings go through :func:`fmt`; a ``|`` inside a cell is escaped. ``align``: one letter per
    column, ``l``, ``r``, ``c`` or ``-`` (the default)."""

    def line(cells: Sequence[Any]) -> str:
        return "| " + " | ".join(fmt(c).replace("|", "\\|") for c in cells) + " |"

    rules = [_RULES[a] for a in (align or "-" * len(header))]
    if len(rules) != len(header):
        raise ValueError(f"align {align!r}: one letter per column ({len(header)})")
    out = [line(header), "| " + " | ".join(rules) + " |"]
    out += [line(r) for r in rows]
    return out
