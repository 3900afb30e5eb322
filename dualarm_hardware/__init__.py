"""dualarm_hardware: Adapters to a ros2_control robot (no rclpy; the nodes are effort_bridge_node
and stamp_relay_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .effort_bridge import CommandGatherer, EffortVector, joint_order
from .stamp_relay import StampRelay, hardware_joints

__all__ = [
    "CommandGatherer",
    "EffortVector",
    "joint_order",
    "StampRelay",
    "hardware_joints",
]
