"""dualarm_sim: Plant models and disturbances (no rclpy; the nodes are plant_node and
disturbance_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".params": ("PlantParams",),
        ".plant": ("Event", "Interaction", "Plant", "PlantState"),
        ".plants": ("make_plant",),
        ".disturbances": ("DisturbanceGenerator", "DisturbanceOutput", "DisturbanceParams"),
        ".mujoco_plant": ("MujocoPlant", "build_mjcf"),
        ".sensing": ("TIP_FRAMES", "TipWrenchSensor", "sensor_to_world", "world_to_sensor"),
    },
)
