"""A foreign publisher for the fault-injection tests: joins a running graph and publishes
well-formed messages that are not the graph's.

    python tests/intruder.py MODE [--count N] [--period-s S] [--t-end S] [--name NODE]

It waits until the graph's first state (``/joint_states``) arrives, then creates its publisher and
publishes ``--count`` messages ``--period-s`` apart, each stamped relative to the newest state k
it has seen:

* ``cmd_future``: 1000 N m on arm1_joint1's command topic, stamped k + 30;
* ``cmd_past``:   the same, stamped max(k - 50, 0);
* ``cmd_now``:    the same, stamped k (what the plant waits for);
* ``state_future``: a state stamped k + 100;
* ``state_far``:  a state stamped t_end + 100 s.

Prints ``published N`` and exits 0. Runs on the ROS_DOMAIN_ID of its environment.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dualarm_msgs_util.names import JOINT_NAMES, JOINT_STATES_TOPIC, command_topic
from dualarm_msgs_util.qos import DATA_QOS

MODES = ("cmd_future", "cmd_past", "cmd_now", "state_future", "state_far")
DT = 0.001


def _stamp(msg: JointState, k: int) -> None:
    ns = int(round(k * DT * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=MODES)
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--period-s", type=float, default=0.005)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--name", default="intruder")
    ap.add_argument("--timeout-s", type=float, default=120.0)
    args = ap.parse_args(argv)
    rclpy.init()
    node = Node(args.name)
    newest = [-1]

    def on_state(m: JointState):
        k = int(round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / DT))
        newest[0] = max(newest[0], k)

    node.create_subscription(JointState, JOINT_STATES_TOPIC, on_state, DATA_QOS)
    print("ready", flush=True)  # its participant exists: a test may now expect discovery to see it
    if args.mode.startswith("cmd"):
        topic, names = command_topic(JOINT_NAMES[0]), [JOINT_NAMES[0]]
    else:
        topic, names = JOINT_STATES_TOPIC, list(JOINT_NAMES)
    t0 = time.monotonic()
    while newest[0] < 0 and time.monotonic() - t0 < args.timeout_s:
        rclpy.spin_once(node, timeout_sec=0.05)
    # The writer only once the graph runs: created earlier, the guards fail the run as soon as
    # discovery shows it, before a single foreign message was sent (nothing would be tested).
    pub = node.create_publisher(JointState, topic, DATA_QOS)
    sent = 0
    for _ in range(args.count):
        rclpy.spin_once(node, timeout_sec=0.0)
        k = newest[0]
        m = JointState()
        m.name = names
        if args.mode.startswith("cmd"):
            k = {"cmd_future": k + 30, "cmd_past": max(k - 50, 0), "cmd_now": k}[args.mode]
            m.effort = [1000.0]
        else:
            k = k + 100 if args.mode == "state_future" else int(round((args.t_end + 100.0) / DT))
            m.position, m.velocity, m.effort = [0.1] * 4, [0.0] * 4, [0.0] * 4
        _stamp(m, k)
        pub.publish(m)
        sent += 1
        time.sleep(args.period_s)
    print(f"published {sent}", flush=True)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
