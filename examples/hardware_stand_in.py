"""The controller side against a free-running stand-in robot, as on a ros2_control robot.

    python examples/hardware_stand_in.py                                   # 4 s at 1 kHz
    python examples/hardware_stand_in.py --t-end 0.3 --out /tmp/hw --domain-id 42

Starts the free-running stand-in (``dualarm_hardware.free_running_robot``: a wall-clock update
loop at 1 / dt_s that publishes ``/hardware/joint_states`` and holds the last vector of
``/effort_controller/commands``, as a controller manager with a JointGroupEffortController) as a
subprocess on its own ROS domain, runs the controller side against it with
``dualarm_bringup.run_hardware_graph`` (what ``dualarm-run --engine hardware`` runs: the
controller manager with the four fuzzy controllers and the reference; docs/hardware.md), and
prints the tracking error from the recorded bag. The robot is stopped and reaped on every path,
Ctrl-C included. The scenario ``paper_1khz_robot`` is tuned for the one update of delay such a
robot adds. On a real robot, start its drivers instead of the stand-in (docs/hardware.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from dualarm_bringup import GraphError, run_hardware_graph
from dualarm_msgs_util import JOINT_NAMES, default_param_files, params_dir

#: The robot's wall time to stop after SIGINT (it writes its record first), s.
ROBOT_STOP_S = 10.0


def start_robot(files, t_end_s: float, out: Path, env: dict) -> subprocess.Popen:
    """The stand-in robot's process (started; :func:`wait_ready` waits for its endpoints)."""
    return subprocess.Popen(
        [sys.executable, "-m", "dualarm_hardware.free_running_robot", "--no-fifo"]
        + [a for f in files for a in ("--params-file", str(f))]
        + ["--t-end", repr(t_end_s), "--max-wall-s", repr(10.0 * t_end_s + 60.0)]
        + ["--out", str(out / "robot.json")],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_ready(robot: subprocess.Popen, out: Path) -> None:
    """Until the robot printed that its endpoints exist; the rest of its output then goes to
    ``OUT/robot.log`` (read as it comes, so that a full pipe never blocks its loop)."""
    line = robot.stdout.readline()
    if "ready" not in line:
        raise RuntimeError(f"the stand-in robot did not start: {line.strip() or 'no output'}")
    print(line.strip())
    log = open(out / "robot.log", "w", buffering=1)
    threading.Thread(target=shutil.copyfileobj, args=(robot.stdout, log), daemon=True).start()


def stop_robot(robot: subprocess.Popen) -> int:
    """SIGINT (it ends its loop and writes its record), then SIGKILL; reaped either way."""
    if robot.poll() is None:
        robot.send_signal(signal.SIGINT)
        try:
            robot.wait(ROBOT_STOP_S)
        except subprocess.TimeoutExpired:
            robot.kill()
            robot.wait()
    return robot.returncode


def _interrupt(signum, _frame):
    # SIGTERM / SIGHUP end the run like Ctrl-C: the finally below stops the robot.
    raise KeyboardInterrupt


def main(argv=None) -> int:
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=4.0, help="end time, s (default 4)")
    ap.add_argument("--scenario", default="paper_1khz_robot", help="default paper_1khz_robot")
    ap.add_argument("--controller", choices=("pi_pd", "pd"), default="pi_pd")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of robot and run")
    ap.add_argument("--out", type=Path, default=Path("results/examples/hardware_stand_in"))
    args = ap.parse_args(argv)

    # one domain for both sides; by default one derived from the pid, as dualarm-run's
    domain = args.domain_id if args.domain_id is not None else 100 + os.getpid() % 100
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    files = default_param_files(args.scenario)
    args.out.mkdir(parents=True, exist_ok=True)
    robot = start_robot(files + [params_dir() / "hardware.yaml"], args.t_end, args.out, env)
    try:
        wait_ready(robot, args.out)
        res = run_hardware_graph(
            files,
            args.controller,
            args.out,
            overrides={"/**": {"t_end_s": args.t_end}},
            domain_id=domain,
            progress=sys.stderr.isatty(),
        )
    except (GraphError, RuntimeError) as exc:  # a node failed (named, with its log), or no robot
        print(f"hardware_stand_in: the run failed: {exc}", file=sys.stderr)
        return 1
    finally:  # also on Ctrl-C and on a failed run: no robot is left running
        code = stop_robot(robot)
    s = res.series
    # NaN where the controller side did not answer a state (it answers the newest only)
    e = np.nanmax(np.abs(np.column_stack([s[f"e_{j}"] for j in JOINT_NAMES])), axis=0)
    bridge = res.info["hardware"]["bridge"]
    print(f"robot exited {code}; {len(s['t_s'])} states recorded, {bridge['sent']} commands sent")
    print("max |e| rad: " + ", ".join(f"{j} {v:.3g}" for j, v in zip(JOINT_NAMES, e)))
    print(f"tracking error: {e.max():.6g} rad")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except KeyboardInterrupt:
        print("hardware_stand_in: interrupted; the robot and the controller side were stopped")
        raise SystemExit(130)
