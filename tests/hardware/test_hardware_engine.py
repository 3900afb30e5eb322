"""``dualarm-run --engine hardware``: the controller side (relay, trajectory, four controllers,
bridge) started, watched and stopped with one command, against the free-running stand-in robot
(``dualarm_hardware.free_running_robot``: a wall-clock update loop that holds the last command).

These check what the engine does, not how fast: timing targets live in ``make bench``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files, params_dir

BIN = Path(sys.executable).parent
# A robot at 1 kHz runs the 1 kHz tuning (docs/hardware.md)
T_END = 0.3
N = round(T_END / 0.001)


def _robot(
    tmp_path, env, procs, t_end=T_END, tail_s=0.3, side="manager", extra=()
) -> subprocess.Popen:
    files = default_param_files("paper_1khz") + [params_dir() / "hardware.yaml"]
    p = subprocess.Popen(
        [sys.executable, "-m", "dualarm_hardware.free_running_robot", "--no-fifo"]
        + ["--answers-from", side, *extra]
        + [a for f in files for a in ("--params-file", str(f))]
        + ["--t-end", repr(t_end), "--tail-s", repr(tail_s), "--max-wall-s", "90"]
        + ["--out", str(tmp_path / "robot.json")],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    procs.append(p)
    assert "ready" in p.stdout.readline()
    return p


def _finish(p: subprocess.Popen, path: Path) -> dict:
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0, out[-2000:]
    return json.loads(path.read_text())


@pytest.mark.ros
def test_one_command_runs_the_controller_side_to_t_end_and_leaves_the_robot_at_zero_torque(
    tmp_path, ros_env, ros_domain, procs
):
    robot = _robot(tmp_path, ros_env, procs)
    run = subprocess.run(
        [
            str(BIN / "dualarm-run"),
            "--engine",
            "hardware",
            "--controller",
            "pi_pd",
            "--scenario",
            "paper_1khz",
        ]
        + ["--t-end", repr(T_END), "--domain-id", str(ros_domain), "--no-progress"]
        + ["--out", str(tmp_path / "run")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    rec = _finish(robot, tmp_path / "robot.json")
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["engine"] == "hardware" and m["t_end"] == T_END
    r = m["runs"]["pi_pd"]
    relay, bridge = r["relay"], r["bridge"]
    # the relay made every robot state of the task one step, forwarded or (a backlog) counted
    assert relay["accepted"] == N + 1 and relay["published"] + relay["not_forwarded"] == N + 1
    assert bridge["sent"] > 0 and bridge["safe_sent"]["t_end"] == 1
    assert r["controllers"]["arm1_joint1_controller"]["answered"] > 0
    # the robot: it applied the graph's torques, then (after t_end) exactly zero, the bridge's
    # safe command -- not the last torque, which the JointGroupEffortController would hold
    applied = np.array(rec["applied"])
    assert rec["i0"] is not None and rec["vectors"] >= bridge["sent"] + 1  # + the safe command
    assert np.abs(applied[rec["i0"] : rec["i0"] + N]).max() > 0.0
    assert np.array_equal(applied[-1], np.zeros(4))
    # what the engine wrote: the series from the bag, the report with its figure
    assert (tmp_path / "run" / "timeseries_pi_pd.csv").exists()
    assert r["rows"] > 0 and r["steps"] == N + 1
    report = (tmp_path / "run" / "report_hardware.md").read_text()
    assert "Relay" in report and "command latency" in report
    assert (tmp_path / "run" / "figures" / "latency_pi_pd.png").exists()


@pytest.mark.ros
def test_a_hung_controller_gets_zero_torque_from_the_bridge_watchdog(tmp_path, ros_env, procs):
    """SIGSTOP one controller (separate processes): the bridge fills its joint with 0 N m after
    watchdog_s while the others go on; SIGCONT: its commands flow again."""
    from dualarm_bringup.hardware import run_hardware_graph

    t_end = 2.5
    robot = _robot(tmp_path, ros_env, procs, t_end=t_end, side="per_joint")
    stopped = {}

    relay_log = tmp_path / "run" / "logs" / "pi_pd" / "stamp_relay.log"

    def on_started(children):
        def pause():
            # From the relay's k = 0 (its log line), not from @@started, which the monitor sends
            # with the relay's once-a-second diagnostics: up to a second later. (What still fails
            # it, about 1 run in 5 here alone: a stall of the whole machine, the robot's own
            # period up to 334 ms, during the hang, when the bridge then finds every joint
            # silent. The wall-clock reruns are for that.)
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and "ready:" not in relay_log.read_text():
                time.sleep(0.01)
            time.sleep(0.3)
            c = children["arm2_joint1_controller"]
            os.kill(c.pid, signal.SIGSTOP)
            stopped["t"] = time.monotonic()
            time.sleep(0.5)  # 10 x watchdog_s
            os.kill(c.pid, signal.SIGCONT)

        threading.Thread(target=pause, daemon=True).start()

    res = run_hardware_graph(
        default_param_files("paper_1khz"),
        "pi_pd",
        tmp_path / "run",
        overrides={"/**": {"t_end_s": t_end}},
        domain_id=int(ros_env["ROS_DOMAIN_ID"]),
        controllers="per_joint",
        composed=False,
        record=False,
        progress=False,
        on_started=on_started,
    )
    rec = _finish(robot, tmp_path / "robot.json")
    assert "t" in stopped
    b = res.info["hardware"]["bridge"]
    assert b["watchdog_filled"] > 0
    applied = np.array(rec["applied"])
    j = JOINT_NAMES.index("arm2_joint1")
    others = [i for i in range(4) if i != j]
    # The robot's updates while the controller was stopped, from four watchdog_s (50 ms) after the
    # SIGSTOP to its SIGCONT (the robot's t_wall and the test's clock are both CLOCK_MONOTONIC;
    # the bridge times a joint's silence from when it took its last command, which on a loaded
    # machine can be 100 ms after it was sent: one run zeroed 74 % of the updates from 2 x).
    # The hung joint is zeroed on (nearly) every one of them; the others ran: some other joint's
    # command got through on most of them. (The monitor's @@started comes with the relay's
    # once-a-second diagnostics, so with t_end 1.2 s and a pause 0.3 s after it the hang often
    # fell after t_end, where every joint gets the safe command: this test failed 2 of 3 times.)
    t = np.array(rec["t_wall_s"])
    hung = (t > stopped["t"] + 0.2) & (t < stopped["t"] + 0.45)
    assert hung.sum() > 50, hung.sum()
    zeroed = (applied[hung, j] == 0.0).mean()
    others_ran = (np.abs(applied[hung][:, others]).max(axis=1) > 0.0).mean()
    assert zeroed > 0.8, (zeroed, others_ran)
    assert others_ran > 0.5, (zeroed, others_ran)


@pytest.mark.ros
@pytest.mark.parametrize(
    "side, who", [("manager", "fuzzy_controller_manager"), ("per_joint", "stamp_relay")]
)
def test_without_a_robot_the_run_fails_naming_who_waited(
    tmp_path, ros_env, ros_domain, procs, side, who
):
    run = subprocess.run(
        [
            str(BIN / "dualarm-run"),
            "--engine",
            "hardware",
            "--controllers",
            side,
            "--controller",
            "pd",
            "--scenario",
            "paper_1khz",
        ]
        + ["--t-end", "0.1", "--domain-id", str(ros_domain), "--no-progress", "--no-record"]
        + ["--robot-timeout", "2", "--out", str(tmp_path / "run")],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1
    assert who in run.stderr and "no robot state" in run.stderr, run.stderr[-2000:]
