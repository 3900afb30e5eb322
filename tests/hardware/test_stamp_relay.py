"""The hardware stamp relay's core (``dualarm_hardware.stamp_relay``): no rclpy.

k counting from the first accepted state, joints in any order among others, rejections counted
by reason (never forwarded, k does not advance), the period statistics, the end at t_end, the
parameters. The relay as a process in the hardware graph: tests/hardware/test_hardware_swap.py.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_hardware.stamp_relay import (
    RELAY_NODE,
    STAMP_RELAY_SCHEMA,
    Dropped,
    RelayedState,
    StampRelay,
    hardware_joints,
)
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, check_files, resolve_node_params
from dualarm_msgs_util.timing import stamp_ns

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
J1, J2, J3, J4 = JOINT_NAMES
T0 = 1_700_000_000_123_456_789  # a wall-clock stamp (ns), as a joint_state_broadcaster sends
MS = 1_000_000
Q = np.array([0.1, 0.2, 0.3, 0.4])
DQ = np.array([-1.0, -2.0, -3.0, -4.0])
U = np.array([10.0, 20.0, 30.0, 40.0])


def ours(relay, ns, q=Q, dq=DQ, u=U):
    return relay.relay(ns, JOINT_NAMES, q, dq, u)


def test_k_counts_accepted_states_from_the_first_one_and_stamps_are_on_the_grid():
    r = StampRelay(0.001)
    jitter = [0, 1_000_000, 2_030_000, 2_990_000, 4_000_400, 5_100_000]
    out = [ours(r, T0 + j, Q + i, DQ, U) for i, j in enumerate(jitter)]
    assert all(isinstance(s, RelayedState) for s in out)
    assert [s.k for s in out] == list(range(6))
    assert (
        [s.stamp_ns for s in out]
        == [stamp_ns(k, 0.001) for k in range(6)]
        == [k * MS for k in range(6)]
    )
    assert [s.in_stamp_ns for s in out] == [T0 + j for j in jitter]
    for i, s in enumerate(out):
        assert s.position.tolist() == (Q + i).tolist() and s.velocity.tolist() == DQ.tolist()
        assert s.effort.tolist() == U.tolist()
    assert r.next_k == 6 and r.stats.accepted == 6 and not r.done


def test_dt_that_is_not_a_binary_fraction_gives_the_stamps_of_the_plant():
    r = StampRelay(0.003)
    ks = [ours(r, T0 + i * 3 * MS).stamp_ns for i in range(400)]
    assert ks == [stamp_ns(k, 0.003) for k in range(400)]


def test_joints_in_any_order_among_extra_joints_go_out_in_our_order_with_our_names():
    hw = (
        "left_shoulder",
        "left_elbow",
        "right_shoulder",
        "right_elbow",
    )  # the robot's names of ours
    r = StampRelay(0.001, joints=hw)
    names = [
        "gripper",
        "right_elbow",
        "left_shoulder",
        "camera_tilt",
        "right_shoulder",
        "left_elbow",
    ]
    value = {
        "left_shoulder": 1.0,
        "left_elbow": 2.0,
        "right_shoulder": 3.0,
        "right_elbow": 4.0,
        "gripper": math.nan,
        "camera_tilt": math.inf,
    }  # the extra joints are never looked at
    pos = [value[n] for n in names]
    vel = [10 * v for v in pos]
    s = r.relay(T0, names, pos, vel, [])  # no effort interface: empty effort
    assert isinstance(s, RelayedState)
    assert s.position.tolist() == [1.0, 2.0, 3.0, 4.0] and s.velocity.tolist() == [
        10.0,
        20.0,
        30.0,
        40.0,
    ]
    assert s.effort.size == 0
    # another order on the next message (the cache of the name order must not be reused blindly)
    names2 = list(reversed(names))
    s2 = r.relay(T0 + MS, names2, [value[n] for n in names2], [0.0] * 6, [1.0] * 6)
    assert (
        s2.k == 1
        and s2.position.tolist() == [1.0, 2.0, 3.0, 4.0]
        and s2.effort.tolist() == [1.0] * 4
    )


def test_rejections_are_counted_by_reason_and_do_not_advance_k():
    r = StampRelay(0.001)
    assert ours(r, T0).k == 0
    bad = [
        (r.relay(T0 + 1 * MS, [J1, J2, J3], Q[:3], DQ[:3], U[:3]), "names"),  # a joint missing
        (r.relay(T0 + 1 * MS, JOINT_NAMES, Q[:3], DQ, U), "length"),  # short position
        (r.relay(T0 + 1 * MS, JOINT_NAMES, Q, DQ, U[:2]), "length"),  # effort neither 0 nor 4
        (ours(r, T0 + 1 * MS, q=np.array([0.1, math.nan, 0.3, 0.4])), "non_finite"),
        (ours(r, T0 + 1 * MS, dq=np.array([0.0, 0.0, math.inf, 0.0])), "non_finite"),
        (ours(r, T0 + 1 * MS, u=np.array([0.0, 0.0, 0.0, -math.inf])), "non_finite"),
        (ours(r, T0 - 1), "stamp"),  # older
        (ours(r, T0), "repeat"),  # the same stamp again: step 0 again, not a rejection
    ]
    for res, reason in bad:
        assert isinstance(res, Dropped) and res.reason == reason, (res, reason)
    assert dict(r.stats.rejected) == {"names": 1, "length": 2, "non_finite": 3, "stamp": 1}
    assert r.stats.repeats == 1 and r.stats.as_dict()["repeats"] == 1
    assert r.stats.accepted == 1 and r.next_k == 1 and r.stats.periods == 0
    s = ours(r, T0 + 2 * MS)
    assert s.k == 1 and s.stamp_ns == MS
    # the gap left by the rejected states shows in the period statistics
    assert r.stats.periods == 1 and r.stats.period_mean_s == pytest.approx(0.002)
    assert r.stats.periods_outside_tolerance == 1
    assert r.stats.as_dict()["rejected_total"] == 7


def test_period_statistics_mean_jitter_extremes_outside_tolerance_and_drift():
    dt = 0.001
    r = StampRelay(dt, period_tolerance_s=0.0002)
    periods_us = [1000, 1100, 900, 1300, 1000, 700, 1000, 1000]
    ns = T0
    ours(r, ns)
    for p in periods_us:
        ns += p * 1000
        ours(r, ns)
    s = r.stats
    p = np.array(periods_us) * 1e-6
    assert s.periods == len(p)
    assert s.period_mean_s == pytest.approx(p.mean(), abs=1e-15)
    assert s.period_jitter_s == pytest.approx(p.std(ddof=1), rel=1e-9)
    assert (s.period_min_s, s.period_max_s) == pytest.approx((0.0007, 0.0013))
    assert s.max_period_error_s == pytest.approx(0.0003)
    assert s.periods_outside_tolerance == 2  # 1.3 ms and 0.7 ms
    assert s.drift_s == pytest.approx(p.sum() - len(p) * dt)
    assert not s.rate_mismatch  # mean 1.0 ms
    d = s.as_dict()
    assert d["accepted"] == 9 and d["periods"] == 8 and d["period_jitter_s"] == s.period_jitter_s
    assert d["first_in_stamp_ns"] == T0 and d["last_in_stamp_ns"] == ns


def test_a_robot_slower_than_dt_is_reported_as_a_rate_mismatch():
    r = StampRelay(0.001)
    for i in range(50):
        ours(r, T0 + i * 2 * MS)  # 500 Hz robot, dt = 1 ms
    s = r.stats
    assert s.rate_mismatch and s.periods_outside_tolerance == 49
    assert s.period_mean_s == pytest.approx(0.002) and s.drift_s == pytest.approx(49 * 0.001)
    assert r.next_k == 50  # still one step per state: no resampling


def test_nothing_is_forwarded_after_t_end_unless_told():
    r = StampRelay(0.001, n_steps=3)
    out = [ours(r, T0 + i * MS) for i in range(6)]
    assert [s.k for s in out[:4]] == [0, 1, 2, 3] and r.done
    assert all(isinstance(s, Dropped) and s.reason == "after_end" for s in out[4:])
    assert r.stats.after_end == 2 and r.stats.accepted == 4 and not r.stats.rejected
    assert r.stats.periods == 3  # states after the end are not measured
    go_on = StampRelay(0.001, n_steps=3, stop_at_t_end=False)
    assert [ours(go_on, T0 + i * MS).k for i in range(6)] == list(range(6)) and not go_on.done
    assert StampRelay(0.001).done is False  # no end at all


def test_parameters_schema_and_files(tmp_path):
    v = resolve_node_params(
        [ROOT / "params/hardware.yaml"], RELAY_NODE, STAMP_RELAY_SCHEMA, partial=True
    ).values
    assert (
        v["joints"] == list(JOINT_NAMES)
        and v["stop_at_t_end"] is True
        and v["min_subscribers"] == 5
    )
    assert v["period_tolerance_s"] > 0
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_engine.schemas import graph_schemas

    check_files(default_param_files("paper") + [ROOT / "params/hardware.yaml"], graph_schemas())
    assert {s.name for s in graph_schemas()[RELAY_NODE]} >= {
        "dt_s",
        "t_end_s",
        "joints",
        "stop_at_t_end",
        "period_tolerance_s",
        "min_subscribers",
    }
    with pytest.raises(ParamError, match="distinct"):
        hardware_joints((J1, J1, J3, J4))
    with pytest.raises(ParamError):
        StampRelay(0.001, period_tolerance_s=0.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("stamp_relay:\n  ros__parameters:\n    period_tolerance_s: -1.0\n")
    with pytest.raises(ParamError, match=r"bad.yaml.*period_tolerance_s"):
        resolve_node_params([bad], RELAY_NODE, graph_schemas()[RELAY_NODE])


@pytest.mark.ros
def test_relay_process_refuses_bad_joints_and_sim_time(tmp_path, ros_env):
    bad = tmp_path / "bad.yaml"
    bad.write_text("stamp_relay:\n  ros__parameters:\n    joints: [a, b, c, a]\n")
    r = subprocess.run(
        [str(BIN / "stamp_relay_node"), "--ros-args", "--params-file", str(bad)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2, r.stderr
    assert "stamp_relay: error:" in r.stderr and "joints" in r.stderr
    r = subprocess.run(
        [str(BIN / "stamp_relay_node"), "--ros-args", "-p", "use_sim_time:=true"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2, r.stderr
    assert "stamp_relay: error:" in r.stderr and "use_sim_time" in r.stderr


def test_relay_process_publishes_a_repeated_state_again_as_the_same_step(ros_env, procs):
    """A robot state sent again with its stamp (a lockstep robot's resend) goes out again as
    k = 0, the next stamp as k = 1; the relay counts two states forwarded, not three."""
    from dualarm_msgs_util.names import HARDWARE_JOINT_STATES_TOPIC, JOINT_STATES_TOPIC
    from dualarm_msgs_util.param_files import default_param_files
    from layout import ROOT
    from ros_probe import Probe, joint_state, stamp_k

    js = "sensor_msgs/msg/JointState"
    files = [str(p) for p in default_param_files("paper_1khz")] + [
        str(ROOT / "params/hardware.yaml")
    ]
    probe = Probe(
        procs, ros_env, subs=[(JOINT_STATES_TOPIC, js)], pubs=[(HARDWARE_JOINT_STATES_TOPIC, js)]
    )
    relay = subprocess.Popen(
        [str(BIN / "stamp_relay_node"), "--ros-args"]
        + [a for f in files for a in ("--params-file", f)]
        + ["-p", "min_subscribers:=1"],
        env=ros_env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    procs.append(relay)
    probe.wait_matched(pubs={HARDWARE_JOINT_STATES_TOPIC: 1}, subs={JOINT_STATES_TOPIC: 1})
    q = [0.1, 0.2, 0.3, 0.4]
    k0 = 1_700_000_000_000  # steps of 1 ms: about 1.7e9 s, a robot's wall clock
    # Until the relay sees its subscriber matched, it drops states (its `waiting`): send the first
    # one until k = 0 is out. Each send after the first accepted one is already a repeat.
    for _ in range(50):
        probe.publish(HARDWARE_JOINT_STATES_TOPIC, joint_state(k0, JOINT_NAMES, q, q))
        try:
            n0 = len(probe.wait_for(JOINT_STATES_TOPIC, 1, timeout=0.2))
            break
        except AssertionError:
            continue
    else:
        raise AssertionError("the relay never forwarded k = 0")
    probe.publish(HARDWARE_JOINT_STATES_TOPIC, joint_state(k0, JOINT_NAMES, q, q))
    probe.publish(HARDWARE_JOINT_STATES_TOPIC, joint_state(k0 + 1, JOINT_NAMES, q, q))
    got = probe.wait_for(JOINT_STATES_TOPIC, n0 + 2)
    ks = [stamp_k(m) for m in got]
    assert ks == [0] * (len(ks) - 1) + [1] and len(ks) >= 3, ks
    probe.close()
    relay.send_signal(signal.SIGINT)
    log, _ = relay.communicate(timeout=30)
    assert relay.returncode == 0, log
    assert "stopped: 2 states forwarded" in log, log
