"""What one more reader costs a writer: CPU per ``publish`` of a ``WrenchStamped`` (reliable
``DATA_QOS`` writer) with no reader, with a ``VIEW_QOS`` reader in the same process (the composed
graph's live view) and with one in another process (the separate graph's collector). The
numbers behind docs/results.md, "The live view". Not a test.

    python -m tools.reader_cost [--n 20000] [--domain-id 231]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

CHILD = """
import rclpy, time
from rclpy.node import Node
from geometry_msgs.msg import WrenchStamped
from dualarm_msgs_util.qos import VIEW_QOS
rclpy.init()
n = Node('view')
n.create_subscription(WrenchStamped, 'w', lambda m: None, VIEW_QOS, raw=True)
time.sleep(60)
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="publishes per case")
    ap.add_argument("--domain-id", type=int, default=231)
    a = ap.parse_args(argv)
    from dualarm_msgs_util.dds import graph_env

    env = dict(os.environ, **graph_env(a.domain_id))
    os.environ.update(env)
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node

    from dualarm_msgs_util.qos import DATA_QOS, VIEW_QOS

    rclpy.init()
    node = Node("writer")
    pub = node.create_publisher(WrenchStamped, "w", DATA_QOS)

    def cpu_us() -> float:
        m = WrenchStamped()
        t0 = time.process_time()
        for i in range(a.n):
            pub.publish(m)
            if i % 50 == 0:
                time.sleep(0.001)  # a graph publishes in bursts, not in a tight loop
        return (time.process_time() - t0) / a.n * 1e6

    def wait_matched(n: int) -> None:
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() < n and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)

    print(f"no reader: {cpu_us():.1f} us of CPU per publish")
    view = Node("view")
    sub = view.create_subscription(WrenchStamped, "w", lambda m: None, VIEW_QOS, raw=True)
    wait_matched(1)
    print(f"a reader in this process: {cpu_us():.1f} us")
    view.destroy_subscription(sub)
    child = subprocess.Popen([sys.executable, "-c", CHILD], env=env)
    try:
        wait_matched(1)
        print(f"a reader in another process: {cpu_us():.1f} us")
    finally:
        child.kill()
        child.wait()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
