"""The hardware swap (issue 4 item 6): effort bridge + a stand-in ros2_control robot.

1. :class:`CommandGatherer` (the bridge's core) against hand-worked cases.
2. The bridge as a process: a bad parameter stops it with the message.
3. The swap: ``tests/fake_hardware_node.py`` -- a stand-in robot speaking only ``/joint_states``,
   ``/clock`` and ``/effort_controller/commands``, integrating the core plant model -- drives the
   unchanged controller graph (four ``fuzzy_controller_node`` processes, ``trajectory_node``) through
   ``effort_bridge_node``. Its run must equal the in-process engine's run of the same scenario with
   the disturbances off (what the hardware setup does: no disturbance node).
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_fuzzy_control.effort_bridge import (EFFORT_BRIDGE_SCHEMA, CommandGatherer, EffortVector,
                                                 joint_order)
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, resolve_node_params

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
J1, J2, J3, J4 = JOINT_NAMES
MS = 1_000_000  # ns


# --- 1. the gatherer ------------------------------------------------------------------------------

def test_complete_set_in_any_arrival_order_goes_out_in_the_controller_joint_order():
    order = (J3, J1, J4, J2)  # the effort_controller lists the joints in another order
    g = CommandGatherer(order)
    assert g.add(J4, 5 * MS, 4.0, 0.0) == []
    assert g.add(J1, 5 * MS, 1.0, 0.0) == []
    assert g.add(J2, 5 * MS, 2.0, 0.0) == []
    (v,) = g.add(J3, 5 * MS, 3.0, 0.0)
    assert v == EffortVector(5 * MS, (3.0, 1.0, 4.0, 2.0), ())
    assert g.pending_stamps == () and g.last_stamp_ns == 5 * MS and g.stats.complete == 1


def test_sets_are_kept_apart_by_stamp_and_stale_nonfinite_duplicate_commands_do_not_count():
    g = CommandGatherer()
    for j in (J1, J2, J3):
        g.add(j, 1 * MS, 1.0, 0.0)
    for j in (J1, J2, J3):
        g.add(j, 2 * MS, 2.0, 0.0)
    assert g.add(J4, 2 * MS, math.nan, 0.0) == []       # nan = missing
    assert g.add(J4, 2 * MS, math.inf, 0.0) == []
    assert g.add(J1, 2 * MS, 2.5, 0.0) == []            # duplicate: the last one wins
    (v,) = g.add(J4, 2 * MS, 2.0, 0.0)
    assert v.stamp_ns == 2 * MS and v.data == (2.5, 2.0, 2.0, 2.0)
    # stamp 1 was superseded; its late command is stale now
    assert g.add(J4, 1 * MS, 1.0, 0.0) == []
    assert g.add(J1, 2 * MS, 9.0, 0.0) == []            # answer to a state already sent: stale too
    s = g.stats
    assert (s.complete, s.superseded, s.non_finite, s.duplicates, s.stale) == (1, 1, 2, 1, 2)
    assert g.pending_stamps == ()


def test_policy_on_timeout():
    def run(policy):
        g = CommandGatherer(policy=policy, timeout_s=0.25)   # times exact in binary
        first = [g.add(j, 1 * MS, u, 0.0) for j, u in zip(JOINT_NAMES, (1.0, 2.0, 3.0, 4.0))][-1]
        g.add(J1, 2 * MS, 10.0, 0.5)                    # only two joints answer state 2
        g.add(J3, 2 * MS, 30.0, 0.625)
        early = g.expire(0.7421875)                     # before 0.25 s since its first command
        late = g.expire(0.75)
        return g, first, early, late

    g, first, early, late = run("wait")
    assert first[0].data == (1.0, 2.0, 3.0, 4.0) and early == [] and late == []
    assert g.stats.expired_dropped == 1 and g.pending_stamps == ()
    g, _, early, late = run("hold_last")
    assert early == [] and late == [EffortVector(2 * MS, (10.0, 2.0, 30.0, 4.0), (J2, J4))]
    g, _, _, late = run("zero")
    assert late == [EffortVector(2 * MS, (10.0, 0.0, 30.0, 0.0), (J2, J4))]
    assert g.last_stamp_ns == 2 * MS and g.stats.filled == 1


def test_hold_last_before_anything_was_sent_holds_zero():
    g = CommandGatherer(policy="hold_last", timeout_s=0.001)
    g.add(J2, 0, -7.0, 0.0)
    assert g.expire(1.0) == [EffortVector(0, (0.0, -7.0, 0.0, 0.0), (J1, J3, J4))]


def test_joint_order_and_params_file_errors_name_file_key_value(tmp_path):
    assert joint_order(JOINT_NAMES) == (0, 1, 2, 3)
    assert joint_order((J4, J3, J2, J1)) == (3, 2, 1, 0)
    with pytest.raises(ParamError, match=r"\['arm1_joint1', 'arm1_joint1', 'arm2_joint1', 'arm2_joint2'\]"):
        joint_order((J1, J1, J3, J4))
    v = resolve_node_params([ROOT / "params/hardware.yaml"], "effort_bridge", EFFORT_BRIDGE_SCHEMA).values
    assert v["joints"] == list(JOINT_NAMES) and v["missing_command_policy"] in ("wait", "hold_last", "zero")
    bad = tmp_path / "bad.yaml"
    bad.write_text("effort_bridge:\n  ros__parameters:\n    missing_command_policy: keep\n")
    with pytest.raises(ParamError, match=r"bad.yaml.*missing_command_policy.*keep"):
        resolve_node_params([bad], "effort_bridge", EFFORT_BRIDGE_SCHEMA)


# --- 2. the bridge process refuses a bad value ------------------------------------------------------

def _ros_env(domain: int) -> dict:
    env = os.environ.copy()
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


@pytest.mark.ros
def test_bridge_stops_on_a_bad_parameter(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("effort_bridge:\n  ros__parameters:\n    joints: [arm1_joint1, arm1_joint2, arm2_joint1, elbow]\n")
    r = subprocess.run([str(BIN / "effort_bridge_node"), "--ros-args", "--params-file", str(bad)],
                       env=_ros_env(random.randint(150, 200)), capture_output=True, text=True, timeout=30)
    assert r.returncode == 2, r.stderr
    assert "effort_bridge" in r.stderr and "joints" in r.stderr and "elbow" in r.stderr


# --- 3. the swap: stand-in robot + unchanged controllers + bridge -----------------------------------

T_END = 0.5            # s: 500 control steps, free phase (grasp at 2 s); enough to see the tracking settle
TOL_RAD = 1e-9         # the lockstep graph must reproduce the engine (float64 messages); measured: see report


def _run_files() -> list[str]:
    from dualarm_msgs_util.robot import default_param_files

    return [str(p) for p in default_param_files("paper")] + [str(ROOT / "params/hardware.yaml")]


def _stop(procs: dict[str, subprocess.Popen]) -> dict[str, tuple[int, str]]:
    """SIGINT, then SIGTERM, then SIGKILL, each bounded; every process reaped."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    out = {}
    for name, p in procs.items():
        text = ""
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            if sig is not None and p.poll() is None:
                p.send_signal(sig)
            try:
                text = p.communicate(timeout=5.0)[0] or ""
                break
            except subprocess.TimeoutExpired:
                continue
        out[name] = (p.returncode, text)
    return out


def _wait_connected(domain: int, procs, timeout_s: float = 30.0) -> None:
    """Until every endpoint of the hardware graph is seen by a probe (publishers and subscribers)."""
    import rclpy
    from dualarm_msgs_util.names import EFFORT_COMMANDS_TOPIC, JOINT_STATES_TOPIC, REFERENCE_TOPIC, command_topic

    want_subs = {JOINT_STATES_TOPIC: 5, REFERENCE_TOPIC: 4, EFFORT_COMMANDS_TOPIC: 1,
                 **{command_topic(j): 1 for j in JOINT_NAMES}}
    want_pubs = {JOINT_STATES_TOPIC: 1, REFERENCE_TOPIC: 1, EFFORT_COMMANDS_TOPIC: 1,
                 **{command_topic(j): 1 for j in JOINT_NAMES}}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        probe = rclpy.create_node("swap_probe", context=ctx)
        deadline = time.monotonic() + timeout_s
        while True:
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, f"exited before the start: {dead}"
            missing = [f"{t} subs {probe.count_subscribers(t)}/{n}" for t, n in want_subs.items()
                       if probe.count_subscribers(t) < n]
            missing += [f"{t} pubs {probe.count_publishers(t)}/{n}" for t, n in want_pubs.items()
                        if probe.count_publishers(t) < n]
            if not missing:
                break
            assert time.monotonic() < deadline, f"graph not connected after {timeout_s} s: {missing}"
            time.sleep(0.1)
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.ros
def test_stand_in_hardware_drives_the_unchanged_controllers_to_the_engine_result(tmp_path):
    from dualarm_sim.bringup.engine import Components, node_overrides, run_inprocess

    domain = random.randint(101, 230)
    env = _ros_env(domain)
    files = _run_files()
    ros = ["--ros-args"] + [a for f in files for a in ("--params-file", f)] + \
          ["-p", f"t_end_s:={T_END!r}", "-p", "use_sim_time:=true"]  # the stand-in publishes /clock
    out = tmp_path / "hardware.json"
    procs: dict[str, subprocess.Popen] = {}
    try:
        for j in JOINT_NAMES:
            procs[f"{j}_controller"] = subprocess.Popen(
                [str(BIN / "fuzzy_controller_node")] + ros + ["-r", f"__node:={j}_controller"], env=env,
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for exe in ("trajectory_node", "effort_bridge_node"):
            procs[exe] = subprocess.Popen([str(BIN / exe)] + ros, env=env, stdin=subprocess.DEVNULL,
                                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        hw = subprocess.Popen([sys.executable, str(ROOT / "tests/fake_hardware_node.py"), "--t-end", repr(T_END),
                               "--out", str(out), "--wait-subscribers", "5"] + [a for f in files for a in ("--params-file", f)],
                              env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
        procs["fake_hardware"] = hw
        _wait_connected(domain, procs)
        hw.stdin.write("start\n")
        hw.stdin.flush()
        wall0 = time.monotonic()
        hw.wait(timeout=120)
        wall = time.monotonic() - wall0
    finally:
        results = _stop(procs)
    rc, log = results["fake_hardware"]
    assert rc == 0, f"stand-in hardware failed ({rc}):\n{log[-3000:]}"
    for name, (code, text) in results.items():
        assert code == 0, f"{name} exited {code}:\n{text[-3000:]}"
    hwrun = json.loads(out.read_text())

    # The same scenario in process, disturbances off (the hardware setup starts no disturbance node).
    ov = node_overrides(t_end=T_END)
    ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    ref = run_inprocess(Components.from_files([Path(f) for f in _run_files()[:-1]], ov)).series
    q_ref_end = np.array([ref[f"q_ref_{j}"][-1] for j in JOINT_NAMES])
    q_hw = np.array(hwrun["q"])
    n = round(T_END / 0.001)
    assert q_hw.shape == (n + 1, 4) and len(ref["t_s"]) == n + 1
    e_hw = q_ref_end - q_hw[-1]
    e_engine = np.array([ref[f"e_{j}"][-1] for j in JOINT_NAMES])
    q_engine = np.column_stack([ref[f"q_{j}"] for j in JOINT_NAMES])
    u_engine = np.column_stack([ref[f"u_{j}"] for j in JOINT_NAMES])[:-1]
    dq_max = float(np.abs(q_hw - q_engine).max())
    du_max = float(np.abs(np.array(hwrun["u"]) - u_engine).max())
    print(f"hardware swap: final errors {e_hw} rad, engine {e_engine} rad, max |dq| {dq_max:.3e} rad, "
          f"max |du| {du_max:.3e} N m, resends {hwrun['resends']}, {wall / n * 1e3:.2f} ms wall per step")
    assert np.abs(e_hw - e_engine).max() <= TOL_RAD
    assert dq_max <= TOL_RAD
    assert du_max <= 1e-6
    # and the run did something: the arms moved and the controllers hold them near the reference
    assert float(np.abs(q_hw[-1] - q_hw[0]).max()) > 1e-2
    assert hwrun["dropped"] == {"size": 0, "non_finite": 0}
