"""dualarm_bringup: the graph's launch (``dualarm-run``) and its parameter files (``params/``).

``run`` is the command; ``orchestrator`` starts the simulation graph and ``hardware`` the
controller side against a robot, both through the one launch loop; ``supervisor`` starts, watches
and stops every process; ``collector`` and ``hardware_monitor`` are the nodes that follow a run;
``composed`` puts a graph's nodes in one process; ``preflight`` checks a run's inputs before
anything starts. No rclpy at import (only the node modules import it).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".orchestrator": ("GraphError", "run_ros_graph"),
        ".hardware": ("run_hardware_graph",),
    },
)
