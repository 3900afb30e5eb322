"""dualarm_sim: Plant models and disturbances (no rclpy; the nodes are plant_node and
disturbance_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .params import PlantParams
from .plant import Event, Interaction, Plant, PlantState, make_plant
from .disturbances import DisturbanceGenerator, DisturbanceOutput, DisturbanceParams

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
]
