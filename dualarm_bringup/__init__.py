"""dualarm_bringup: the graph's launch (``dualarm-run``) and its parameter files (``params/``).

``run`` is the command; ``orchestrator`` starts the simulation graph and ``hardware`` the
controller side against a robot, both through the one launch loop; ``supervisor`` starts, watches
and stops every process; ``collector`` and ``hardware_monitor`` are the nodes that follow a run;
``composed`` puts a graph's nodes in one process; ``preflight`` checks a run's inputs before
anything starts. No rclpy at import (only the node modules import it).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .orchestrator import GraphError, run_ros_graph
from .hardware import run_hardware_graph

__all__ = ["GraphError", "run_ros_graph", "run_hardware_graph"]
