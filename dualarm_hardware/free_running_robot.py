"""``free_running_robot``: a stand-in for a ros2_control robot that does not wait (tests, bench).

    python -m dualarm_hardware.free_running_robot --params-file F ... --out robot.json

What a controller manager at ``update_rate`` = 1 / dt_s with ``joint_state_broadcaster`` and
``effort_controllers/JointGroupEffortController`` does, on the wall clock (core and the exact
semantics: :mod:`.free_running`):

* every period (absolute deadlines on the monotonic clock, SCHED_FIFO when permitted) it publishes
  the state on ``/hardware/joint_states`` (sensor_msgs/JointState stamped with the wall clock, the
  joints in its own order -- reversed, with an extra ``gripper_joint`` whose values are NaN --,
  effort = the torque applied over the last period) and applies the last vector received on
  ``/effort_controller/commands`` (std_msgs/Float64MultiArray; wrong size or non-finite: dropped,
  as
  the JointGroupEffortController drops it) for one period; the plant is the project's
  (no disturbance), standing still until the first vector;
* it records per update whether a fresh vector arrived and, to measure the applied command's age,
  listens to the four ``/fuzzy/<joint>/command`` (a measurement harness: the robot's controller
  does not use them) and to the relay's ``/diagnostics`` (``first_in_stamp_ns``: which robot state
  became step 0);
* it stops ``--tail-s`` after the relay reported t_end (the torques applied then are recorded: the
  bridge's safe command), on SIGINT/SIGTERM, or after ``--max-wall-s``; then it writes ``--out``
  (JSON: per update t_wall_s, stamp_ns, q, dq, fresh, applied, vector; per vector its arrival
  update, arrival time and the step it answers; the summary of :func:`.free_running.summarize`).

It prints ``free_running_robot: ready`` once its endpoints exist and starts its loop at once (a
robot streams from activation).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--params-file",
        action="append",
        default=[],
        help="ROS 2 params files (robot, task, plant)",
    )
    ap.add_argument("--t-end", type=float, default=None, help="override t_end_s (s)")
    ap.add_argument("--out", required=True, help="JSON file for the run")
    ap.add_argument("--rate-hz", type=float, default=None, help="update rate (default 1 / dt_s)")
    ap.add_argument("--state-topic", default="/hardware/joint_states")
    ap.add_argument(
        "--tail-s",
        type=float,
        default=0.3,
        help="keep running this long after the relay's t_end (s)",
    )
    ap.add_argument("--max-wall-s", type=float, default=120.0)
    ap.add_argument(
        "--window-s",
        type=float,
        nargs=2,
        default=(0.0, 2.0),
        help="the summary's window of step time (s): the approach phase by default",
    )
    ap.add_argument("--no-fifo", action="store_true", help="do not ask for SCHED_FIFO")
    ap.add_argument(
        "--nan-after-updates",
        type=int,
        default=None,
        help="fault injection: from this many updates after the first vector on, every state's "
        "positions are NaN (a broken encoder)",
    )
    ap.add_argument(
        "--answers-from",
        choices=("manager", "per_joint"),
        default="manager",
        help="the measurement harness: which state each vector answers, from the controller "
        "manager's final diagnostics (the robot stamp of each vector it wrote; nothing on its "
        "hot path) or from the four fuzzy/<joint>/command topics (the per-joint side)",
    )
    args = ap.parse_args(argv)

    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from dualarm_msgs_util.conversions import joint_state_msg, ns_of, parse_diagnostic
    from dualarm_msgs_util.names import (
        DIAGNOSTICS_TOPIC,
        EFFORT_COMMANDS_TOPIC,
        JOINT_NAMES,
        command_topic,
    )
    from dualarm_msgs_util.qos import DATA_QOS, DIAGNOSTICS_QOS
    from dualarm_msgs_util.robot import RobotParams, TaskParams
    from dualarm_msgs_util.runtime import make_executor
    from dualarm_sim.params import PlantParams
    from dualarm_sim.plants import make_plant
    from dualarm_trajectory.params import TrajectoryParams
    from dualarm_trajectory.reference import TrajectoryGenerator

    from .free_running import FreeRunningRobot, command_ages, summarize

    files = args.params_file
    ov = None if args.t_end is None else {"t_end_s": args.t_end}
    robot_p = RobotParams.from_files(files, node="plant")
    task = TaskParams.from_files(files, node="plant", overrides=ov)
    plant = make_plant(robot_p, task, PlantParams.from_files(files, node="plant"))
    plant.reset()
    rate = args.rate_hz or 1.0 / task.dt
    period = 1.0 / rate
    robot = FreeRunningRobot(plant)

    fifo = "off"
    if not args.no_fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            fifo = "SCHED_FIFO 10"
        except (PermissionError, AttributeError, OSError) as exc:
            fifo = f"not permitted ({exc.__class__.__name__})"

    stop = {"sig": None}

    def on_signal(signum, _frame):
        stop["sig"] = signum

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("controller_manager")
    # The graph's data profile (reliable, volatile), as the lockstep stand-in; ros2_control's
    # own endpoints are reliable too (system default QoS, keep-last 10), so nothing changes for
    # the graph's side.
    state_pub = node.create_publisher(JointState, args.state_topic, DATA_QOS)
    names = list(reversed(JOINT_NAMES))
    names.insert(2, "gripper_joint")
    order = [JOINT_NAMES.index(n) if n in JOINT_NAMES else None for n in names]
    vec_arrival: list[tuple[int, float]] = []  # (updates done when it arrived, monotonic s)
    vec_data: list[list[float]] = []
    dropped = {"size": 0, "non_finite": 0}

    def on_command(msg: Float64MultiArray) -> None:
        data = np.array(msg.data, dtype=float)
        if data.shape != (len(JOINT_NAMES),):
            dropped["size"] += 1
            return
        if not np.isfinite(data).all():
            dropped["non_finite"] += 1
            return
        vec_arrival.append((len(robot.log.t_wall), time.monotonic()))
        vec_data.append(data.tolist())
        robot.on_vector(data)

    node.create_subscription(Float64MultiArray, EFFORT_COMMANDS_TOPIC, on_command, DATA_QOS)
    # measurement harness: which step each joint's torque answers
    answered: list[dict[float, list[int]]] = [dict() for _ in JOINT_NAMES]

    def on_joint_command(j: int, msg: JointState) -> None:
        if len(msg.effort) == 1:
            k = round(ns_of(msg.header.stamp) * 1e-9 / task.dt)
            answered[j].setdefault(float(msg.effort[0]), []).append(k)

    if args.answers_from == "per_joint":
        for j, joint in enumerate(JOINT_NAMES):
            node.create_subscription(
                JointState, command_topic(joint), lambda m, j=j: on_joint_command(j, m), DATA_QOS
            )
    relay = {"first_in_stamp_ns": None, "done": False, "t_done": None, "answers": None}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            # the relay's (per-joint controller side) or the manager's: which state was step 0
            if st.name.endswith(("stamp_relay", "controller_manager")):
                v = parse_diagnostic(st)
                if v.get("first_in_stamp_ns") is not None:
                    relay["first_in_stamp_ns"] = int(v["first_in_stamp_ns"])
                if v.get("answered_in_stamps_ns") is not None:
                    relay["answers"] = [int(x) for x in v["answered_in_stamps_ns"]]
                if v.get("done") and not relay["done"]:
                    relay["done"], relay["t_done"] = True, time.monotonic()

    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diag, DIAGNOSTICS_QOS)
    ex = make_executor()
    ex.add_node(node)
    print(f"free_running_robot: ready, {rate:g} Hz on {args.state_topic}, {fifo}", flush=True)

    late = 0
    t_start = time.monotonic()
    t_next = t_start
    applied = np.zeros(len(JOINT_NAMES))
    engaged_for = None
    try:
        while stop["sig"] is None:
            while True:
                rem = t_next - time.monotonic()
                if rem <= 0.0:
                    break
                ex.spin_once(timeout_sec=rem)
            now = time.monotonic()
            if now - t_next > 0.5 * period:
                late += 1
            s = plant.state
            q_out = s.q
            if args.nan_after_updates is not None and robot.engaged:
                engaged_for = engaged_for + 1 if engaged_for is not None else 0
                if engaged_for >= args.nan_after_updates:
                    q_out = np.full(len(JOINT_NAMES), math.nan)
            vals = [q_out, s.dq, applied]
            vals = [[math.nan if i is None else float(v[i]) for i in order] for v in vals]
            stamp = time.time_ns()
            state_pub.publish(joint_state_msg(stamp, names, *vals))
            applied = robot.update(now, stamp).copy()
            t_next += period
            if now - t_next > 5 * period:  # far behind: do not burst to catch up
                t_next = now + period
            if relay["done"] and now - relay["t_done"] > args.tail_s:
                break
            if now - t_start > args.max_wall_s:
                print("free_running_robot: max wall time reached", file=sys.stderr, flush=True)
                break
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    L = robot.log
    # step answered by each vector: the newest step any of its (non-zero) values answers
    i0 = None
    if relay["first_in_stamp_ns"] is not None:
        try:
            i0 = L.stamp_ns.index(relay["first_in_stamp_ns"])
        except ValueError:
            i0 = None
    # The step a vector answers: its values are the controllers' commands, copied bit for bit;
    # of the steps whose command has a value of the vector (a saturated fuzzy output can repeat a
    # value), the newest one whose state was already published when the vector arrived.
    vec_step = []
    if relay["answers"] is not None:
        # the manager's vectors arrive in the order it wrote them (reliable, one writer): vector m
        # answers the state it names by its robot stamp; the safe commands after it name none
        index = {s: i for i, s in enumerate(L.stamp_ns)}
        for m in range(len(vec_data)):
            s_m = relay["answers"][m] if m < len(relay["answers"]) else None
            i = index.get(s_m)
            vec_step.append(i - (i0 or 0) if i is not None else -1)
    for data, (arrived, _t) in zip(vec_data if relay["answers"] is None else (), vec_arrival):
        latest = arrived - 1 - (i0 or 0)
        ks = [
            k
            for j, u in enumerate(data)
            if u != 0.0
            for k in answered[j].get(u, ())
            if k <= latest
        ]
        vec_step.append(max(ks) if ks else -1)
    ages = command_ages(np.array(vec_step), np.array(L.vector), i0 if i0 is not None else 0)
    summary = None
    if i0 is not None:
        traj = TrajectoryGenerator(
            robot_p, task, TrajectoryParams.from_files(files, node="trajectory")
        )
        nk = len(L.q) - i0
        q_ref = np.array([traj.sample(min(k, task.n_steps) * task.dt).q for k in range(nk)])
        summary = summarize(
            L.fresh, ages, L.q, q_ref, i0, task.n_steps, task.dt, tuple(args.window_s)
        )
    periods = np.diff(np.array(L.t_wall)) if len(L.t_wall) > 1 else np.zeros(1)
    doc = {
        "rate_hz": rate,
        "dt_s": task.dt,
        "n_steps": task.n_steps,
        "scheduler": fifo,
        "i0": i0,
        "updates": len(L.t_wall),
        "late_updates": late,
        "vectors": len(vec_data),
        "dropped": dropped,
        "period_mean_s": float(periods.mean()),
        "period_max_s": float(periods.max()),
        "period_p99_s": float(np.percentile(periods, 99)),
        "summary": summary,
        "t_wall_s": L.t_wall,
        "stamp_ns": L.stamp_ns,
        "q": np.array(L.q).tolist(),
        "dq": np.array(L.dq).tolist(),
        "fresh": L.fresh,
        "applied": np.array(L.applied).tolist(),
        "vector": L.vector,
        "age": [None if not math.isfinite(a) else a for a in ages.tolist()],
        "vector_arrival_update": [a for a, _ in vec_arrival],
        "vector_arrival_s": [t for _, t in vec_arrival],
        "vector_step": vec_step,
    }
    with open(args.out, "w") as fh:
        json.dump(doc, fh)
    print(
        f"free_running_robot: done, {len(L.t_wall)} updates, {len(vec_data)} vectors; summary "
        f"{summary}",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
