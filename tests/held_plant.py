"""A closed-chain plant holding its load at a given state: the shared set-up of the grip and
closed-chain model tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from dualarm_sim.params import PlantParams
from dualarm_sim.plant import PlantState
from dualarm_sim.plants import make_plant


def held_plant(robot, task, load_pos=(0.3, 0.8), load_vel=(0.0, 0.0)):
    """The closed-chain plant, grasped, its load at ``load_pos`` (m) moving at ``load_vel``
    (m/s); q and dq follow from them."""
    plant = make_plant(
        robot, task, dataclasses.replace(PlantParams.default(), model="closed_chain")
    )
    plant.set_state(
        PlantState(
            t=2.5,
            k=5000,
            q=np.zeros(4),
            dq=np.zeros(4),
            load_pos=np.array(load_pos, dtype=float),
            load_vel=np.array(load_vel, dtype=float),
            grasped=True,
            released=False,
        )
    )
    return plant
