"""GraphNode (dualarm_msgs_util/runtime.py) in-process: a real rclpy node in its own context."""

from __future__ import annotations

import time

import rclpy

from dualarm_msgs_util.conversions import labelled_msg
from dualarm_msgs_util.layouts import TERMS_FIELDS
from dualarm_msgs_util.param_files import default_param_files


def test_a_first_message_waits_for_its_own_topic_only(ros_domain):
    """GraphNode.send: the command goes out as soon as its subscriber is matched, while the terms
    (nobody subscribed) wait for theirs -- a topic without readers holds back no other topic."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from dualarm_fuzzy_control.fuzzy_controller_node import FuzzyControllerNode
    from dualarm_msgs_util.conversions import joint_state_msg
    from dualarm_msgs_util.qos import DATA_QOS
    from dualarm_bringup.orchestrator import ros_args

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = FuzzyControllerNode(
            ros_args("arm1_joint1_controller", default_param_files("paper"), {}), context=ctx
        )
        got = []
        other = Node("listener", context=ctx)
        other.create_subscription(JointState, node.pub_cmd.topic_name, got.append, DATA_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(other)
        t0 = time.monotonic()
        while not node._matched(node.pub_cmd) and time.monotonic() - t0 < 10.0:
            ex.spin_once(timeout_sec=0.01)
        node.send(node.pub_terms, labelled_msg(TERMS_FIELDS, [0.0] * 6))
        node.send(node.pub_cmd, joint_state_msg(0, ["arm1_joint1"], effort=[1.5]))
        assert node.pub_cmd in node._ready_pubs and list(node._pending) == [node.pub_terms]
        t0 = time.monotonic()
        while not got and time.monotonic() - t0 < 10.0:
            ex.spin_once(timeout_sec=0.01)
        assert [list(m.effort) for m in got] == [[1.5]]
        assert node.pub_terms in node._pending  # still waiting (up to MATCH_WAIT_S) for a reader
        ex.shutdown()
        node.destroy_node()
        other.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
