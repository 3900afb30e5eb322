"""The hardware swap (issue 4 item 6): effort bridge + a stand-in ros2_control robot.

1. :class:`CommandGatherer` (the bridge's core) against hand-worked cases.
2. The bridge as a process: a bad parameter stops it with the message.
3. The swap: ``dualarm_hardware/stand_in_robot.py`` -- a stand-in robot speaking only
``/joint_states``,
   ``/clock`` and ``/effort_controller/commands``, integrating the core plant model -- drives the
   unchanged controller graph (four ``fuzzy_controller_node`` processes, ``trajectory_node``)
   through
   ``effort_bridge_node``. Its run must equal the in-process engine's run of the same scenario with
   the disturbances off (what the hardware setup does: no disturbance node).
4. The same with a real robot's time base: the stand-in stamps with the wall clock, in its own
joint
   order with an extra joint, on ``/hardware/joint_states``; ``stamp_relay_node`` puts the states
   on the control grid (and publishes ``/clock``). Still equal to the engine; the relay's counters
   equal what the stand-in sent. (The relay's core: tests/hardware/test_stamp_relay.py.)
"""

from __future__ import annotations

import json
import math
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.dds import graph_env

from dualarm_hardware.effort_bridge import (
    EFFORT_BRIDGE_SCHEMA,
    CommandGatherer,
    EffortVector,
    joint_order,
)
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, resolve_node_params

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
J1, J2, J3, J4 = JOINT_NAMES
MS = 1_000_000  # ns


# --- 1. the gatherer
# ------------------------------------------------------------------------------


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
    assert g.add(J4, 2 * MS, math.nan, 0.0) == []  # nan = missing
    assert g.add(J4, 2 * MS, math.inf, 0.0) == []
    assert g.add(J1, 2 * MS, 2.5, 0.0) == []  # duplicate: the last one wins
    (v,) = g.add(J4, 2 * MS, 2.0, 0.0)
    assert v.stamp_ns == 2 * MS and v.data == (2.5, 2.0, 2.0, 2.0)
    # stamp 1 was superseded; its late command is stale now
    assert g.add(J4, 1 * MS, 1.0, 0.0) == []
    assert g.add(J1, 2 * MS, 9.0, 0.0) == []  # answer to a state already sent: stale too
    s = g.stats
    assert (s.complete, s.superseded, s.non_finite, s.duplicates, s.stale) == (1, 1, 2, 1, 2)
    assert g.pending_stamps == ()


def test_policy_on_timeout():
    def run(policy):
        g = CommandGatherer(policy=policy, timeout_s=0.25)  # times exact in binary
        first = [g.add(j, 1 * MS, u, 0.0) for j, u in zip(JOINT_NAMES, (1.0, 2.0, 3.0, 4.0))][-1]
        g.add(J1, 2 * MS, 10.0, 0.5)  # only two joints answer state 2
        g.add(J3, 2 * MS, 30.0, 0.625)
        early = g.expire(0.7421875)  # before 0.25 s since its first command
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


def test_defaults_suit_a_free_running_robot_and_a_dead_joint_gets_the_safe_torque():
    g = CommandGatherer(watchdog_s=0.25)
    assert (g.policy, g.timeout_s) == ("hold_last", 0.002)  # the schema's defaults too
    for j, u in zip(JOINT_NAMES, (1.0, 2.0, 3.0, 4.0)):
        g.add(j, 1 * MS, u, 0.0)
    # J4's controller dies after step 1; the other three go on answering every state
    sent = []
    for k, t in ((2, 0.0625), (3, 0.125), (4, 0.3125)):
        for j in (J1, J2, J3):
            g.add(j, k * MS, 10.0 * k, t)
        sent += g.expire(t + 0.0625)
    # held (the policy) while J4's last command is younger than watchdog_s, zero (safe) after
    assert [v.data[3] for v in sent] == [4.0, 4.0, 0.0]
    assert all(v.filled == (J4,) for v in sent)
    assert g.dead_joints(0.4375) == (J4,) and g.stats.watchdog_filled == 1


def test_expiry_sends_only_the_newest_incomplete_state():
    g = CommandGatherer(timeout_s=0.25)
    for k in (1, 2, 3):  # three states, J2 missing in each
        for j in (J1, J3, J4):
            g.add(j, k * MS, float(k), 0.0)
    (v,) = g.expire(0.5)  # sending the older ones later would reorder them
    assert v.stamp_ns == 3 * MS and v.filled == (J2,)
    assert g.stats.superseded == 2 and g.pending_stamps == ()


def test_joint_order_and_params_file_errors_name_file_key_value(tmp_path):
    assert joint_order(JOINT_NAMES) == (0, 1, 2, 3)
    assert joint_order((J4, J3, J2, J1)) == (3, 2, 1, 0)
    with pytest.raises(
        ParamError, match=r"\['arm1_joint1', 'arm1_joint1', 'arm2_joint1', 'arm2_joint2'\]"
    ):
        joint_order((J1, J1, J3, J4))
    v = resolve_node_params(
        [ROOT / "params/hardware.yaml"], "effort_bridge", EFFORT_BRIDGE_SCHEMA
    ).values
    assert v["joints"] == list(JOINT_NAMES) and v["missing_command_policy"] in (
        "wait",
        "hold_last",
        "zero",
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text("effort_bridge:\n  ros__parameters:\n    missing_command_policy: keep\n")
    with pytest.raises(ParamError, match=r"bad.yaml.*missing_command_policy.*keep"):
        resolve_node_params([bad], "effort_bridge", EFFORT_BRIDGE_SCHEMA)


# --- 2. the bridge process refuses a bad value
# ------------------------------------------------------


def _ros_env(domain: int) -> dict:
    env = graph_env(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.mark.ros
def test_bridge_stops_on_a_bad_parameter(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "effort_bridge:\n  ros__parameters:\n    joints: [arm1_joint1, arm1_joint2, arm2_joint1, "
        "elbow]\n"
    )
    r = subprocess.run(
        [str(BIN / "effort_bridge_node"), "--ros-args", "--params-file", str(bad)],
        env=_ros_env(random.randint(150, 200)),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2, r.stderr
    assert "effort_bridge" in r.stderr and "joints" in r.stderr and "elbow" in r.stderr


# --- 3. the swap: stand-in robot + unchanged controllers + bridge
# -----------------------------------

T_END = 0.5  # s: 500 control steps, free phase (grasp at 2 s); enough to see the tracking settle
TOL_RAD = (
    1e-9  # the lockstep graph must reproduce the engine (float64 messages); measured: see report
)


def _run_files() -> list[str]:
    from dualarm_msgs_util.param_files import default_param_files

    # the 1 kHz scenario: what a ros2_control robot runs (docs/hardware.md)
    return [str(p) for p in default_param_files("paper_1khz")] + [
        str(ROOT / "params/hardware.yaml"),
        str(Path(__file__).with_name("lockstep_robot.yaml")),
    ]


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


def _wait_connected(
    domain: int, procs, timeout_s: float = 30.0, extra_subs=None, extra_pubs=None
) -> None:
    """Until every endpoint of the hardware graph is seen by a probe (publishers and subscribers);
    ``extra_subs`` / ``extra_pubs``: {topic: count} of more endpoints to wait for."""
    import rclpy
    from dualarm_msgs_util.names import (
        EFFORT_COMMANDS_TOPIC,
        JOINT_STATES_TOPIC,
        REFERENCE_TOPIC,
        command_topic,
    )

    want_subs = {
        JOINT_STATES_TOPIC: 5,
        REFERENCE_TOPIC: 4,
        EFFORT_COMMANDS_TOPIC: 1,
        **{command_topic(j): 1 for j in JOINT_NAMES},
    }
    want_pubs = {
        JOINT_STATES_TOPIC: 1,
        REFERENCE_TOPIC: 1,
        EFFORT_COMMANDS_TOPIC: 1,
        **{command_topic(j): 1 for j in JOINT_NAMES},
    }
    want_subs.update(extra_subs or {})
    want_pubs.update(extra_pubs or {})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        probe = rclpy.create_node("swap_probe", context=ctx)
        deadline = time.monotonic() + timeout_s
        while True:
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, f"exited before the start: {dead}"
            missing = [
                f"{t} subs {probe.count_subscribers(t)}/{n}"
                for t, n in want_subs.items()
                if probe.count_subscribers(t) < n
            ]
            missing += [
                f"{t} pubs {probe.count_publishers(t)}/{n}"
                for t, n in want_pubs.items()
                if probe.count_publishers(t) < n
            ]
            if not missing:
                break
            assert time.monotonic() < deadline, (
                f"graph not connected after {timeout_s} s: {missing}"
            )
            time.sleep(0.1)
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def _engine_run():
    """The swap's scenario in process, disturbances off (the hardware setup starts no disturbance
    node)."""
    from dualarm_engine.inprocess import Components, node_overrides, run_inprocess

    ov = node_overrides(t_end=T_END)
    ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    return run_inprocess(Components.from_files([Path(f) for f in _run_files()[:-2]], ov)).series


def _assert_engine_result(hwrun: dict, label: str, wall: float) -> None:
    """The stand-in's run equals the in-process engine's (within TOL_RAD), and it did something."""
    ref = _engine_run()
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
    print(
        f"{label}: final errors {e_hw} rad, engine {e_engine} rad, max |dq| {dq_max:.3e} rad, "
        f"max |du| {du_max:.3e} N m, resends {hwrun['resends']}, {wall / n * 1e3:.2f} ms wall "
        f"per step"
    )
    assert np.abs(e_hw - e_engine).max() <= TOL_RAD
    assert dq_max <= TOL_RAD
    assert du_max <= 1e-6
    # and the run did something: the arms moved and the controllers hold them near the reference
    assert float(np.abs(q_hw[-1] - q_hw[0]).max()) > 1e-2
    assert hwrun["dropped"] == {"size": 0, "non_finite": 0}


@pytest.mark.ros
def test_stand_in_hardware_drives_the_unchanged_controllers_to_the_engine_result(tmp_path):
    domain = random.randint(101, 230)
    env = _ros_env(domain)
    files = _run_files()
    ros = (
        ["--ros-args"]
        + [a for f in files for a in ("--params-file", f)]
        + ["-p", f"t_end_s:={T_END!r}", "-p", "use_sim_time:=true"]
    )  # the stand-in publishes /clock
    out = tmp_path / "hardware.json"
    procs: dict[str, subprocess.Popen] = {}
    try:
        for j in JOINT_NAMES:
            procs[f"{j}_controller"] = subprocess.Popen(
                [str(BIN / "fuzzy_controller_node")] + ros + ["-r", f"__node:={j}_controller"],
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        for exe in ("trajectory_node", "effort_bridge_node"):
            procs[exe] = subprocess.Popen(
                [str(BIN / exe)] + ros,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        hw = subprocess.Popen(
            [
                sys.executable,
                str(ROOT / "dualarm_hardware/stand_in_robot.py"),
                "--t-end",
                repr(T_END),
                "--out",
                str(out),
                "--wait-subscribers",
                "5",
            ]
            + [a for f in files for a in ("--params-file", f)],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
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
    _assert_engine_result(json.loads(out.read_text()), "hardware swap", wall)


# --- 4. a real robot's wall-clock stamps through the stamp relay
# -------------------------------------


class _DiagnosticsProbe:
    """Collects the ``/diagnostics`` statuses of one node in a thread of the test process."""

    def __init__(self, domain: int, node_name: str):
        import threading

        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from dualarm_msgs_util.conversions import parse_diagnostic
        from dualarm_msgs_util.names import DIAGNOSTICS_TOPIC
        from dualarm_msgs_util.qos import DIAGNOSTICS_QOS

        self.statuses: list[dict] = []
        self._ctx = rclpy.Context()
        rclpy.init(context=self._ctx, domain_id=domain)
        self._node = rclpy.create_node("relay_probe", context=self._ctx)

        def on_diag(msg):
            for st in msg.status:
                if st.name == node_name:
                    self.statuses.append({**parse_diagnostic(st), "message": st.message})

        self._node.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, on_diag, DIAGNOSTICS_QOS
        )
        self._ex = SingleThreadedExecutor(context=self._ctx)
        self._ex.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while self._ctx.ok():
                self._ex.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - context shut down under the loop
            pass

    def wait_for(self, pred, timeout_s: float, what: str, procs=None) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            hits = [s for s in list(self.statuses) if pred(s)]
            if hits:
                return hits[-1]
            if procs:
                dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
                assert not dead, f"exited while waiting for {what}: {dead}"
            assert time.monotonic() < deadline, (
                f"no {what} within {timeout_s} s; got {self.statuses[-3:]}"
            )
            time.sleep(0.05)

    def close(self):
        try:
            self._ctx.shutdown()
        finally:
            self._thread.join(5.0)
            try:
                self._node.destroy_node()
            except Exception:  # noqa: BLE001 - after the context's shutdown
                pass


@pytest.mark.ros
def test_stamp_relay_drives_the_unchanged_controllers_from_wall_clock_stamps(
    tmp_path, ros_env, ros_domain, procs
):
    """The stand-in stamps with the wall clock (about 1.7e9 s), lists the joints in its own order
    with an extra joint, and publishes on /hardware/joint_states (no /clock); stamp_relay_node
    re-stamps onto the control grid and publishes /clock. One state per step in lockstep, so the
    run must still equal the engine's; the relay's counters must show the incoming rate."""
    from dualarm_msgs_util.names import CLOCK_TOPIC, HARDWARE_JOINT_STATES_TOPIC

    files = _run_files()
    base = (
        ["--ros-args"]
        + [a for f in files for a in ("--params-file", f)]
        + ["-p", f"t_end_s:={T_END!r}"]
    )
    graph = base + ["-p", "use_sim_time:=true"]  # the graph's ROS time runs on the relay's /clock
    out = tmp_path / "hardware.json"
    started: dict[str, subprocess.Popen] = {}

    def start(name, cmd, **kw):
        p = subprocess.Popen(
            cmd,
            env=ros_env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            stdin=kw.pop("stdin", subprocess.DEVNULL),
        )
        procs.append(p)
        started[name] = p
        return p

    probe = _DiagnosticsProbe(ros_domain, "stamp_relay")
    try:
        for j in JOINT_NAMES:
            start(
                f"{j}_controller",
                [str(BIN / "fuzzy_controller_node")] + graph + ["-r", f"__node:={j}_controller"],
            )
        start("trajectory_node", [str(BIN / "trajectory_node")] + graph)
        # The stand-in waits for each command vector (resending its state, same stamp, until one
        # comes), so the bridge must not give up on a stamp whose first commands are slow (the
        # controllers' first publish waits for its subscribers to match); the timeout policy is
        # tested elsewhere.
        start(
            "effort_bridge_node",
            [str(BIN / "effort_bridge_node")] + graph + ["-p", "command_timeout_s:=5.0"],
        )
        start(
            "stamp_relay_node", [str(BIN / "stamp_relay_node")] + base
        )  # wall time (params/hardware.yaml)
        hw = start(
            "fake_hardware",
            [
                sys.executable,
                str(ROOT / "dualarm_hardware/stand_in_robot.py"),
                "--t-end",
                repr(T_END),
                "--out",
                str(out),
                "--wait-subscribers",
                "1",
                "--wall-stamps",
                "--state-topic",
                HARDWARE_JOINT_STATES_TOPIC,
                "--robot-names",
            ]
            + [a for f in files for a in ("--params-file", f)],
            stdin=subprocess.PIPE,
        )
        _wait_connected(
            ros_domain,
            started,
            extra_subs={HARDWARE_JOINT_STATES_TOPIC: 1},
            extra_pubs={HARDWARE_JOINT_STATES_TOPIC: 1, CLOCK_TOPIC: 1},
        )
        # k = 0 must be the stand-in's first state: start it once the relay's subscribers are
        # matched
        probe.wait_for(lambda s: s.get("ready") is True, 20.0, "ready relay", started)
        hw.stdin.write("start\n")
        hw.stdin.flush()
        wall0 = time.monotonic()
        hw.wait(timeout=60)
        wall = time.monotonic() - wall0
        final = probe.wait_for(
            lambda s: s.get("final") is True, 10.0, "final relay diagnostics", started
        )
    except AssertionError as exc:  # name what the processes said
        failure = exc
    else:
        failure = None
    finally:
        probe.close()
        results = _stop(started)
    if failure is not None:
        logs = "\n".join(f"--- {n} ({c}):\n{t[-1500:]}" for n, (c, t) in results.items())
        raise AssertionError(f"{failure}\n{logs}")
    rc, log = results["fake_hardware"]
    assert rc == 0, f"stand-in hardware failed ({rc}):\n{log[-3000:]}"
    for name, (code, text) in results.items():
        assert code == 0, f"{name} exited {code}:\n{text[-3000:]}"
    hwrun = json.loads(out.read_text())
    _assert_engine_result(hwrun, "stamp relay swap", wall)

    # what the relay saw: the stand-in's wall-clock stamps, one state per step, nothing rejected
    n = round(T_END / 0.001)
    stamps = np.array(hwrun["stamps_ns"], dtype=np.int64)
    assert len(stamps) == n + 1 and stamps[0] > 1.6e18 and (np.diff(stamps) > 0).all()
    periods = np.diff(stamps) * 1e-9
    print(
        f"stamp relay: incoming period mean {final['period_mean_s'] * 1e3:.3f} ms, jitter "
        f"{final['period_jitter_s'] * 1e3:.3f} ms, min {final['period_min_s'] * 1e3:.3f} ms, max "
        f"{final['period_max_s'] * 1e3:.3f} ms, {final['periods_outside_tolerance']} of "
        f"{final['periods']} periods "
        f"outside {final['period_tolerance_s'] * 1e3:g} ms of dt, drift {final['drift_s']:.3f} s"
    )
    assert (
        final["accepted"] == final["published"] == n + 1
        and final["next_step"] == n + 1
        and final["done"]
    )
    assert final["rejected_total"] == 0 and final["rejected"] == {} and final["after_end"] == 0
    # a state the stand-in resent (its command had not come in --resend-s) kept its stamp: the
    # relay forwarded it as the same step again, never as a new one
    assert final["repeats"] == len(hwrun["resends"])
    assert final["waiting"] == 0 and final["first_in_stamp_ns"] == int(stamps[0])
    assert final["last_in_stamp_ns"] == int(stamps[-1]) and final["periods"] == n
    assert final["period_mean_s"] == pytest.approx(periods.mean(), rel=1e-9)
    assert final["period_jitter_s"] == pytest.approx(periods.std(ddof=1), rel=1e-6)
    assert final["max_period_error_s"] == pytest.approx(np.abs(periods - 0.001).max(), rel=1e-9)
    outside = int((np.abs(periods - 0.001) > final["period_tolerance_s"]).sum())
    assert final["periods_outside_tolerance"] == outside
    assert final["rate_mismatch"] == (abs(periods.mean() - 0.001) > final["period_tolerance_s"])
