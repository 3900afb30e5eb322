"""One run of a sweep, as a Dask task: the payload in, one results row out. No rclpy, no Dask.

The payload is plain data (strings, numbers), so that it can travel to a worker on another machine:
the run's own params file goes as text and is written to a temporary file there; the project's
default params files are the worker's own install (the same version as the client's).
"""

from __future__ import annotations

import os
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Mapping

import numpy as np

#: Columns of the flattened metrics, in results.csv order (docs/sweep.md describes each).
METRIC_COLUMNS = (
    "max_final_abs_error_rad",  # max over joints of |e(t_end)|
    "max_transport_error_rad",  # max over joints and t >= t_grasp of |e|
    "max_approach_error_rad",  # max over joints and t < t_grasp of |e|
    "rms_error_rad",  # RMS over joints and time of e
    "min_friction_margin_N",  # min over grasped rows (empty: never grasped)
    "grasp_held",  # grasped at t_end and no slip/release event
    "slip_events",  # number of slip + release events
    "first_slip_t_s",  # time of the first slip/release (empty: none)
    "load_dropped",  # a release event happened (slip_policy release)
    "load_drop_t_s",  # its time (empty: none)
    "final_F1_N",
    "final_F2_N",  # contact normal forces at t_end
    "max_abs_torque_N_m",  # max over joints and time of |u|
    # chatter (dualarm_engine.metrics.chatter_metrics, flattened over the joints):
    "max_torque_step_N_m",  # max of max_abs_torque_step_Nm: max |u(k+1) - u(k)|
    "max_torque_step_checked_N_m",  # max of max_abs_torque_step_checked_Nm
    "torque_tv_N_m_per_s",  # sum of torque_total_variation_Nm_per_s
    "max_sign_reversal_fraction",  # max of torque_sign_reversal_fraction
    "limit_cycle",  # the limit-cycle flag
    "max_grasp_mismatch_m",
    "load_drop_m",  # the load's sag below its first grasped height (mujoco; 0 in planar models)
    # grip-force control (base.grip on; empty otherwise), dualarm_engine.metrics.grip_metrics:
    "squeeze_rel_rms_error",  # RMS of (squeeze - F_des) / F_des from t_grasp + 0.3 s
    "shear_rms_N",  # RMS of the internal shear from t_grasp + 0.3 s
    "max_abs_grip_torque_N_m",
)


def flat_metrics(series: Mapping[str, np.ndarray], events, task) -> dict[str, Any]:
    """The metric columns of one run from its time series and events (run_metrics, flattened)."""
    from dualarm_engine.metrics import run_metrics
    from dualarm_engine.timeseries import joint_columns

    m = run_metrics(series, events, task)
    e = np.column_stack([series[c] for c in joint_columns("e")])
    releases = [ev for ev in events if ev.get("kind") == "release"]
    grip = m.get("grip") or {}

    def mx(vals):
        vals = [v for v in vals if v is not None]
        return float(max(vals)) if vals else None

    return {
        "max_final_abs_error_rad": mx(m["final_abs_error_rad"]),
        "max_transport_error_rad": mx(m["max_abs_error_rad"]["transport"]),
        "max_approach_error_rad": mx(m["max_abs_error_rad"]["approach"]),
        "rms_error_rad": float(np.sqrt(np.mean(e * e))),
        "min_friction_margin_N": m["min_friction_margin_N"],
        "grasp_held": bool(m["grasp_held"]),
        "slip_events": int(m["slip_events"]),
        "first_slip_t_s": m["first_slip_t_s"],
        "load_dropped": bool(releases),
        "load_drop_t_s": float(releases[0]["t_s"]) if releases else None,
        "final_F1_N": m["final_forces_N"]["F1"],
        "final_F2_N": m["final_forces_N"]["F2"],
        "max_abs_torque_N_m": mx(m["max_abs_torque_Nm"]),
        "max_torque_step_N_m": mx(m["max_abs_torque_step_Nm"]),
        "max_torque_step_checked_N_m": mx(m["max_abs_torque_step_checked_Nm"]),
        "torque_tv_N_m_per_s": float(sum(m["torque_total_variation_Nm_per_s"])),
        "max_sign_reversal_fraction": mx(m["torque_sign_reversal_fraction"]),
        "limit_cycle": bool(m["limit_cycle"]),
        "max_grasp_mismatch_m": float(m["max_grasp_mismatch_m"]),
        "load_drop_m": float(m.get("load_drop_m", 0.0)),
        "squeeze_rel_rms_error": grip.get("squeeze_rel_rms_error"),
        "shear_rms_N": grip.get("shear_rms_N"),
        "max_abs_grip_torque_N_m": mx(grip.get("max_abs_grip_torque_Nm") or []),
    }


def run_payload(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep run in this process. Never raises for a failing run: the row has its error.

    payload: {"run_id", "values" {axis: value}, "params_text" (the run's params file), "scenario",
    "extra_files" [(name, text)], "plant", "controller", "t_end", "grip" (bool, optional)}.
    """
    from dualarm_msgs_util.params import check_files
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
    from dualarm_engine.schemas import graph_schemas

    row: dict[str, Any] = {"run_id": payload["run_id"], **payload["values"]}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with tempfile.TemporaryDirectory(prefix="dualarm-sweep-") as tmp:
            tmp = Path(tmp)
            scenario = payload["scenario"]
            if isinstance(scenario, (list, tuple)):  # (file name, text): a scenario file
                sc = tmp / "scenario" / scenario[0]
                sc.parent.mkdir()
                sc.write_text(scenario[1])
                scenario = str(sc)
            extra = []
            for i, (name, text) in enumerate(payload.get("extra_files", ())):
                f = tmp / f"extra{i}" / name
                f.parent.mkdir()
                f.write_text(text)
                extra.append(f)
            own = tmp / f"{payload['run_id']}.yaml"
            own.write_text(payload["params_text"])
            files = default_param_files(scenario, payload["plant"]) + extra + [own]
            check_files(files, graph_schemas())
            grip = bool(payload.get("grip", False))
            comp = Components.from_files(
                files,
                node_overrides(
                    payload["plant"], payload["controller"], payload.get("t_end"), grip=grip
                ),
                grip=grip,
            )
            res = run_inprocess(comp)  # checks the trajectory first (TrajectoryError)
        row.update(flat_metrics(res.series, res.events, comp.task))
        row["status"] = "ok"
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - a failing run is a row with its error, the sweep goes on
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]
        row["traceback"] = traceback.format_exc()
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0
    row["worker_pid"] = os.getpid()
    return row
