"""``controller_manager_node`` as a process: in lockstep against the waiting stand-in robot (the
engine's result, bit for bit), against the free-running stand-in (what it writes, its safe
command), and the faults on the robot's side (docs/hardware.md, "The controller manager"):
the robot stops publishing, non-finite states, a second publisher on the commands topic, a robot
at another rate, a bad parameter. Each graph on its own domain; functional checks only (the
timing targets are in ``make bench``)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.names import HARDWARE_JOINT_STATES_TOPIC
from dualarm_msgs_util.param_files import default_param_files, params_dir

from test_hardware_swap import T_END as LOCKSTEP_T_END
from test_hardware_swap import _assert_engine_result, _DiagnosticsProbe, _run_files

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
MANAGER = "fuzzy_controller_manager"
FILES = [str(f) for f in default_param_files("paper_1khz")] + [str(params_dir() / "hardware.yaml")]


def _params(files) -> list[str]:
    return [a for f in files for a in ("--params-file", str(f))]


def _start(procs, cmd, env, **kw) -> subprocess.Popen:
    p = subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        stdin=kw.pop("stdin", subprocess.DEVNULL),
        **kw,
    )
    procs.append(p)
    return p


def _manager(procs, env, files=FILES, *params) -> subprocess.Popen:
    args = [str(BIN / "controller_manager_node"), "--ros-args", *_params(files)]
    args += ["-p", "autostart:=true"]
    for p in params:
        args += ["-p", p]
    return _start(procs, args, env)


def _robot(procs, env, tmp_path, t_end, *extra) -> subprocess.Popen:
    p = _start(
        procs,
        [sys.executable, "-m", "dualarm_hardware.free_running_robot", "--no-fifo"]
        + _params(FILES)
        + ["--t-end", repr(t_end), "--max-wall-s", "60", "--out", str(tmp_path / "robot.json")]
        + list(extra),
        env,
    )
    assert "ready" in p.stdout.readline()
    return p


def _out(p: subprocess.Popen, timeout=60) -> str:
    try:
        return p.communicate(timeout=timeout)[0]
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate()[0]


@pytest.mark.ros
def test_lockstep_against_a_waiting_robot_equals_the_in_process_engine(
    tmp_path, ros_env, ros_domain, procs
):
    """The lockstep stand-in waits for each vector and stamps with the wall clock, in its own
    joint order with an extra joint: the manager maps its i-th state to step i, so the run is the
    engine's (disturbances off: the hardware graph has no disturbance node)."""
    files = _run_files()
    out = tmp_path / "hw.json"
    probe = _DiagnosticsProbe(ros_domain, MANAGER)
    try:
        mgr = _manager(
            procs,
            ros_env,
            files,
            f"t_end_s:={LOCKSTEP_T_END!r}",
            "rate_check_periods:=0",  # a robot that waits has no rate of its own
            "state_timeout_periods:=100000",
        )
        hw = _start(
            procs,
            [sys.executable, str(ROOT / "dualarm_hardware/stand_in_robot.py")]
            + ["--t-end", repr(LOCKSTEP_T_END), "--out", str(out), "--wait-subscribers", "1"]
            + ["--wall-stamps", "--state-topic", HARDWARE_JOINT_STATES_TOPIC, "--robot-names"]
            + _params(files),
            ros_env,
            stdin=subprocess.PIPE,
        )
        probe.wait_for(lambda s: s.get("active") is True, 30.0, "active manager", {"m": mgr})
        hw.stdin.write("start\n")
        hw.stdin.flush()
        t0 = time.monotonic()
        hw.wait(timeout=90)
        wall = time.monotonic() - t0
        final = probe.wait_for(lambda s: s.get("final") is True, 10.0, "final diagnostics")
    finally:
        probe.close()
    assert hw.returncode == 0, _out(hw)
    mgr.send_signal(signal.SIGINT)
    log = _out(mgr)
    assert mgr.returncode == 0, log[-3000:]
    _assert_engine_result(json.loads(out.read_text()), "controller manager lockstep", wall)
    n = round(LOCKSTEP_T_END / 0.001)
    assert final["answered"] == n + 1 and final["rejected_total"] == 0
    assert final["safe_sent"] == {"t_end": 1}


@pytest.mark.ros
def test_against_the_free_running_robot_it_commands_to_t_end_then_sends_zero(
    tmp_path, ros_env, procs
):
    t_end = 0.5
    robot = _robot(procs, ros_env, tmp_path, t_end)
    mgr = _manager(procs, ros_env, FILES, f"t_end_s:={t_end!r}")
    rec_log = _out(robot)
    assert robot.returncode == 0, rec_log[-2000:]
    mgr.send_signal(signal.SIGINT)
    log = _out(mgr)
    assert mgr.returncode == 0, log[-3000:]
    rec = json.loads((tmp_path / "robot.json").read_text())
    applied = np.array(rec["applied"])
    i0 = rec["i0"]
    assert i0 is not None, "the robot never learnt which of its states was step 0"
    assert np.abs(applied[i0 : i0 + 100]).max() > 0.0
    assert np.array_equal(applied[-1], np.zeros(4))  # the safe command after t_end
    s = rec["summary"]
    # every vector the robot took answers a state it had published before (age >= 1 update)
    assert s["age_p50"] is not None and s["age_p50"] >= 1.0
    assert rec["dropped"] == {"size": 0, "non_finite": 0}
    assert "t_end reached" in log and "robot rate checked" in log


@pytest.mark.ros
def test_a_robot_that_stops_publishing_ends_the_run_with_the_safe_command(
    tmp_path, ros_env, procs
):
    """SIGSTOP the robot mid-run for 0.5 s (10 x the 50 ms state timeout): the manager sends the
    safe command, deactivates and exits 3 naming the gap; it does not resume when the robot comes
    back (the robot, resumed, applies 0 N m)."""
    robot = _robot(procs, ros_env, tmp_path, 3.0, "--tail-s", "0.3", "--max-wall-s", "6")
    mgr = _manager(procs, ros_env, FILES, "t_end_s:=3.0")
    lines: list = []
    _wait_active(mgr, lines)
    time.sleep(0.3)
    os.kill(robot.pid, signal.SIGSTOP)
    time.sleep(0.5)
    os.kill(robot.pid, signal.SIGCONT)
    log = "".join(lines) + _out(mgr, timeout=30)
    assert mgr.returncode == 3, log[-3000:]
    assert "no robot state" in log and "ms" in log
    _out(robot, timeout=30)
    rec = json.loads((tmp_path / "robot.json").read_text())
    assert np.array_equal(np.array(rec["applied"])[-1], np.zeros(4))


@pytest.mark.ros
def test_non_finite_states_are_counted_never_answered_and_a_stream_of_them_stops_it(
    tmp_path, ros_env, procs
):
    robot = _robot(procs, ros_env, tmp_path, 3.0, "--nan-after-updates", "200")
    mgr = _manager(procs, ros_env, FILES, "t_end_s:=3.0")
    log = _out(mgr, timeout=60)
    assert mgr.returncode == 3, log[-3000:]
    assert "rejected robot states in a row" in log and "non_finite" in log
    robot.send_signal(signal.SIGINT)
    _out(robot)
    rec = json.loads((tmp_path / "robot.json").read_text())
    # nothing non-finite ever reached the robot, and it was left at 0 N m
    assert rec["dropped"]["non_finite"] == 0
    assert np.isfinite(np.array(rec["applied"])).all()
    assert np.array_equal(np.array(rec["applied"])[-1], np.zeros(4))


# Another controller side on the same robot: its node is up at once, its commands publisher once
# it reads a line on stdin.
_SECOND_SIDE = """
import sys, time, rclpy
from std_msgs.msg import Float64MultiArray
rclpy.init()
n = rclpy.create_node("second_controller_side")
print("up", flush=True)
sys.stdin.readline()
pub = n.create_publisher(Float64MultiArray, "effort_controller/commands", 10)
print("publisher", flush=True)
while True:
    time.sleep(0.1)
"""


def _second_side(procs, env) -> subprocess.Popen:
    p = _start(procs, [sys.executable, "-c", _SECOND_SIDE], env, stdin=subprocess.PIPE)
    _read_until(p, "up")
    return p


def _publish(p: subprocess.Popen) -> None:
    p.stdin.write("go\n")
    p.stdin.flush()
    _read_until(p, "publisher")


def _read_until(p: subprocess.Popen, word: str) -> None:
    """The helper's stdout up to its line ``word``: its stderr shares the pipe, and Fast DDS may
    log a line first (seen: an SHM port error, harmless with the UDPv4 transport)."""
    seen = []
    for line in p.stdout:
        if line.strip() == word:
            return
        seen.append(line)
    raise AssertionError(f"no {word!r} from the second controller side: {''.join(seen)[-2000:]}")


def _wait_active(mgr: subprocess.Popen, lines: list, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = mgr.stdout.readline()
        lines.append(line)
        if "active: commanding" in line:
            return
        assert line, "".join(lines)[-3000:]
    raise AssertionError("".join(lines)[-3000:])


@pytest.mark.ros
def test_a_second_publisher_on_the_commands_topic_is_refused_at_activation(
    tmp_path, ros_env, procs
):
    robot = _robot(procs, ros_env, tmp_path, 2.0)
    other = _second_side(procs, ros_env)
    _publish(other)
    time.sleep(1.5)  # discovery
    mgr = _manager(procs, ros_env, FILES, "t_end_s:=2.0")
    log = _out(mgr, timeout=60)
    for p in (robot, other):
        p.send_signal(signal.SIGINT)
        _out(p)
    assert mgr.returncode == 3, log[-3000:]
    assert "second_controller_side" in log and "refusing to activate" in log, log[-3000:]


@pytest.mark.ros
def test_a_second_publisher_during_the_run_stops_it_with_the_safe_command(
    tmp_path, ros_env, procs
):
    robot = _robot(procs, ros_env, tmp_path, 4.0)
    other = _second_side(procs, ros_env)  # up and discovered before the run; no publisher yet
    mgr = _manager(procs, ros_env, FILES, "t_end_s:=4.0")
    lines: list = []
    _wait_active(mgr, lines)
    time.sleep(0.3)
    _publish(other)
    log = "".join(lines) + _out(mgr, timeout=60)
    for p in (other, robot):
        p.send_signal(signal.SIGINT)
        _out(p)
    assert mgr.returncode == 3, log[-3000:]
    assert "during the run" in log and "second_controller_side" in log, log[-3000:]
    rec = json.loads((tmp_path / "robot.json").read_text())
    assert np.array_equal(np.array(rec["applied"])[-1], np.zeros(4))


@pytest.mark.ros
def test_a_robot_at_another_rate_is_refused_naming_both_rates(tmp_path, ros_env, procs):
    robot = _robot(procs, ros_env, tmp_path, 2.0, "--rate-hz", "500")
    mgr = _manager(procs, ros_env, FILES, "t_end_s:=2.0")
    log = _out(mgr, timeout=60)
    robot.send_signal(signal.SIGINT)
    _out(robot)
    assert mgr.returncode == 3, log[-3000:]
    rate = re.search(r"the robot publishes at ([0-9.]+) Hz", log)
    assert rate and abs(float(rate.group(1)) - 500.0) < 5.0, log[-3000:]
    assert "1000.0 Hz" in log and "refusing to activate" in log


@pytest.mark.ros
def test_a_bad_controller_parameter_fails_configure_naming_file_key_and_value(
    tmp_path, ros_env, procs
):
    bad = tmp_path / "bad.yaml"
    bad.write_text("arm2_joint1_controller:\n  ros__parameters:\n    pi_sf_du_N_m: -40.0\n")
    mgr = _manager(procs, ros_env, FILES + [str(bad)])
    log = _out(mgr, timeout=60)
    assert mgr.returncode == 2, log[-3000:]
    assert "configure failed" in log and str(bad) in log
    assert "pi_sf_du_N_m" in log and "-40" in log
