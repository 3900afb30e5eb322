"""dualarm_fuzzy_control: Mamdani inference and the per-joint PD / PI+PD fuzzy controllers (no
rclpy; the node is fuzzy_controller_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .fuzzy import FuzzySystem
from .controller import ControlOutput, FuzzyJointController
from .params import ControllerParams, GripParams
from .grip_control import GripController, GripOutput

__all__ = [
    "FuzzySystem",
    "ControlOutput",
    "FuzzyJointController",
    "ControllerParams",
    "GripParams",
    "GripController",
    "GripOutput",
]
