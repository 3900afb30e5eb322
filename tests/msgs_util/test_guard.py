"""PublisherGuard (dualarm_msgs_util/guard.py) in-process: real rclpy nodes in their own context.
What sealing waits for is said (``waiting``), so a graph that does not connect names it."""

from __future__ import annotations

import time

import rclpy

from patience import patient


def test_sealing_says_what_it_waits_for_until_the_expected_publisher_is_matched(ros_domain):
    from rclpy.node import Node
    from std_msgs.msg import String

    from dualarm_msgs_util.guard import PublisherGuard
    from dualarm_msgs_util.qos import DATA_QOS

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        listener = Node("listener", context=ctx)
        sub = listener.create_subscription(String, "/x", lambda _m: None, DATA_QOS)
        guard = PublisherGuard(listener, {"/x": ["talker"]})
        guard.watch("/x", sub)
        assert guard.check() is None and not guard.sealed
        assert guard.status()["waiting"] == (
            "/x: publishers [] in the graph, 0 matched, expected ['talker']"
        )
        talker = Node("talker", context=ctx)
        talker.create_publisher(String, "/x", DATA_QOS)
        deadline = time.monotonic() + patient(10.0)
        while not guard.sealed and time.monotonic() < deadline:
            assert guard.check() is None, guard.failure
            time.sleep(0.01)
        assert guard.sealed, guard.waiting
        assert guard.status()["sealed"] is True and guard.status()["waiting"] == ""
        talker.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
