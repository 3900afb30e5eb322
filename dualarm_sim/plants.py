"""The plant of a model name: the one place that knows every plant model. No rclpy."""

from __future__ import annotations

from dualarm_msgs_util.robot import RobotParams, TaskParams

from .params import PlantParams
from .plant import ClosedChainPlant, PaperPlant, Plant


def make_plant(robot: RobotParams, task: TaskParams, params: PlantParams) -> Plant:
    """The plant of ``params.model``: "paper" -> PaperPlant, "closed_chain" -> ClosedChainPlant,
    "mujoco" -> :class:`dualarm_sim.mujoco_plant.MujocoPlant` (imports mujoco)."""
    if params.model == "paper":
        return PaperPlant(robot, task, params)
    if params.model == "closed_chain":
        return ClosedChainPlant(robot, task, params)
    if params.model == "mujoco":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant(robot, task, params)
    raise ValueError(f"plant model {params.model!r}: must be one of paper, closed_chain, mujoco")
