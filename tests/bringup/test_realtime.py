"""Realtime timing mode of the plant node, through the real ROS graph (separate processes).

On the 2-core machine the separate-process graph cannot answer within a 1 ms period (see
docs/results.md), so these runs use ``real_time_factor`` 0.25: a 4 ms wall period per 1 ms step.
The
watchdog limit is 50 periods (200 ms): long enough for the scheduling stalls of a non-real-time OS,
short enough to catch a controller that stops answering.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from dualarm_msgs_util.names import CONTROLLER_NODES, JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_engine.inprocess import node_overrides
from dualarm_engine.metrics import run_metrics
from dualarm_msgs_util.robot import TaskParams
from dualarm_bringup.orchestrator import run_ros_graph

pytestmark = pytest.mark.ros

RTF = 0.25


def _overrides(t_end=None, **plant):
    ov = node_overrides("paper", "pi_pd", t_end)
    ov.setdefault("plant", {}).update({"real_time_factor": RTF, "watchdog_periods": 50, **plant})
    return ov


def test_realtime_paper_run_completes_with_the_watchdog_quiet(tmp_path, ros_domain):
    files = default_param_files("paper_1khz")  # realtime at 1 kHz: the hardware rate
    res = run_ros_graph(
        files,
        "paper",
        "pi_pd",
        tmp_path,
        overrides=_overrides(),
        domain_id=ros_domain,
        timing_mode="realtime",
        record=False,
        progress=False,
    )
    rt = res.info["ros"]["realtime"]
    # The controllers answer the newest state only: a state one could not answer before the
    # next came is dropped and counted, and its row has no command -- never answered late.
    dropped = rt["dropped_states"]
    assert all(isinstance(n, int) for n in dropped.values()), dropped
    assert rt["incomplete_rows"] <= sum(dropped.values()), rt
    assert sum(rt["watchdog_trips"].values()) == 0, rt
    assert not [e for e in res.events if e["kind"].startswith("watchdog")]
    # the wall-clock period is reported; how well the timer holds it is a speed figure, measured
    # by `make bench` on an idle machine (a loaded test machine stretches it), not asserted here
    assert rt["period_target_s"] == pytest.approx(0.001 / RTF)
    assert rt["period_mean_s"] >= 0.9 * rt["period_target_s"] and rt["period_max_s"] > 0, rt
    task = TaskParams.from_files(files)
    m = run_metrics(res.series, res.events, task)
    # zero-order hold of commands one period or more late costs accuracy, not stability
    assert max(m["final_abs_error_rad"]) < 3e-2, m["final_abs_error_rad"]
    assert m["grasp_held"]
    # the torque in the series is what the plant applied: the effort of the next published state
    assert np.all(np.isfinite(np.column_stack([res.series[f"u_{j}"] for j in JOINT_NAMES])))


def test_watchdog_zeroes_a_silent_controller_and_recovers(tmp_path, ros_domain):
    """SIGSTOP one controller for 1 s of wall time: its torque is zeroed and reported, then it
    comes back; the other joints' watchdogs stay quiet."""
    files = default_param_files("paper_1khz")  # realtime at 1 kHz: the hardware rate
    victim = CONTROLLER_NODES[1]

    def freeze(children):
        def run():
            time.sleep(1.0)
            pid = children[victim].pid
            os.kill(pid, signal.SIGSTOP)
            time.sleep(1.0)
            os.kill(pid, signal.SIGCONT)

        threading.Thread(target=run, daemon=True).start()

    res = run_ros_graph(
        files,
        "paper",
        "pi_pd",
        tmp_path,
        overrides=_overrides(t_end=2.0),
        domain_id=ros_domain,
        timing_mode="realtime",
        record=False,
        progress=False,
        on_started=freeze,
    )
    trips = res.info["ros"]["realtime"]["watchdog_trips"]
    wd = [
        (e["t_s"], e["kind"], e["detail"]) for e in res.events if e["kind"].startswith("watchdog")
    ]
    # the victim trips (and, working through its backlog of stale states after SIGCONT, may trip
    # again before it has caught up); the others never do
    assert trips[JOINT_NAMES[1]] >= 1, (trips, wd)
    assert all(trips[j] == 0 for j in JOINT_NAMES if j != JOINT_NAMES[1]), (trips, wd)
    kinds = [
        (e["kind"], e["detail"]["source"]) for e in res.events if e["kind"].startswith("watchdog")
    ]
    assert {src for _k, src in kinds} == {JOINT_NAMES[1]}, kinds
    assert (
        kinds
        == [("watchdog", JOINT_NAMES[1]), ("watchdog_recovered", JOINT_NAMES[1])]
        * trips[JOINT_NAMES[1]]
    ), kinds
    t_trip = next(e["t_s"] for e in res.events if e["kind"] == "watchdog")
    t_back = next(e["t_s"] for e in res.events if e["kind"] == "watchdog_recovered")
    # 1 s of wall time is 0.25 s of sim time at RTF 0.25 (less when ticks come late); the trip
    # comes
    # 50 periods (0.05 s) after the stop, the recovery once the resumed controller's answers are
    # again less than 50 periods old (it works through its backlog first)
    assert 0.08 < t_back - t_trip < 0.6, (t_trip, t_back)
    # while tripped the plant applied zero torque on that joint
    t = res.series["t_s"]
    held = (t > t_trip + 0.002) & (t < t_back - 0.002)
    assert held.sum() > 10
    assert np.all(res.series[f"u_{JOINT_NAMES[1]}"][held] == 0.0)
