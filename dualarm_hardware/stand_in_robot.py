"""A stand-in for a ros2_control robot, for tests/hardware/test_hardware_swap.py (its own process).

It speaks only what a ros2_control stack with ``joint_state_broadcaster`` and
``effort_controllers/JointGroupEffortController`` (named ``effort_controller``) speaks:
publishes ``/joint_states`` (sensor_msgs/JointState: name, position, velocity, effort) and
``/clock`` (as a simulated ros2_control robot does), subscribes ``/effort_controller/commands``
(std_msgs/Float64MultiArray, data in joint order; a vector with a non-finite value or the wrong
size is dropped, as the JointGroupEffortController drops it). Behind them: the core plant model
``dualarm_sim.plant`` with no disturbance torque.

Stepping is lockstep, like a simulator whose controller manager waits for the command of each
update: publish state k (stamp t_k = k dt), wait for one command vector, integrate dt with it
held. If no vector arrives within ``--resend-s`` the state is published again (the controllers
answer by stamp); ``--step-timeout-s`` ends the run with an error. It starts when it reads a line
on stdin (the test sends it once the graph is connected) and writes what it integrated to ``--out``
as JSON: t (N+1,), q, dq (N+1, 4) and u (N, 4), the torque applied over [t_k, t_k+1], and the
stamps it sent (ns).

``--wall-stamps`` makes it a *real* robot's broadcaster instead of a simulated one: each state is
stamped with the wall clock (``time.time_ns()``, about 1.7e9 s, plus ``--stamp-offset-s``), no
``/clock`` is published, and a state is never resent (a broadcaster never repeats a sample; with a
fresh stamp a repeat would be a new state to the stamp relay). ``--state-topic`` moves the state
(``/hardware/joint_states`` for the relay), ``--robot-names`` lists the joints as a broadcaster
with
its own order and an extra joint might (reversed, ``gripper_joint`` in the middle, its values NaN).

    python dualarm_hardware/stand_in_robot.py --params-file F ... --t-end 0.5 --out result.json
    python dualarm_hardware/stand_in_robot.py ... --wall-stamps --state-topic
    /hardware/joint_states --robot-names
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--params-file",
        action="append",
        default=[],
        help="ROS 2 params files (robot, task, plant)",
    )
    ap.add_argument("--t-end", type=float, default=None, help="override t_end_s (s)")
    ap.add_argument("--out", required=True, help="JSON file for the integrated run")
    ap.add_argument("--resend-s", type=float, default=0.2)
    ap.add_argument(
        "--wait-subscribers",
        type=int,
        default=0,
        help="after the start line, wait until /joint_states has this many matched subscribers",
    )
    ap.add_argument("--step-timeout-s", type=float, default=20.0)
    ap.add_argument(
        "--wall-stamps",
        action="store_true",
        help="stamp states with the wall clock (+ --stamp-offset-s), no /clock, no resends",
    )
    ap.add_argument(
        "--stamp-offset-s", type=float, default=0.0, help="added to wall-clock stamps (s)"
    )
    ap.add_argument(
        "--state-topic", default=None, help="topic of the states (default /joint_states)"
    )
    ap.add_argument(
        "--robot-names",
        action="store_true",
        help="joints reversed with an extra joint gripper_joint (NaN values) among them",
    )
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from dualarm_msgs_util.conversions import clock_msg, joint_state_msg
    from dualarm_msgs_util.names import (
        CLOCK_TOPIC,
        EFFORT_COMMANDS_TOPIC,
        JOINT_NAMES,
        JOINT_STATES_TOPIC,
    )
    from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS
    from dualarm_msgs_util.robot import RobotParams, TaskParams
    from dualarm_msgs_util.timing import stamp_ns, step_time
    from dualarm_sim.params import PlantParams
    from dualarm_sim.plants import make_plant

    files = args.params_file
    robot = RobotParams.from_files(files, node="plant")
    task = TaskParams.from_files(
        files, node="plant", overrides=None if args.t_end is None else {"t_end_s": args.t_end}
    )
    plant = make_plant(robot, task, PlantParams.from_files(files, node="plant"))
    plant.reset()
    n = task.n_steps

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("fake_hardware")
    clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
    state_pub = node.create_publisher(JointState, args.state_topic or JOINT_STATES_TOPIC, DATA_QOS)
    if args.robot_names:  # reversed, with a joint of the robot's own in the middle
        names = list(reversed(JOINT_NAMES))
        names.insert(2, "gripper_joint")
        order = [JOINT_NAMES.index(n) if n in JOINT_NAMES else None for n in names]
    else:
        names, order = list(JOINT_NAMES), None
    offset_ns = int(round(args.stamp_offset_s * 1e9))
    resend_s = math.inf if args.wall_stamps else args.resend_s

    def state_msg(k: int, s, applied) -> JointState:
        ns = time.time_ns() + offset_ns if args.wall_stamps else stamp_ns(k, task.dt)
        vals = [s.q, s.dq, applied]
        if order is not None:
            vals = [[math.nan if i is None else float(v[i]) for i in order] for v in vals]
        return joint_state_msg(ns, names, position=vals[0], velocity=vals[1], effort=vals[2])

    inbox: list[np.ndarray] = []
    dropped = {"size": 0, "non_finite": 0}

    def on_command(msg: Float64MultiArray) -> None:
        data = np.array(msg.data, dtype=float)
        if data.shape != (len(JOINT_NAMES),):
            dropped["size"] += 1
        elif not np.isfinite(data).all():
            dropped["non_finite"] += 1
        else:
            inbox.append(data)

    node.create_subscription(Float64MultiArray, EFFORT_COMMANDS_TOPIC, on_command, DATA_QOS)
    print("fake_hardware: ready", flush=True)
    sys.stdin.readline()  # the test says when the graph is connected
    t0 = time.monotonic()
    while (
        state_pub.get_subscription_count() < args.wait_subscribers
        or node.count_publishers(EFFORT_COMMANDS_TOPIC) < 1
    ):
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - t0 > args.step_timeout_s:
            print(
                "fake_hardware: error: subscribers/command publisher not matched",
                file=sys.stderr,
                flush=True,
            )
            return 3

    ts, qs, dqs, us, sent = [], [], [], [], []
    applied = np.zeros(len(JOINT_NAMES))
    zero = np.zeros(len(JOINT_NAMES))
    resends: list[int] = []
    try:
        for k in range(n + 1):
            s = plant.state
            ts.append(step_time(k, task.dt))
            qs.append(s.q.tolist())
            dqs.append(s.dq.tolist())
            msg = state_msg(k, s, applied)
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            sent.append(ns)
            if not args.wall_stamps:
                clock_pub.publish(clock_msg(ns))
            state_pub.publish(msg)
            if k == n:
                break
            t0 = last = time.monotonic()
            while not inbox:
                rclpy.spin_once(node, timeout_sec=0.05)
                now = time.monotonic()
                if now - t0 > args.step_timeout_s:
                    print(
                        f"fake_hardware: error: no command for step {k} (t = {ts[-1]:.6f} s) "
                        f"within "
                        f"{args.step_timeout_s} s",
                        file=sys.stderr,
                        flush=True,
                    )
                    return 3
                if not inbox and now - last > resend_s:
                    state_pub.publish(msg)
                    resends.append(k)
                    last = now
            u = inbox.pop(0)
            if inbox:  # one vector per state in lockstep; more means a state was answered twice
                print(
                    f"fake_hardware: error: {len(inbox) + 1} command vectors for step {k}",
                    file=sys.stderr,
                )
                return 4
            us.append(u.tolist())
            plant.step(u, zero)
            applied = u
        with open(args.out, "w") as f:
            json.dump(
                {
                    "t": ts,
                    "q": qs,
                    "dq": dqs,
                    "u": us,
                    "stamps_ns": sent,
                    "resends": resends,
                    "dropped": dropped,
                    "finite": all(math.isfinite(x) for row in qs for x in row),
                },
                f,
            )
        print(f"fake_hardware: done, {n} steps, resends at steps {resends}", flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
