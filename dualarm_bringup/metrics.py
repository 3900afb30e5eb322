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
from .timeseries import joint_columns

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


def run_metrics(
    series: Mapping[str, np.ndarray], events: Sequence[Mapping], task: TaskParams
) -> dict:
    """Metrics of one controller's run. Approach = rows with t < t_grasp, transport = t >=
    t_grasp."""
    t = series["t_s"]
    e = np.column_stack([series[c] for c in joint_columns("e")])
    u = np.column_stack([series[c] for c in joint_columns("u")])
    approach = t < task.t_grasp - 0.5 * task.dt
    transport = ~approach
    grasped = series["grasped"] > 0.5
    margin = series["friction_margin_N"][grasped]
    margin = margin[np.isfinite(margin)]
    mismatch = np.hypot(series["mismatch_x_m"], series["mismatch_y_m"])[grasped]
    slips = [ev for ev in events if ev.get("kind") in SLIP_KINDS]
    drops = [ev for ev in events if ev.get("kind") in DROP_KINDS]
    z = series["load_z_m"] if "load_z_m" in series else np.zeros(len(t))
    z_grasped = z[transport]
    load_drop = float(max(0.0, z_grasped[0] - z_grasped.min())) if len(z_grasped) else 0.0
    absmax = lambda a: np.abs(a).max(axis=0).tolist() if len(a) else [None] * 4  # noqa: E731
    return {
        "final_abs_error_rad": np.abs(e[-1]).tolist(),
        "max_abs_error_rad": {"approach": absmax(e[approach]), "transport": absmax(e[transport])},
        "rms_error_rad": np.sqrt(np.mean(e * e, axis=0)).tolist(),
        "final_forces_N": {k: float(series[f"{k}_N"][-1]) for k in ("F1", "F2", "Fs1y", "Fs2y")},
        "min_friction_margin_N": _finite_or_none(margin.min()) if len(margin) else None,
        "grasp_held": bool(grasped[-1]) and not slips and not drops,
        "slip_events": len(slips),
        "first_slip_t_s": float(slips[0]["t_s"]) if slips else None,
        "max_abs_torque_Nm": np.abs(u).max(axis=0).tolist(),
        "max_grasp_mismatch_m": float(mismatch.max()) if len(mismatch) else 0.0,
        "load_drop_m": load_drop,
        "drop_t_s": float(drops[0]["t_s"]) if drops else None,
        "n_rows": int(len(t)),
        **chatter_metrics(series, task),
        **({"grip": grip_metrics(series, task)} if "squeeze_des_N" in series else {}),
    }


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
    t1 = np.asarray(t, dtype=float)[1:]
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
