"""Metrics of a run, computed from its time series and events only (both engines share this).

Schema of ``metrics.json`` (issue 3 item 5)::

    {"scenario", "plant_model", "dt", "t_end", "mg_over_2mu_N", "engine",
     "runs": {"<controller>": {"final_abs_error_rad": [4], "max_abs_error_rad": {"approach": [4],
     "transport": [4]},
                               "rms_error_rad": [4], "final_forces_N": {"F1", "F2", "Fs1y",
                               "Fs2y"},
                               "min_friction_margin_N", "grasp_held", "slip_events",
                               "max_abs_torque_Nm": [4],
                               "max_grasp_mismatch_m", ...}}}
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams
from .timeseries import COLUMNS, iter_csv_blocks, joint_columns

SLIP_KINDS = ("slip", "release")


def _finite_or_none(x: float):
    return float(x) if math.isfinite(x) else None


class RowMetrics:
    """The metrics of one run, accumulated row by row (memory independent of the run's length):
    the in-process series, the ROS run's streamed CSV and any CSV give the same numbers to the last
    bit. ``columns``: the column names of the rows :meth:`add` gets (default: the CSV's)."""

    def __init__(self, task: TaskParams, columns: Sequence[str] = COLUMNS):
        idx = {c: i for i, c in enumerate(columns)}
        self._t, self._g = idx["t_s"], idx["grasped"]
        self._e = [idx[c] for c in joint_columns("e")]
        self._u = [idx[c] for c in joint_columns("u")]
        self._m = idx["friction_margin_N"]
        self._mm = (idx["mismatch_x_m"], idx["mismatch_y_m"])
        self._f = {k: idx[f"{k}_N"] for k in ("F1", "F2", "Fs1y", "Fs2y")}
        self.t_split = task.t_grasp - 0.5 * task.dt  # approach: t < t_grasp, transport: the rest
        self.n = 0
        self.sq = np.zeros(4)
        self.max_u = np.zeros(4)
        self.max_e = {"approach": None, "transport": None}
        self.min_margin = math.inf
        self.max_mismatch = None
        self.last = None

    def add(self, rows) -> None:
        """Add rows: a (n, n_columns) array (or one row). Sums run row by row (``cumsum`` is
        sequential), so blocks of any size give the same bits."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim == 1:
            rows = rows[None, :]
        if not len(rows):
            return
        e = rows[:, self._e]
        abs_e = np.abs(e)
        approach = rows[:, self._t] < self.t_split
        for phase, sel in (("approach", approach), ("transport", ~approach)):
            if sel.any():
                m = abs_e[sel].max(axis=0)  # NaN propagates, as in a max over the whole run
                old = self.max_e[phase]
                self.max_e[phase] = m if old is None else np.maximum(old, m)
        self.sq = np.cumsum(np.vstack([self.sq, e * e]), axis=0)[-1]
        self.max_u = np.maximum(self.max_u, np.abs(rows[:, self._u]).max(axis=0))
        grasped = rows[:, self._g] > 0.5
        if grasped.any():
            margin = rows[grasped, self._m]
            margin = margin[np.isfinite(margin)]
            if len(margin):
                self.min_margin = min(self.min_margin, float(margin.min()))
            mm = np.hypot(rows[grasped, self._mm[0]], rows[grasped, self._mm[1]]).max()
            self.max_mismatch = (
                mm if self.max_mismatch is None else np.maximum(self.max_mismatch, mm)
            )
        self.n += len(rows)
        self.last = rows[-1]

    def result(self, events: Sequence[Mapping]) -> dict:
        """The metrics dict (see the module docstring) of the rows added."""
        if self.last is None:
            raise ValueError("no rows: a run has at least the row t = 0")
        last = self.last
        slips = [ev for ev in events if ev.get("kind") in SLIP_KINDS]

        def lst(a):
            return a.tolist() if a is not None else [None] * 4

        return {
            "final_abs_error_rad": np.abs(last[self._e]).tolist(),
            "max_abs_error_rad": {p: lst(self.max_e[p]) for p in ("approach", "transport")},
            "rms_error_rad": np.sqrt(self.sq / self.n).tolist(),
            "final_forces_N": {k: float(last[i]) for k, i in self._f.items()},
            "min_friction_margin_N": (
                _finite_or_none(self.min_margin) if math.isfinite(self.min_margin) else None
            ),
            "grasp_held": bool(last[self._g] > 0.5) and not slips,
            "slip_events": len(slips),
            "first_slip_t_s": float(slips[0]["t_s"]) if slips else None,
            "max_abs_torque_Nm": self.max_u.tolist(),
            "max_grasp_mismatch_m": (
                float(self.max_mismatch) if self.max_mismatch is not None else 0.0
            ),
            "n_rows": int(self.n),
        }


def run_metrics(
    series: Mapping[str, np.ndarray], events: Sequence[Mapping], task: TaskParams
) -> dict:
    """Metrics of one controller's run. Approach = rows with t < t_grasp, transport = t >=
    t_grasp. (:class:`RowMetrics` over the rows of ``series``.)"""
    cols = [c for c in COLUMNS if c in series]
    acc = RowMetrics(task, cols)
    acc.add(np.column_stack([np.asarray(series[c], dtype=float) for c in cols]))
    return acc.result(events)


def run_metrics_csv(path: str | Path, events: Sequence[Mapping], task: TaskParams) -> dict:
    """:func:`run_metrics` of a time-series CSV, read one row at a time (flat memory)."""
    header, blocks = iter_csv_blocks(path)
    acc = RowMetrics(task, header)
    for block in blocks:
        acc.add(block)
    return acc.result(events)


def build_metrics(
    runs: Mapping[str, dict],
    *,
    scenario: str,
    plant_model: str,
    engine: str,
    robot: RobotParams,
    task: TaskParams,
    extra: Mapping | None = None,
) -> dict:
    """The whole ``metrics.json`` document for one plant model."""
    doc = {
        "scenario": scenario,
        "plant_model": plant_model,
        "engine": engine,
        "dt": task.dt,
        "t_end": task.t_end,
        "mg_over_2mu_N": robot.min_grip_force_N,
        "runs": dict(runs),
    }
    if extra:
        doc.update(extra)
    return doc


def write_metrics(doc: Mapping, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def compare_metrics(a: Mapping, b: Mapping, tol: float = 1e-12, path: str = "") -> list[str]:
    """Differences between two metrics documents larger than ``tol`` (absolute), as readable lines.
    Keys that name the engine are ignored."""
    out: list[str] = []
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for k in sorted(set(a) | set(b)):
            if k == "engine":
                continue
            if k not in a or k not in b:
                out.append(f"{path}{k}: only in {'first' if k in a else 'second'}")
                continue
            out.extend(compare_metrics(a[k], b[k], tol, f"{path}{k}."))
    elif isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path[:-1]}: lengths {len(a)} != {len(b)}"]
        for i, (x, y) in enumerate(zip(a, b)):
            out.extend(compare_metrics(x, y, tol, f"{path}{i}."))
    elif (
        isinstance(a, bool) or isinstance(b, bool) or a is None or b is None or isinstance(a, str)
    ):
        if a != b:
            out.append(f"{path[:-1]}: {a!r} != {b!r}")
    else:
        if not abs(float(a) - float(b)) <= tol:
            out.append(f"{path[:-1]}: {a!r} != {b!r} (diff {abs(float(a) - float(b)):.3g})")
    return out
