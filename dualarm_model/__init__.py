"""dualarm_model: The arms' kinematics, the load's reference motion, the rigid closed chain's
dynamics and the scene's markers (no rclpy).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .closed_chain import ClosedChainModel
from .kinematics import WorkspaceError, fk, ik, jacobian, jacobian_dot
from .load_reference import LoadReference, min_grip_forces
from .scene import FRAME_ID, NAMESPACES, Marker, SceneBuilder, friction_state, marker_steps

__all__ = [
    "WorkspaceError",
    "fk",
    "ik",
    "jacobian",
    "jacobian_dot",
    "LoadReference",
    "min_grip_forces",
    "FRAME_ID",
    "NAMESPACES",
    "Marker",
    "SceneBuilder",
    "friction_state",
    "marker_steps",
    "ClosedChainModel",
]
