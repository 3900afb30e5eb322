"""Issue 9 item 1: the chatter metrics of ``metrics.json`` (``max_abs_torque_step_Nm``,
``torque_total_variation_Nm_per_s``, ``torque_sign_reversal_fraction``, ``limit_cycle``) against an
independent computation from the time-series CSV, and against series whose chatter is known in
closed form."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import TaskParams
from dualarm_engine.metrics import chatter_metrics, limit_cycle_criterion

BIN = Path(sys.executable).parent


def _task(dt: float, t_end: float, t_grasp: float = 2.0) -> TaskParams:
    import dataclasses

    return dataclasses.replace(TaskParams.default(), dt=dt, t_end=t_end, t_grasp=t_grasp)


def _series(t: np.ndarray, u_of_joint) -> dict:
    return {"t_s": t, **{f"u_{j}": u_of_joint(i, t) for i, j in enumerate(JOINT_NAMES)}}


def test_alternating_torque_is_a_limit_cycle_in_closed_form():
    """u(k) = A_j (-1)^k: every step is 2 A_j, total variation 2 A_j per sample, and every pair
    of steps reverses."""
    dt, n = 0.001, 401
    t = np.arange(n) * dt
    amp = np.array([10.0, 31.0, 0.5, 100.0])
    m = chatter_metrics(
        _series(t, lambda i, t: amp[i] * (-1.0) ** np.arange(len(t))), _task(dt, 0.4)
    )
    np.testing.assert_allclose(m["max_abs_torque_step_Nm"], 2 * amp, rtol=1e-15)
    np.testing.assert_allclose(m["max_abs_torque_step_checked_Nm"], 2 * amp, rtol=1e-15)
    np.testing.assert_allclose(m["torque_total_variation_Nm_per_s"], 2 * amp / dt, rtol=1e-12)
    assert m["torque_sign_reversal_fraction"] == [1.0] * 4
    assert m["limit_cycle"] is True  # 2 x 31 = 62 N m > 60 N m on arm1_joint2


def test_smooth_ramp_has_no_reversal_and_total_variation_equal_to_its_rise():
    dt = 0.0005
    t = np.arange(2001) * dt
    m = chatter_metrics(_series(t, lambda i, t: (i + 1) * 50.0 * t), _task(dt, 1.0))
    np.testing.assert_allclose(
        m["max_abs_torque_step_Nm"], [(i + 1) * 50.0 * dt for i in range(4)]
    )
    np.testing.assert_allclose(m["torque_total_variation_Nm_per_s"], [50.0, 100.0, 150.0, 200.0])
    assert m["torque_sign_reversal_fraction"] == [0.0] * 4
    assert m["limit_cycle"] is False


def test_start_and_grasp_transients_are_outside_the_criterion():
    """500 N m jumps at 5 ms, at t_grasp and at t_grasp + 5 ms do not count; one at 30 ms does."""
    dt = 0.001
    t = np.arange(2101) * dt
    tg = 2.0

    def u(jumps):
        return lambda i, t: sum(500.0 * (t >= tj - dt / 2) for tj in jumps) + 0.0 * t

    quiet = chatter_metrics(_series(t, u([0.005, tg, tg + 0.005])), _task(dt, 2.1, tg))
    assert quiet["max_abs_torque_step_Nm"] == [500.0] * 4
    assert quiet["max_abs_torque_step_checked_Nm"] == [0.0] * 4
    assert quiet["limit_cycle"] is False
    loud = chatter_metrics(_series(t, u([0.030])), _task(dt, 2.1, tg))
    assert loud["max_abs_torque_step_checked_Nm"] == [500.0] * 4 and loud["limit_cycle"] is True
    edge = chatter_metrics(_series(t, u([tg + 0.011])), _task(dt, 2.1, tg))
    assert edge["limit_cycle"] is True  # the window is 10 ms after t_grasp, no more


def _independent(csv_path: Path, dt: float, t_grasp: float) -> dict:
    """The chatter metrics from the CSV, read with the csv module, in plain Python floats."""
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = [float(r["t_s"]) for r in rows]
    out: dict = {"step": [], "checked": [], "tv": [], "rev": []}
    for j in JOINT_NAMES:
        u = [float(r[f"u_{j}"]) for r in rows]
        du = [b - a for a, b in zip(u, u[1:])]
        kept = [
            abs(d)
            for d, t1 in zip(du, t[1:])
            if t1 > 0.010 + dt / 2 and not (t_grasp - dt / 2 < t1 < t_grasp + 0.010 + dt / 2)
        ]
        out["step"].append(max(abs(d) for d in du))
        out["checked"].append(max(kept))
        out["tv"].append(sum(abs(d) for d in du) / (t[-1] - t[0]))
        out["rev"].append(sum(1 for a, b in zip(du, du[1:]) if a * b < 0) / (len(du) - 1))
    out["limit_cycle"] = max(out["checked"]) > 60.0
    return out


@pytest.mark.parametrize(
    "scenario,expect_cycle", [("paper_gains_1ms", True), ("paper_1khz", False)]
)
def test_metrics_json_matches_the_csv(tmp_path, scenario, expect_cycle):
    """``dualarm-run`` past the grasp: the paper's gains at 1 ms (a limit cycle) and the 1 kHz
    tuning (none); every chatter number of metrics.json equals the CSV's recomputation."""
    args = ["--engine", "inprocess", "--plant", "paper", "--controller", "both", "--t-end", "2.05"]
    if scenario == "paper_gains_1ms":
        dt_file = tmp_path / "dt.yaml"
        dt_file.write_text("/**:\n  ros__parameters:\n    dt_s: 0.001\n")
        args += ["--params", str(dt_file)]
    else:
        args += ["--scenario", scenario]
    out = tmp_path / "run"
    r = subprocess.run(
        [str(BIN / "dualarm-run"), *args, "--out", str(out), "--no-report", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["limit_cycle_criterion"] == limit_cycle_criterion()
    assert doc["limit_cycle_criterion"]["max_abs_torque_step_Nm"] == 60.0
    for c in ("pi_pd", "pd"):
        m = doc["runs"][c]
        ref = _independent(out / f"timeseries_{c}.csv", doc["dt"], 2.0)
        np.testing.assert_allclose(m["max_abs_torque_step_Nm"], ref["step"], rtol=1e-12)
        np.testing.assert_allclose(m["max_abs_torque_step_checked_Nm"], ref["checked"], rtol=1e-12)
        np.testing.assert_allclose(m["torque_total_variation_Nm_per_s"], ref["tv"], rtol=1e-9)
        np.testing.assert_allclose(m["torque_sign_reversal_fraction"], ref["rev"], rtol=1e-12)
        assert m["limit_cycle"] is ref["limit_cycle"] is expect_cycle
        if expect_cycle:
            assert min(ref["rev"]) > 0.9  # the torque reverses on nearly every sample
