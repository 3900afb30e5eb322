"""dualarm_trajectory: Load reference, approach and joint references, grip feed-forward (no rclpy;
the node is trajectory_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .params import TrajectoryParams
from .reference import Reference, TrajectoryError, TrajectoryGenerator
from .grip import GripFeedForward

__all__ = [
    "TrajectoryParams",
    "Reference",
    "TrajectoryError",
    "TrajectoryGenerator",
    "GripFeedForward",
]
