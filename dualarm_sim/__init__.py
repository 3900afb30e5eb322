"""dualarm_sim: Plant models and disturbances (no rclpy; the nodes are plant_node and
disturbance_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .params import PlantParams
from .plant import Event, Interaction, Plant, PlantState
from .plants import make_plant
from .disturbances import DisturbanceGenerator, DisturbanceOutput, DisturbanceParams
from .mujoco_plant import MujocoPlant, build_mjcf
from .sensing import TIP_FRAMES, TipWrenchSensor, sensor_to_world, world_to_sensor

__all__ = [
    "PlantParams",
    "Event",
    "Interaction",
    "Plant",
    "PlantState",
    "make_plant",
    "DisturbanceGenerator",
    "DisturbanceOutput",
    "DisturbanceParams",
    "MujocoPlant",
    "build_mjcf",
    "TIP_FRAMES",
    "TipWrenchSensor",
    "sensor_to_world",
    "world_to_sensor",
]
