"""dualarm_hardware: the controller side on a ros2_control robot (no rclpy here; the nodes are
controller_manager_node, effort_bridge_node and stamp_relay_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".controller_manager": ("ControllerManager", "ManagerSetup", "check_robot_rate"),
        ".effort_bridge": ("CommandGatherer", "EffortVector", "joint_order"),
        ".stamp_relay": ("StampRelay", "hardware_joints"),
    },
)
