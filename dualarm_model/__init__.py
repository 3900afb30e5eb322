"""dualarm_model: The arms' kinematics and the load's reference motion (no rclpy).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .kinematics import WorkspaceError, fk, ik, jacobian, jacobian_dot
from .load_reference import LoadReference, min_grip_forces

__all__ = [
    "WorkspaceError",
    "fk",
    "ik",
    "jacobian",
    "jacobian_dot",
    "LoadReference",
    "min_grip_forces",
]
