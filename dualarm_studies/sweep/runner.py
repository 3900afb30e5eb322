"""One run of a sweep, as a Dask task: the payload in, one results row out. No rclpy, no Dask.

The payload is plain data (strings, numbers, dicts of them), so that it can travel to a worker on
another machine: the run's parameters as an override dict, the spec's own params files as text;
the project's default params files are the worker's own install (the same version as the
client's). A worker process parses each file once (by name and content hash) and checks it once;
a run then only resolves its nodes from those documents and its overrides
(``dualarm_engine.config.RunConfig``): no temporary files, no YAML per run.
"""

from __future__ import annotations

import os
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


def run_documents(payload: Mapping[str, Any]) -> tuple:
    """The parsed params files of a payload's run, in dualarm-run's order: the worker's default
    files (``default_param_files(scenario, plant)``: the node files, the plant model's grasp
    file, the scenario), then the spec's ``base.params``. Shipped texts (a scenario file, the
    extra files) are documents named by their file name. Each file is parsed once per process
    (by name and content hash)."""
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_msgs_util.params import document_from_text, load_documents

    scenario = payload["scenario"]
    if isinstance(scenario, (list, tuple)):  # (file name, text): a scenario file
        files: list = default_param_files(Path(scenario[0]), payload["plant"])[:-1]
        files.append(document_from_text(scenario[1], scenario[0]))
    else:
        files = default_param_files(scenario, payload["plant"])
    files += [document_from_text(text, name) for name, text in payload.get("extra_files", ())]
    return load_documents(files, cache=True)


def run_config(payload: Mapping[str, Any]):
    """The :class:`~dualarm_engine.config.RunConfig` of a payload's run: its documents
    (:func:`run_documents`), then its overrides (base.overrides and the axis values), then the
    base options (plant, controller, t_end, grip) as ``dualarm-run`` sets them: what ``dualarm-run
    --params DIR/params/rNNNN.yaml`` gives it."""
    from dualarm_engine.config import RunConfig
    from dualarm_engine.inprocess import node_overrides
    from dualarm_msgs_util.params import merge_overrides

    grip = bool(payload.get("grip", False))
    ov = merge_overrides(
        payload["overrides"],
        node_overrides(payload["plant"], payload["controller"], payload.get("t_end"), grip=grip),
    )
    return RunConfig.from_documents(run_documents(payload), ov, grip)


def run_payload(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one sweep run in this process. Never raises for a failing run: the row has its error.

    payload: {"run_id", "values" {axis: value}, "overrides" {node or "/**": {param: value}},
    "scenario" (a name, or (file name, text)), "extra_files" [(name, text)], "plant",
    "controller", "t_end", "grip" (bool, optional)}.
    """
    from dualarm_engine.inprocess import Components, run_inprocess

    row: dict[str, Any] = {"run_id": payload["run_id"], **payload["values"]}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        comp = Components.from_config(run_config(payload))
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
