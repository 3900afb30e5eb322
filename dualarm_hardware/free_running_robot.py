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

import json
import math
import os
import signal
import sys
import time

from dualarm_hardware.robot_process import RobotProcess


class FreeRunningStandIn(RobotProcess):
    """The free-running stand-in; see the module doc."""

    NODE_NAME = "controller_manager"
    OUT_HELP = "JSON file for the run"

    @classmethod
    def add_arguments(cls, ap) -> None:
        ap.add_argument(
            "--rate-hz", type=float, default=None, help="update rate (default 1 / dt_s)"
        )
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
            help="fault injection: from this many updates after the first vector on, every "
            "state's positions are NaN (a broken encoder)",
        )
        ap.add_argument(
            "--answers-from",
            choices=("manager", "per_joint"),
            default="manager",
            help="the measurement harness: which state each vector answers, from the controller "
            "manager's final diagnostics (the robot stamp of each vector it wrote; nothing on "
            "its hot path) or from the four fuzzy/<joint>/command topics (the per-joint side)",
        )

    def run(self) -> int:
        """Set up, run the update loop until the end, then measure and write the run."""
        from .free_running import FreeRunningRobot

        self.load_plant()
        self.rate = self.args.rate_hz or 1.0 / self.task.dt
        self.period = 1.0 / self.rate
        self.loop = FreeRunningRobot(self.plant)
        self.fifo = self.ask_for_fifo()
        self.catch_signals()
        self.start_node()
        print(
            f"free_running_robot: ready, {self.rate:g} Hz on {self.args.state_topic}, {self.fifo}",
            flush=True,
        )
        try:
            self.update_loop()
        finally:
            self.executor.shutdown()
            self.shutdown()
        self.write_result()
        return 0

    def ask_for_fifo(self) -> str:
        """SCHED_FIFO 10 unless ``--no-fifo``; what the scheduler is, in words."""
        if self.args.no_fifo:
            return "off"
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            return "SCHED_FIFO 10"
        except (PermissionError, AttributeError, OSError) as exc:
            return f"not permitted ({exc.__class__.__name__})"

    def catch_signals(self) -> None:
        """SIGINT and SIGTERM end the loop (then the run is written)."""
        self.stop = {"sig": None}

        def on_signal(signum, _frame):
            self.stop["sig"] = signum

        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, on_signal)

    def start_node(self) -> None:
        """The node (the state publisher, the command vectors, the measurement harness) on an
        executor."""
        from sensor_msgs.msg import JointState

        from dualarm_msgs_util.qos import DATA_QOS
        from dualarm_msgs_util.runtime import make_executor

        node = self.create_node([])
        # The graph's data profile (reliable, volatile), as the lockstep stand-in; ros2_control's
        # own endpoints are reliable too (system default QoS, keep-last 10), so nothing changes
        # for the graph's side.
        self.state_pub = node.create_publisher(JointState, self.args.state_topic, DATA_QOS)
        self.use_robot_names()
        self.vec_arrival: list[tuple[int, float]] = []  # (updates done when it arrived, mono s)
        self.vec_data: list[list[float]] = []
        self.subscribe_commands(self.on_vector)
        self.subscribe_harness()
        self.executor = make_executor()
        self.executor.add_node(node)

    def on_vector(self, data) -> None:
        self.vec_arrival.append((len(self.loop.log.t_wall), time.monotonic()))
        self.vec_data.append(data.tolist())
        self.loop.on_vector(data)

    def subscribe_harness(self) -> None:
        """The measurement harness: which step each joint's torque answers (the four command
        topics, ``--answers-from per_joint``) and the relay's or the manager's diagnostics."""
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from dualarm_msgs_util.conversions import ns_of, parse_diagnostic
        from dualarm_msgs_util.names import DIAGNOSTICS_TOPIC, JOINT_NAMES, command_topic
        from dualarm_msgs_util.qos import DATA_QOS, DIAGNOSTICS_QOS

        node, task = self.node, self.task
        answered: list[dict[float, list[int]]] = [dict() for _ in JOINT_NAMES]
        self.answered = answered

        def on_joint_command(j: int, msg: JointState) -> None:
            if len(msg.effort) == 1:
                k = round(ns_of(msg.header.stamp) * 1e-9 / task.dt)
                answered[j].setdefault(float(msg.effort[0]), []).append(k)

        if self.args.answers_from == "per_joint":
            for j, joint in enumerate(JOINT_NAMES):
                node.create_subscription(
                    JointState,
                    command_topic(joint),
                    lambda m, j=j: on_joint_command(j, m),
                    DATA_QOS,
                )
        relay = {"first_in_stamp_ns": None, "done": False, "t_done": None, "answers": None}
        self.relay = relay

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

    def update_loop(self) -> None:
        """Every period (absolute deadlines): publish the state, apply the last vector; until
        ``--tail-s`` after the relay's t_end, a signal, or ``--max-wall-s``."""
        import numpy as np

        from dualarm_msgs_util.conversions import joint_state_msg
        from dualarm_msgs_util.names import JOINT_NAMES

        args, period, plant, ex = self.args, self.period, self.plant, self.executor
        relay = self.relay
        self.late = 0
        t_start = time.monotonic()
        t_next = t_start
        applied = np.zeros(len(JOINT_NAMES))
        engaged_for = None
        while self.stop["sig"] is None:
            while True:
                rem = t_next - time.monotonic()
                if rem <= 0.0:
                    break
                ex.spin_once(timeout_sec=rem)
            now = time.monotonic()
            if now - t_next > 0.5 * period:
                self.late += 1
            s = plant.state
            q_out = s.q
            if args.nan_after_updates is not None and self.loop.engaged:
                engaged_for = engaged_for + 1 if engaged_for is not None else 0
                if engaged_for >= args.nan_after_updates:
                    q_out = np.full(len(JOINT_NAMES), math.nan)
            vals = self.robot_values([q_out, s.dq, applied])
            stamp = time.time_ns()
            self.state_pub.publish(joint_state_msg(stamp, self.names, *vals))
            applied = self.loop.update(now, stamp).copy()
            t_next += period
            if now - t_next > 5 * period:  # far behind: do not burst to catch up
                t_next = now + period
            if relay["done"] and now - relay["t_done"] > args.tail_s:
                break
            if now - t_start > args.max_wall_s:
                print("free_running_robot: max wall time reached", file=sys.stderr, flush=True)
                break

    def first_update(self) -> int | None:
        """The update whose state became step 0 (the relay's ``first_in_stamp_ns``)."""
        if self.relay["first_in_stamp_ns"] is None:
            return None
        try:
            return self.loop.log.stamp_ns.index(self.relay["first_in_stamp_ns"])
        except ValueError:
            return None

    def vector_steps(self, i0: int | None) -> list[int]:
        """The step each vector answers (-1: none found).

        The manager's vectors arrive in the order it wrote them (reliable, one writer): vector m
        answers the state it names by its robot stamp; the safe commands after it name none.
        Without those stamps, the values are the controllers' commands, copied bit for bit; of
        the steps whose command has a value of the vector (a saturated fuzzy output can repeat
        a value), the newest one whose state was already published when the vector arrived."""
        answers, vec_step = self.relay["answers"], []
        if answers is not None:
            index = {s: i for i, s in enumerate(self.loop.log.stamp_ns)}
            for m in range(len(self.vec_data)):
                s_m = answers[m] if m < len(answers) else None
                i = index.get(s_m)
                vec_step.append(i - (i0 or 0) if i is not None else -1)
        for data, (arrived, _t) in zip(self.vec_data if answers is None else (), self.vec_arrival):
            latest = arrived - 1 - (i0 or 0)
            ks = [
                k
                for j, u in enumerate(data)
                if u != 0.0
                for k in self.answered[j].get(u, ())
                if k <= latest
            ]
            vec_step.append(max(ks) if ks else -1)
        return vec_step

    def summary(self, i0: int | None, ages):
        """:func:`.free_running.summarize` of the run against the reference (None without a
        step 0)."""
        if i0 is None:
            return None
        import numpy as np

        from dualarm_trajectory.params import TrajectoryParams
        from dualarm_trajectory.reference import TrajectoryGenerator

        from .free_running import summarize

        L, task = self.loop.log, self.task
        traj = TrajectoryGenerator(
            self.robot, task, TrajectoryParams.from_files(self.files, node="trajectory")
        )
        nk = len(L.q) - i0
        q_ref = np.array([traj.sample(min(k, task.n_steps) * task.dt).q for k in range(nk)])
        return summarize(
            L.fresh, ages, L.q, q_ref, i0, task.n_steps, task.dt, tuple(self.args.window_s)
        )

    def write_result(self) -> None:
        """``--out``: per update, per vector, and the summary."""
        import numpy as np

        from .free_running import command_ages

        L, task = self.loop.log, self.task
        i0 = self.first_update()
        vec_step = self.vector_steps(i0)
        ages = command_ages(np.array(vec_step), np.array(L.vector), i0 if i0 is not None else 0)
        summary = self.summary(i0, ages)
        periods = np.diff(np.array(L.t_wall)) if len(L.t_wall) > 1 else np.zeros(1)
        doc = {
            "rate_hz": self.rate,
            "dt_s": task.dt,
            "n_steps": task.n_steps,
            "scheduler": self.fifo,
            "i0": i0,
            "updates": len(L.t_wall),
            "late_updates": self.late,
            "vectors": len(self.vec_data),
            "dropped": self.dropped,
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
            "vector_arrival_update": [a for a, _ in self.vec_arrival],
            "vector_arrival_s": [t for _, t in self.vec_arrival],
            "vector_step": vec_step,
        }
        with open(self.args.out, "w") as fh:
            json.dump(doc, fh)
        print(
            f"free_running_robot: done, {len(L.t_wall)} updates, {len(self.vec_data)} vectors; "
            f"summary {summary}",
            flush=True,
        )


def main(argv=None) -> int:
    return FreeRunningStandIn.main(__doc__.splitlines()[0], argv)


if __name__ == "__main__":
    from dualarm_msgs_util.runtime import exit_now

    # Its record is written: no interpreter teardown, in which Python has given SIGINT back to
    # the default action, so that the stop's SIGINT would end it with -2 instead of 0.
    exit_now(main())
