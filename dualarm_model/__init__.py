"""dualarm_model: The arms' kinematics, the load's reference motion, the rigid closed chain's
dynamics and the scene's markers (no rclpy).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".kinematics": ("WorkspaceError", "fk", "ik", "jacobian", "jacobian_dot"),
        ".load_reference": ("LoadReference", "min_grip_forces"),
        ".scene": (
            "FRAME_ID",
            "NAMESPACES",
            "Marker",
            "SceneBuilder",
            "friction_state",
            "marker_steps",
        ),
        ".closed_chain": ("ClosedChainModel",),
    },
)
