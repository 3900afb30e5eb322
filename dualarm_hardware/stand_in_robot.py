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
stamped with the wall clock (``time.time_ns()``, about 1.7e9 s, plus ``--stamp-offset-s``) and no
``/clock`` is published. A resent state keeps its stamp, so the stamp relay forwards it as the
same step again (DDS may lose the first sample to a reader whose side of the match lags: seen as
"no command for step 0" in about one run in four beside other graphs). ``--state-topic`` moves
the state (``/hardware/joint_states`` for the relay), ``--robot-names`` lists the joints as a
broadcaster with its own order and an extra joint might (reversed, ``gripper_joint`` in the
middle, its values NaN).

    python dualarm_hardware/stand_in_robot.py --params-file F ... --t-end 0.5 --out result.json
    python dualarm_hardware/stand_in_robot.py ... --wall-stamps --state-topic
    /hardware/joint_states --robot-names
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from dualarm_hardware.robot_process import RobotProcess


class StandInRobot(RobotProcess):
    """The lockstep stand-in; see the module doc."""

    NODE_NAME = "fake_hardware"
    OUT_HELP = "JSON file for the integrated run"

    @classmethod
    def add_arguments(cls, ap) -> None:
        ap.add_argument("--resend-s", type=float, default=0.2)
        ap.add_argument(
            "--wait-subscribers",
            type=int,
            default=0,
            help="after the start line, wait until /joint_states has this many matched "
            "subscribers",
        )
        ap.add_argument("--step-timeout-s", type=float, default=20.0)
        ap.add_argument(
            "--wall-stamps",
            action="store_true",
            help="stamp states with the wall clock (+ --stamp-offset-s), no /clock",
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

    def run(self) -> int:
        """Set up, wait for the start line and the graph, step to t_end, write the result."""
        self.load_plant()
        self.start_node()
        print("fake_hardware: ready", flush=True)
        try:
            sys.stdin.readline()  # the test says when the graph is connected
            code = self.wait_for_graph() or self.lockstep()
            if code:
                return code
            self.write_result()
            print(
                f"fake_hardware: done, {self.task.n_steps} steps, resends at steps {self.resends}",
                flush=True,
            )
            return 0
        finally:
            self.shutdown()

    def start_node(self) -> None:
        """The node: ``/clock``, the states, and the command vectors into :attr:`inbox`."""
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from dualarm_msgs_util.names import CLOCK_TOPIC, JOINT_STATES_TOPIC
        from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS

        args = self.args
        node = self.create_node()
        self.clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.state_pub = node.create_publisher(
            JointState, args.state_topic or JOINT_STATES_TOPIC, DATA_QOS
        )
        if args.robot_names:  # reversed, with a joint of the robot's own in the middle
            self.use_robot_names()
        self.offset_ns = int(round(args.stamp_offset_s * 1e9))
        self.resend_s = args.resend_s
        self.inbox: list[np.ndarray] = []
        self.subscribe_commands(self.inbox.append)

    def state_msg(self, k: int, s, applied):
        from dualarm_msgs_util.conversions import joint_state_msg
        from dualarm_msgs_util.timing import stamp_ns

        if self.args.wall_stamps:
            ns = time.time_ns() + self.offset_ns
        else:
            ns = stamp_ns(k, self.task.dt)
        vals = self.robot_values([s.q, s.dq, applied])
        return joint_state_msg(ns, self.names, position=vals[0], velocity=vals[1], effort=vals[2])

    def wait_for_graph(self) -> int:
        """Until the states have ``--wait-subscribers`` subscribers and the commands a
        publisher: 0, or 3 after ``--step-timeout-s``."""
        import rclpy

        from dualarm_msgs_util.names import EFFORT_COMMANDS_TOPIC

        t0 = time.monotonic()
        while (
            self.state_pub.get_subscription_count() < self.args.wait_subscribers
            or self.node.count_publishers(EFFORT_COMMANDS_TOPIC) < 1
        ):
            rclpy.spin_once(self.node, timeout_sec=0.05)
            if time.monotonic() - t0 > self.args.step_timeout_s:
                print(
                    "fake_hardware: error: subscribers/command publisher not matched",
                    file=sys.stderr,
                    flush=True,
                )
                return 3
        return 0

    def lockstep(self) -> int:
        """Publish state k, wait for its vector, integrate dt with it held; k = 0..N. 0, or the
        exit code of an error (3: no command in time, 4: more than one vector for a state)."""
        from dualarm_msgs_util.conversions import clock_msg
        from dualarm_msgs_util.names import JOINT_NAMES
        from dualarm_msgs_util.timing import step_time

        task, plant, n = self.task, self.plant, self.task.n_steps
        self.ts, self.qs, self.dqs, self.us, self.sent = [], [], [], [], []
        self.resends: list[int] = []
        applied = np.zeros(len(JOINT_NAMES))
        zero = np.zeros(len(JOINT_NAMES))
        for k in range(n + 1):
            s = plant.state
            self.ts.append(step_time(k, task.dt))
            self.qs.append(s.q.tolist())
            self.dqs.append(s.dq.tolist())
            msg = self.state_msg(k, s, applied)
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.sent.append(ns)
            if not self.args.wall_stamps:
                self.clock_pub.publish(clock_msg(ns))
            self.state_pub.publish(msg)
            if k == n:
                break
            code = self.wait_for_command(k, msg)
            if code:
                return code
            u = self.inbox.pop(0)
            if self.inbox:  # one vector per state in lockstep; more: a state answered twice
                print(
                    f"fake_hardware: error: {len(self.inbox) + 1} command vectors for step {k}",
                    file=sys.stderr,
                )
                return 4
            self.us.append(u.tolist())
            plant.step(u, zero)
            applied = u
        return 0

    def wait_for_command(self, k: int, msg) -> int:
        """Spin until a vector is in; the state again every ``--resend-s``; 3 after
        ``--step-timeout-s``."""
        import rclpy

        t0 = last = time.monotonic()
        while not self.inbox:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            now = time.monotonic()
            if now - t0 > self.args.step_timeout_s:
                print(
                    f"fake_hardware: error: no command for step {k} (t = {self.ts[-1]:.6f} s) "
                    f"within "
                    f"{self.args.step_timeout_s} s",
                    file=sys.stderr,
                    flush=True,
                )
                return 3
            if not self.inbox and now - last > self.resend_s:
                self.state_pub.publish(msg)
                self.resends.append(k)
                last = now
        return 0

    def write_result(self) -> None:
        with open(self.args.out, "w") as f:
            json.dump(
                {
                    "t": self.ts,
                    "q": self.qs,
                    "dq": self.dqs,
                    "u": self.us,
                    "stamps_ns": self.sent,
                    "resends": self.resends,
                    "dropped": self.dropped,
                    "finite": all(math.isfinite(x) for row in self.qs for x in row),
                },
                f,
            )


def main(argv=None) -> int:
    return StandInRobot.main(__doc__.splitlines()[0], argv)


if __name__ == "__main__":
    from dualarm_msgs_util.runtime import exit_now

    # Its record is written: no interpreter teardown, in which Python has given SIGINT back to
    # the default action, so that the stop's SIGINT would end it with -2 instead of 0.
    exit_now(main())
