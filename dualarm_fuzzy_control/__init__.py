"""dualarm_fuzzy_control: Mamdani inference and the per-joint PD / PI+PD fuzzy controllers (no
rclpy; the node is fuzzy_controller_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".fuzzy": ("FuzzySystem",),
        ".controller": ("ControlOutput", "FuzzyJointController"),
        ".params": ("ControllerParams", "GripParams"),
        ".grip_control": ("GripController", "GripOutput"),
    },
)
