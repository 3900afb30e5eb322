"""``DIR/summary.md`` of a sweep, with its PNGs: held fraction overall and per axis bin, the
distributions of the minimum friction margin and of the final error, the worst runs with their
parameters, and each metric against each axis. Reads only DIR/results.csv and DIR/sweep.json."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from dualarm_reporting.markdown import fmt, table
from dualarm_reporting.sweep_figures import (
    distributions_figure,
    held_fraction_figure,
    scatter_figure,
)

from .results import ResultsStore, columns

#: Metrics plotted against every axis.
SCATTER_METRICS = (
    "min_friction_margin_N",
    "max_final_abs_error_rad",
    "max_transport_error_rad",
    "max_abs_torque_N_m",
    "torque_tv_N_m_per_s",
)
N_BINS = 5
N_WORST = 10


def _numbers(rows, key) -> np.ndarray:
    return np.array([math.nan if r.get(key) is None else float(r[key]) for r in rows], dtype=float)


def axis_bins(values: Sequence[Any], n_bins: int = N_BINS) -> tuple[list[str], np.ndarray]:
    """Bin labels and each value's bin index: one bin per distinct value when there are few,
    else ``n_bins`` equal-width bins."""
    distinct = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    if len(distinct) <= n_bins or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct
    ):
        idx = np.array([distinct.index(v) for v in values])
        return [f"{v:g}" if isinstance(v, float) else str(v) for v in distinct], idx
    x = np.asarray(values, dtype=float)
    edges = np.linspace(x.min(), x.max(), n_bins + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
    return [
        f"[{edges[i]:.4g}, {edges[i + 1]:.4g}{']' if i == n_bins - 1 else ')'}"
        for i in range(n_bins)
    ], idx


def _axis_value(v) -> str:
    """An axis value as the bins label it."""
    return f"{v:g}" if isinstance(v, float) else fmt(v)


def build_summary(out: str | Path) -> Path:
    """Write DIR/summary.md and DIR/figures/*.png from DIR/results.csv; returns summary.md."""
    out = Path(out)
    meta = json.loads((out / "sweep.json").read_text())
    axes = list(meta["axes"])
    rows = sorted(
        ResultsStore(out / "results.csv", columns(axes), meta.get("axis_kinds")).rows(),
        key=lambda r: r["run_id"],
    )
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    lines = _head_lines(meta, rows, ok, failed)
    if ok:
        held = np.array([bool(r["grasp_held"]) for r in ok])
        lines += _held_fraction_section(ok, held, axes, figdir)
        lines += _distribution_section(ok, figdir)
        lines += _worst_runs_sections(ok, axes)
        lines += _scatter_section(ok, held, axes, figdir)
    lines += _failed_section(failed)
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _head_lines(meta: dict, rows: list, ok: list, failed: list) -> list[str]:
    """Title, what ran, and how many runs held their grasp."""
    lines = [
        f"# Sweep summary: {Path(meta['spec']).name}",
        "",
        f"{meta['plant']} plant, {meta['controller']} controller, "
        f"scenario {Path(meta['scenario']).stem}; "
        f"{len(rows)} of {meta['runs']} runs finished: {len(ok)} ok, {len(failed)} failed. "
        f"Raw table: [results.csv](results.csv); each run's params file: `params/<run_id>.yaml`.",
        "",
    ]
    if ok:
        held = np.array([bool(r["grasp_held"]) for r in ok])
        lines += [
            f"**Grasp held in {held.sum()} of {len(ok)} runs ({100.0 * held.mean():.1f} %).** "
            "Held: grasped at t_end with no slip or release event on the way.",
            "",
        ]
    return lines


def _held_fraction_section(ok: list, held: np.ndarray, axes: list, figdir: Path) -> list[str]:
    """The held fraction per bin of every axis: one line per axis and the bar figure."""
    lines = [
        "## Held fraction per axis bin",
        "",
        "![held fraction](figures/held_fraction.png)",
        "",
    ]
    bins = []
    for key in axes:
        labels, idx = axis_bins([r[key] for r in ok])
        frac = [held[idx == i].mean() if np.any(idx == i) else np.nan for i in range(len(labels))]
        cnt = [int(np.sum(idx == i)) for i in range(len(labels))]
        bins.append((key, labels, frac, cnt))
        lines.append(
            f"- `{key}`: "
            + ", ".join(
                f"{lab}: {f * 100:.0f} % of {c}" if c else f"{lab}: –"
                for lab, f, c in zip(labels, frac, cnt)
            )
        )
    lines.append("")
    held_fraction_figure(figdir / "held_fraction.png", bins)
    return lines


def _distribution_section(ok: list, figdir: Path) -> list[str]:
    """Minimum, median and maximum of the margin and of the final error, and their histograms."""
    lines, panels = [], []
    for key, unit in (("min_friction_margin_N", "N"), ("max_final_abs_error_rad", "rad")):
        v = _numbers(ok, key)
        v = v[np.isfinite(v)]
        panels.append((key, unit, v))
        if not len(v):
            continue
        line = (
            f"- `{key}`: min {fmt(v.min(), unit)}, median {fmt(np.median(v), unit)}, "
            f"max {fmt(v.max(), unit)} {unit}"
        )
        if key == "min_friction_margin_N":
            line += f"; negative (the grasp cannot hold) in {int(np.sum(v < 0))} runs"
        lines.append(line)
    distributions_figure(figdir / "distributions.png", panels)
    return lines + ["", "![distributions](figures/distributions.png)", ""]


def _worst_runs_sections(ok: list, axes: list) -> list[str]:
    """The runs of the smallest minimum friction margin and of the largest final error, with
    their axis values."""
    margin = _numbers(ok, "min_friction_margin_N")
    by_margin = np.argsort(np.where(np.isfinite(margin), margin, np.inf))[:N_WORST]
    err = _numbers(ok, "max_final_abs_error_rad")
    by_error = np.argsort(-np.where(np.isfinite(err), err, -np.inf))[:N_WORST]
    head = ["run"] + [f"`{a}`" for a in axes]

    def values(r: dict) -> list:
        return [r["run_id"]] + [_axis_value(r[a]) for a in axes]

    lines = ["## Worst runs (smallest minimum friction margin)", ""]
    lines += table(
        head + ["min margin N", "max final error rad", "held", "first slip s"],
        [
            values(r)
            + [
                fmt(r["min_friction_margin_N"], "N"),
                fmt(r["max_final_abs_error_rad"], "rad"),
                r["grasp_held"],
                r["first_slip_t_s"],
            ]
            for r in (ok[int(i)] for i in by_margin)
        ],
    )
    lines += ["", "## Worst runs (largest final error)", ""]
    lines += table(
        head + ["max final error rad", "min margin N", "held"],
        [
            values(r)
            + [
                fmt(r["max_final_abs_error_rad"], "rad"),
                fmt(r["min_friction_margin_N"], "N"),
                r["grasp_held"],
            ]
            for r in (ok[int(i)] for i in by_error)
        ],
    )
    return lines + [""]


def _scatter_section(ok: list, held: np.ndarray, axes: list, figdir: Path) -> list[str]:
    """Each metric of :data:`SCATTER_METRICS` against each axis, a figure per metric."""
    cols = []
    for a in axes:
        xs = [r[a] for r in ok]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs):
            cols.append((a, np.asarray(xs, dtype=float), None))
        else:
            labels, x = axis_bins(xs)
            cols.append((a, x, labels))
    lines = ["## Metrics against axes", ""]
    for key in SCATTER_METRICS:
        scatter_figure(figdir / f"scatter_{key}.png", key, _numbers(ok, key), cols, held)
        lines += [f"![{key}](figures/scatter_{key}.png)", ""]
    return lines + ["Green: grasp held; red: not held.", ""]


def _failed_section(failed: list) -> list[str]:
    """The runs that did not finish, with their errors."""
    if not failed:
        return []
    lines = ["## Failed runs", ""]
    lines += table(
        ("run", "status", "error"), [(r["run_id"], r["status"], str(r["error"])) for r in failed]
    )
    return lines + [""]
