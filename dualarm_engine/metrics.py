"""Metrics of a run, computed from its time series and events only (both engines share this).

Schema of ``metrics.json`` (issue 3 item 5)::

    {"scenario", "plant_model", "dt", "t_end", "mg_over_2mu_N", "engine",
     "runs": {"<controller>": {"final_abs_error_rad": [4], "max_abs_error_rad": {"approach": [4],
     "transport": [4]},
                               "rms_error_rad": [4], "final_forces_N": {"F1", "F2", "Fs1y",
                               "Fs2y"},
                               "min_friction_margin_N", "grasp_held", "slip_events",
                               "max_abs_torque_Nm": [4],
                               "max_grasp_mismatch_m", "load_drop_m", "drop_t_s", ...,
                               chatter (issue 9, see chatter_metrics):
                               "max_abs_torque_step_Nm": [4],
                               "max_abs_torque_step_checked_Nm": [4],
                               "torque_total_variation_Nm_per_s": [4],
                               "torque_sign_reversal_fraction": [4], "limit_cycle"}},
     "limit_cycle_criterion": {"max_abs_torque_step_Nm", "skip_start_s", "skip_after_grasp_s"}}

``grasp_held``: grasped at the end with no slip, release or drop event. ``load_drop_m``: the
largest fall of the load below its height at the grasp (m; 0 for the planar models, whose load
stays in the plane); ``drop_t_s``: time of the first ``drop`` event (the mujoco model), else None.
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
DROP_KINDS = ("drop",)

#: The sample-rate limit-cycle criterion (issue 9): after the first ``LIMIT_CYCLE_SKIP_START_S``
#: and outside the ``LIMIT_CYCLE_SKIP_AFTER_GRASP_S`` after t_grasp (the two start transients: the
#: run starts from rest, and the transport reference's acceleration jumps at t_grasp), a run has a
#: limit cycle when abs(u(k+1) - u(k)) exceeds ``LIMIT_CYCLE_MAX_STEP_N_M`` on any joint.
LIMIT_CYCLE_MAX_STEP_N_M = 60.0
LIMIT_CYCLE_SKIP_START_S = 0.010
LIMIT_CYCLE_SKIP_AFTER_GRASP_S = 0.010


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
        self._z = idx.get("load_z_m")  # the load's height (mujoco; 0 in the planar models)
        self.z_first = None  # at the first transport row
        self.z_min = math.inf  # over the transport rows
        self.t_split = task.t_grasp - 0.5 * task.dt  # approach: t < t_grasp, transport: the rest
        self.n = 0
        self.sq = np.zeros(4)
        self.max_u = np.zeros(4)
        self.max_e = {"approach": None, "transport": None}
        self.min_margin = math.inf
        self.max_mismatch = None
        self.last = None
        self.first_t = None
        self.task = task
        # chatter (see chatter_metrics), carried across blocks: the last u and du
        self._prev_u = None
        self._prev_du = None
        self.n_du = 0
        self.max_step = np.zeros(4)
        self.max_step_checked = np.zeros(4)
        self.tv = np.zeros(4)
        self.n_rev = 0
        self.reversals = np.zeros(4)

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
        if (~approach).any():
            z = (
                rows[~approach, self._z]
                if self._z is not None
                else np.zeros(int((~approach).sum()))
            )
            if self.z_first is None:
                self.z_first = float(z[0])
            self.z_min = min(self.z_min, float(z.min()))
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
        self._chatter(rows)
        if self.first_t is None:
            self.first_t = float(rows[0, self._t])
        self.n += len(rows)
        self.last = rows[-1]

    def _chatter(self, rows: np.ndarray) -> None:
        u = rows[:, self._u]
        t = rows[:, self._t]
        if self._prev_u is not None:
            du, t1 = np.diff(np.vstack([self._prev_u, u]), axis=0), t
        else:
            du, t1 = np.diff(u, axis=0), t[1:]
        self._prev_u = u[-1]
        if not len(du):
            return
        adu = np.abs(du)
        self.max_step = np.maximum(self.max_step, adu.max(axis=0))
        checked = _checked_at(t1, self.task)
        if checked.any():
            self.max_step_checked = np.maximum(self.max_step_checked, adu[checked].max(axis=0))
        self.tv = np.cumsum(np.vstack([self.tv, adu]), axis=0)[-1]  # sequential, as by rows
        dd = du if self._prev_du is None else np.vstack([self._prev_du, du])
        rev = (dd[1:] * dd[:-1]) < 0.0
        self.reversals += rev.sum(axis=0)
        self.n_rev += len(rev)
        self.n_du += len(du)
        self._prev_du = du[-1]

    def chatter(self) -> dict:
        """:func:`chatter_metrics` of the rows added (the same definitions, row by row)."""
        zeros = [0.0] * 4
        if not self.n_du:
            return {
                "max_abs_torque_step_Nm": zeros,
                "max_abs_torque_step_checked_Nm": zeros,
                "torque_total_variation_Nm_per_s": zeros,
                "torque_sign_reversal_fraction": zeros,
                "limit_cycle": False,
            }
        span = float(self.last[self._t]) - self.first_t
        return {
            "max_abs_torque_step_Nm": self.max_step.tolist(),
            "max_abs_torque_step_checked_Nm": self.max_step_checked.tolist(),
            "torque_total_variation_Nm_per_s": (self.tv / span).tolist(),
            "torque_sign_reversal_fraction": (self.reversals / self.n_rev).tolist()
            if self.n_rev
            else zeros,
            "limit_cycle": bool(self.max_step_checked.max() > LIMIT_CYCLE_MAX_STEP_N_M),
        }

    def result(self, events: Sequence[Mapping]) -> dict:
        """The metrics dict (see the module docstring) of the rows added."""
        if self.last is None:
            raise ValueError("no rows: a run has at least the row t = 0")
        last = self.last
        slips = [ev for ev in events if ev.get("kind") in SLIP_KINDS]
        drops = [ev for ev in events if ev.get("kind") in DROP_KINDS]
        load_drop = max(0.0, self.z_first - self.z_min) if self.z_first is not None else 0.0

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
            "grasp_held": bool(last[self._g] > 0.5) and not slips and not drops,
            "slip_events": len(slips),
            "first_slip_t_s": float(slips[0]["t_s"]) if slips else None,
            "max_abs_torque_Nm": self.max_u.tolist(),
            "max_grasp_mismatch_m": (
                float(self.max_mismatch) if self.max_mismatch is not None else 0.0
            ),
            "load_drop_m": float(load_drop),
            "drop_t_s": float(drops[0]["t_s"]) if drops else None,
            "n_rows": int(self.n),
            **self.chatter(),
        }


def run_metrics(
    series: Mapping[str, np.ndarray], events: Sequence[Mapping], task: TaskParams
) -> dict:
    """Metrics of one controller's run. Approach = rows with t < t_grasp, transport = t >=
    t_grasp. (:class:`RowMetrics` over the rows of ``series``.)"""
    cols = [c for c in COLUMNS if c in series]
    acc = RowMetrics(task, cols)
    acc.add(np.column_stack([np.asarray(series[c], dtype=float) for c in cols]))
    out = acc.result(events)
    if "squeeze_des_N" in series:  # grip-force control (in-process runs)
        out["grip"] = grip_metrics(series, task)
    return out


def run_metrics_csv(path: str | Path, events: Sequence[Mapping], task: TaskParams) -> dict:
    """:func:`run_metrics` of a time-series CSV, read one row at a time (flat memory)."""
    header, blocks = iter_csv_blocks(path)
    acc = RowMetrics(task, header)
    for block in blocks:
        acc.add(block)
    return acc.result(events)


def limit_cycle_criterion() -> dict:
    """The criterion of the ``limit_cycle`` flag, as ``metrics.json`` records it."""
    return {
        "max_abs_torque_step_Nm": LIMIT_CYCLE_MAX_STEP_N_M,
        "skip_start_s": LIMIT_CYCLE_SKIP_START_S,
        "skip_after_grasp_s": LIMIT_CYCLE_SKIP_AFTER_GRASP_S,
    }


def checked_steps(t: np.ndarray, task: TaskParams) -> np.ndarray:
    """Mask (n - 1,) of the steps u(k) -> u(k+1) the limit-cycle criterion looks at: t_(k+1) after
    the first skip window and outside [t_grasp, t_grasp + skip] (half a period of slack)."""
    return _checked_at(np.asarray(t, dtype=float)[1:], task)


def _checked_at(t1: np.ndarray, task: TaskParams) -> np.ndarray:
    """:func:`checked_steps` of steps ending at times ``t1``."""
    tol = 0.5 * task.dt
    after_start = t1 > LIMIT_CYCLE_SKIP_START_S + tol
    near_grasp = (t1 > task.t_grasp - tol) & (
        t1 < task.t_grasp + LIMIT_CYCLE_SKIP_AFTER_GRASP_S + tol
    )
    return after_start & ~near_grasp


def chatter_metrics(series: Mapping[str, np.ndarray], task: TaskParams) -> dict:
    """Chatter of the applied torque u per joint (N m), from the raw samples (nothing filtered).

    - ``max_abs_torque_step_Nm``: max over k of abs(u(k+1) - u(k)) (N m);
    - ``max_abs_torque_step_checked_Nm``: the same over the steps :func:`checked_steps` keeps;
    - ``torque_total_variation_Nm_per_s``: sum over k of abs(u(k+1) - u(k)), per second of run;
    - ``torque_sign_reversal_fraction``: the share of consecutive steps (du(k), du(k+1)) with
      du(k) du(k+1) < 0 (1.0: the torque changes direction on every sample; a smooth torque with
      the white torque noise of the plant gives about 0.5, so this alone does not flag chatter);
    - ``limit_cycle``: any joint's checked maximum above ``LIMIT_CYCLE_MAX_STEP_N_M``.
    """
    t = np.asarray(series["t_s"], dtype=float)
    u = np.column_stack([series[c] for c in joint_columns("u")])
    du = np.diff(u, axis=0)
    zeros = [0.0] * u.shape[1]
    if len(du) == 0:
        return {
            "max_abs_torque_step_Nm": zeros,
            "max_abs_torque_step_checked_Nm": zeros,
            "torque_total_variation_Nm_per_s": zeros,
            "torque_sign_reversal_fraction": zeros,
            "limit_cycle": False,
        }
    checked = checked_steps(t, task)
    step_checked = np.abs(du[checked]).max(axis=0) if checked.any() else np.zeros(u.shape[1])
    reversals = (du[1:] * du[:-1]) < 0.0
    return {
        "max_abs_torque_step_Nm": np.abs(du).max(axis=0).tolist(),
        "max_abs_torque_step_checked_Nm": step_checked.tolist(),
        "torque_total_variation_Nm_per_s": (np.abs(du).sum(axis=0) / (t[-1] - t[0])).tolist(),
        "torque_sign_reversal_fraction": reversals.mean(axis=0).tolist()
        if len(reversals)
        else zeros,
        "limit_cycle": bool(step_checked.max() > LIMIT_CYCLE_MAX_STEP_N_M),
    }


#: Grip metrics: the squeeze and shear criteria start this long after the grasp engages (s).
GRIP_SETTLE_S = 0.3


def grip_metrics(series: Mapping[str, np.ndarray], task: TaskParams) -> dict:
    """Metrics of grip-force control (docs/results.md, "Grip-force control"), from the true
    contact forces of the time series: squeeze (F1 + F2)/2 against the target ``squeeze_des_N``
    and the internal shear (Fs1y - Fs2y)/2, over the grasped rows from t_grasp + 0.3 s (and the
    shear over every grasped row); the largest grip torque; and the largest step of the applied
    torque u + u_grip over the steps the chatter criterion checks (:func:`checked_steps`)."""
    t = series["t_s"]
    grasped = series["grasped"] > 0.5
    sq = 0.5 * (series["F1_N"] + series["F2_N"])
    sh = 0.5 * (series["Fs1y_N"] - series["Fs2y_N"])
    des = series["squeeze_des_N"]
    late = grasped & (t >= task.t_grasp + GRIP_SETTLE_S - 0.5 * task.dt)
    rms = lambda a: float(np.sqrt(np.mean(a * a))) if len(a) else None  # noqa: E731
    applied = np.column_stack(
        [series[c] + series[g] for c, g in zip(joint_columns("u"), joint_columns("u_grip"))]
    )
    grip = np.column_stack([series[c] for c in joint_columns("u_grip")])
    steps = np.abs(np.diff(applied, axis=0))[checked_steps(t, task)]
    return {
        "squeeze_rel_rms_error": rms((sq[late] - des[late]) / des[late]),
        "squeeze_rel_max_error": float(np.abs((sq[late] - des[late]) / des[late]).max())
        if late.any()
        else None,
        "shear_rms_N": rms(sh[late]),
        "shear_rms_grasped_N": rms(sh[grasped]),
        "final_squeeze_N": float(sq[-1]),
        "final_squeeze_des_N": float(des[-1]),
        "max_abs_grip_torque_Nm": np.abs(grip).max(axis=0).tolist(),
        "max_abs_applied_torque_step_checked_Nm": steps.max(axis=0).tolist()
        if len(steps)
        else None,
    }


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
        "limit_cycle_criterion": limit_cycle_criterion(),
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
