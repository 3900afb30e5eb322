"""``effort_bridge_node``: the four joint commands -> ros2_control's JointGroupEffortController.

Subscribes ``/fuzzy/<joint>/command`` (sensor_msgs/JointState, name = [joint], effort = [u] N m,
stamped with the ``/joint_states`` it answers) for every joint and publishes one
``std_msgs/Float64MultiArray`` per answered state on ``/effort_controller/commands``, ``data`` in
the order of the ``joints`` parameter (that of the effort_controller), ``layout.dim[0].label`` the
same joint names. The gathering rules (complete set by stamp, the ``missing_command_policy`` on
timeout, non-finite = missing) are in :mod:`dualarm_hardware.effort_bridge`.

Run alone::

    effort_bridge_node --ros-args --params-file params/hardware.yaml
    ros2 run dualarm_hardware effort_bridge_node --ros-args --params-file params/hardware.yaml

See docs/hardware.md for the whole hardware swap.
"""

from __future__ import annotations

import sys
import time

from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import MessageError, labelled_msg, ns_of
from dualarm_msgs_util.names import EFFORT_COMMANDS_TOPIC, JOINT_NAMES, command_topic
from dualarm_msgs_util.qos import DATA_QOS
from dualarm_msgs_util.runtime import GraphNode, main_for

from .effort_bridge import (
    BRIDGE_NODE,
    EFFORT_BRIDGE_NODE_SCHEMA,
    CommandGatherer,
    EffortVector,
    joint_order,
)


class EffortBridgeNode(GraphNode):
    """Gathers the joint commands into the effort controller's command vector (see module doc).

    Parameters: ``EFFORT_BRIDGE_SCHEMA`` (``joints``, ``missing_command_policy``,
    ``command_timeout_s``).
    """

    SCHEMA = EFFORT_BRIDGE_NODE_SCHEMA
    ROLE = BRIDGE_NODE
    DEFAULT_NAME = BRIDGE_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        joints = tuple(v["joints"])
        joint_order(joints, where=f"parameter {self.get_name()}.joints")
        self.gatherer = CommandGatherer(
            joints, v["missing_command_policy"], v["command_timeout_s"]
        )
        self.sent = 0
        self._out = labelled_msg(joints, [0.0] * len(joints))
        self.pub = self.create_publisher(Float64MultiArray, EFFORT_COMMANDS_TOPIC, DATA_QOS)
        self.subs = [
            self.create_subscription(
                JointState, command_topic(j), lambda m, j=j: self._on_command(j, m), DATA_QOS
            )
            for j in JOINT_NAMES
        ]
        # Expiry runs on the steady clock: the timeout is about message latency, not sim time.
        period = min(max(v["command_timeout_s"] / 2.0, 0.0005), 0.05)
        self.timer = self.create_timer(
            period, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.diag_timer = self.create_timer(
            1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"gathering /fuzzy/<joint>/command -> {EFFORT_COMMANDS_TOPIC} [{', '.join(joints)}], "
            f"policy {self.gatherer.policy}, timeout {self.gatherer.timeout_s:g} s"
        )

    def _on_command(self, joint: str, msg: JointState) -> None:
        topic = command_topic(joint)
        if msg.name and list(msg.name) != [joint]:
            self.reject(
                topic,
                MessageError("names", f"expected name [{joint}] (or none), got {list(msg.name)}"),
            )
            return
        if len(msg.effort) != 1:
            self.reject(
                topic, MessageError("length", f"expected one effort, got {len(msg.effort)}")
            )
            return
        for vec in self.gatherer.add(
            joint, ns_of(msg.header.stamp), float(msg.effort[0]), time.monotonic()
        ):
            self._send(vec)

    def _on_timer(self) -> None:
        for vec in self.gatherer.expire(time.monotonic()):
            self.get_logger().warning(
                f"stamp {vec.stamp_ns} ns: no command from {', '.join(vec.filled)}; sent with "
                f"policy {self.gatherer.policy}",
                throttle_duration_sec=1.0,
            )
            self._send(vec)

    def _send(self, vec: EffortVector) -> None:
        # send(): the first vector waits until the effort controller's subscription is matched
        # (a volatile sample written before the match is lost, and a robot does not resend).
        self._out = labelled_msg(self.gatherer.joints, vec.data, self._out)
        self.send(self.pub, self._out)
        self.sent += 1

    def diagnostics(self) -> dict:
        return {**super().diagnostics(), "sent": self.sent, **self.gatherer.stats.as_dict()}

    def destroy_node(self):
        self.get_logger().info(f"stopped: {self.diagnostics()}")
        return super().destroy_node()


def main(argv=None) -> int:
    return main_for(EffortBridgeNode, argv)


if __name__ == "__main__":
    sys.exit(main())
