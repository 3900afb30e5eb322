"""The collector's end of a lockstep run, driven message by message (a real rclpy node, no graph).

In lockstep the plant finishes only after every step was answered, so a row that stays incomplete
after the plant's ``run_complete`` means a message was lost on its way to the collector: the run
must fail naming the row and the topics, not wait for ever (what would hang the orchestrator).
"""

from __future__ import annotations

import pickle
import time

import numpy as np
import pytest
import rclpy
from rclpy.serialization import serialize_message

from dualarm_msgs_util.conversions import event_msg, joint_state_msg, labelled_msg
from dualarm_msgs_util.layouts import DISTURBANCE_FIELDS, INTERACTION_FIELDS, TERMS_FIELDS
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.runtime import EXIT_OK, EXIT_RUN_FAILED
from dualarm_msgs_util.timing import stamp_ns, step_time
from dualarm_engine.inprocess import node_overrides
from dualarm_bringup.orchestrator import run_overrides

T_END_S = 0.005  # 6 rows at dt = 1 ms


@pytest.fixture
def collector(tmp_path, ros_domain):
    from dualarm_bringup.collector import Collector

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    cfg = {
        "files": [str(f) for f in default_param_files("paper_1khz")],
        "overrides": run_overrides(
            "paper", "pd", "lockstep", node_overrides("paper", "pd", T_END_S)
        ),
        "result": str(tmp_path / "result.pkl"),
        "expect": {},
        "final_wait_s": 0.1,
        "lost_wait_s": 0.3,
        "progress": False,
        "diagnostics_from": [],
        "timing_mode": "lockstep",
    }
    col = Collector(cfg, context=ctx)
    yield col
    col.destroy()
    rclpy.try_shutdown(context=ctx)


def feed_row(col, k: int, skip: str = "") -> None:
    """Every message of row k, as the graph's nodes publish them (serialized), except ``skip``."""
    dt = col.dt
    ns, t = stamp_ns(k, dt), step_time(k, dt)
    q = np.full(4, 0.1 * k)
    applied = np.full(4, 1.0 if k else 0.0)  # s_k's effort: the commands of row k-1 (1.0 N m)
    msgs = {
        "state": (col._on_state, joint_state_msg(ns, JOINT_NAMES, q, q, applied)),
        "reference": (col._on_reference, joint_state_msg(ns, JOINT_NAMES, q, q, q)),
        "disturbance": (col._on_disturbance, labelled_msg(DISTURBANCE_FIELDS, [t] + [0.0] * 8)),
        "interaction": (
            col._on_interaction,
            labelled_msg(INTERACTION_FIELDS, [t, 0, 0, 0, 0, np.inf, 0, 0, 0, 0, 0, 0, 0, 0]),
        ),
    }
    for j, joint in enumerate(JOINT_NAMES):
        msgs[f"command {joint}"] = (
            lambda raw, j=j: col._on_command(j, raw),
            joint_state_msg(ns, [joint], effort=[1.0]),
        )
        msgs[f"terms {joint}"] = (
            lambda raw, j=j: col._on_terms(j, raw),
            labelled_msg(TERMS_FIELDS, [t, 1, 0, 0, 0, 0]),
        )
    for name, (handler, msg) in msgs.items():
        if name != skip:
            handler(serialize_message(msg))


def poll_until_exit(col, limit_s: float = 10.0):
    t0 = time.monotonic()
    while col.exit_request is None and time.monotonic() - t0 < limit_s:
        col.poll()
        time.sleep(0.01)
    return col.exit_request, time.monotonic() - t0


def test_every_row_complete_ends_the_run_with_the_result(collector):
    for k in range(collector.n + 1):
        feed_row(collector, k)
    collector._on_event(
        event_msg(step_time(collector.n, collector.dt), "run_complete", {"steps": collector.n})
    )
    (code, _msg), _took = poll_until_exit(collector)
    assert code == EXIT_OK
    with open(collector.cfg["result"], "rb") as fh:
        res = pickle.load(fh)
    assert len(res["series"]["t_s"]) == collector.n + 1 == 6


def test_a_command_the_plant_did_not_apply_fails_the_run_instead_of_being_recorded(collector):
    """Issue 11: the collector records what the plant applied (the effort of s_k+1), and a
    command that differs from it (a foreign publisher's that got in) fails the run."""
    for k in range(collector.n + 1):
        feed_row(collector, k)
        if k == 2:  # a second, different answer to s_2 arriving first
            collector.cmd[1][3] = 1000.0
    collector._on_event(
        event_msg(step_time(collector.n, collector.dt), "run_complete", {"steps": collector.n})
    )
    (code, msg), _took = poll_until_exit(collector)
    assert code == EXIT_RUN_FAILED
    assert msg.startswith("row 3: the commands received (1.0, 1000.0, 1.0, 1.0 N m) differ"), msg
    assert collector.next_row == 3


def test_stamps_past_t_end_are_rejected_and_counted(collector):
    ns = stamp_ns(collector.n + 100, collector.dt)
    z = [0.0] * 4
    collector._on_state(serialize_message(joint_state_msg(ns, JOINT_NAMES, z, z, z)))
    assert collector.js == {} and collector.rejected == {"/joint_states: future": 1}


def test_a_row_that_lost_a_message_fails_the_run_naming_row_and_topic(collector):
    for k in range(collector.n + 1):
        feed_row(collector, k, skip="terms arm2_joint1" if k == 3 else "")
    collector._on_event(
        event_msg(step_time(collector.n, collector.dt), "run_complete", {"steps": collector.n})
    )
    (code, msg), took = poll_until_exit(collector)
    assert code == EXIT_RUN_FAILED
    assert "row 3 of 5 never completed" in msg and msg.endswith(
        "missing /fuzzy/arm2_joint1/terms"
    ), msg
    assert 0.3 <= took < 5.0
    assert collector.next_row == 3  # rows 0..2 were assembled, nothing past the gap


def test_rows_still_arriving_after_the_plant_finished_are_waited_for(collector):
    """The plant's end can overtake the last rows (the collector lags a little): no failure while
    rows keep advancing."""
    collector._on_event(
        event_msg(step_time(collector.n, collector.dt), "run_complete", {"steps": collector.n})
    )
    for k in range(collector.n + 1):
        feed_row(collector, k)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.2:  # 6 x 0.2 s > lost_wait_s: only progress keeps it alive
            collector.poll()
            time.sleep(0.01)
        assert collector.exit_request is None or collector.exit_request[0] == EXIT_OK
    (code, _msg), _took = poll_until_exit(collector)
    assert code == EXIT_OK
