"""dualarm_trajectory: Load reference, approach and joint references, grip feed-forward (no rclpy;
the node is trajectory_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".params": ("TrajectoryParams",),
        ".reference": ("Reference", "TrajectoryError", "TrajectoryGenerator"),
        ".grip": ("GripFeedForward",),
    },
)
