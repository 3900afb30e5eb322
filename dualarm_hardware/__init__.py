"""dualarm_hardware: the controller side on a ros2_control robot (no rclpy here; the nodes are
controller_manager_node, effort_bridge_node and stamp_relay_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .controller_manager import ControllerManager, ManagerSetup, check_robot_rate
from .effort_bridge import CommandGatherer, EffortVector, joint_order
from .stamp_relay import StampRelay, hardware_joints

__all__ = [
    "ControllerManager",
    "ManagerSetup",
    "check_robot_rate",
    "CommandGatherer",
    "EffortVector",
    "joint_order",
    "StampRelay",
    "hardware_joints",
]
