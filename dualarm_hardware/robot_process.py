"""What the two stand-in robots share (:mod:`.stand_in_robot`, lockstep;
:mod:`.free_running_robot`, wall-clock): their command line's common part, the plant behind
them, the joints in a robot's own order, the rclpy node and the command vector as a
``JointGroupEffortController`` takes it.

:class:`RobotProcess` is the base class of both: ``main(argv)`` parses the options (the common
ones, then the subclass's :meth:`~RobotProcess.add_arguments`) and calls the subclass's
:meth:`~RobotProcess.run`. rclpy is imported by the methods that need it, never at import.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable

import numpy as np

from dualarm_msgs_util.names import EFFORT_COMMANDS_TOPIC, JOINT_NAMES

#: The joint a robot's broadcaster lists among the arms' own (its values NaN).
EXTRA_JOINT = "gripper_joint"


def robot_joint_order() -> tuple[list[str], list[int | None]]:
    """The joints as a broadcaster with its own order lists them -- reversed, with
    :data:`EXTRA_JOINT` in the middle -- and, per name, its index in JOINT_NAMES (None: not
    ours)."""
    names = list(reversed(JOINT_NAMES))
    names.insert(2, EXTRA_JOINT)
    return names, [JOINT_NAMES.index(n) if n in JOINT_NAMES else None for n in names]


class RobotProcess:
    """A stand-in robot's process: options, plant, node and command intake; see the module doc.

    Subclasses set :attr:`NODE_NAME` and :attr:`OUT_HELP`, add their options in
    :meth:`add_arguments` and implement :meth:`run` (the exit code)."""

    #: The rclpy node's name.
    NODE_NAME = "robot"
    #: The help of ``--out``.
    OUT_HELP = "JSON file for the run"

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.files = args.params_file
        self.dropped = {"size": 0, "non_finite": 0}
        self.names: list[str] = list(JOINT_NAMES)
        self.order: list[int | None] | None = None
        self.node = None

    # ---- the command line ----------------------------------------------------------------------
    @classmethod
    def parser(cls, description: str) -> argparse.ArgumentParser:
        ap = argparse.ArgumentParser(description=description)
        ap.add_argument(
            "--params-file",
            action="append",
            default=[],
            help="ROS 2 params files (robot, task, plant)",
        )
        ap.add_argument("--t-end", type=float, default=None, help="override t_end_s (s)")
        ap.add_argument("--out", required=True, help=cls.OUT_HELP)
        cls.add_arguments(ap)
        return ap

    @classmethod
    def add_arguments(cls, ap: argparse.ArgumentParser) -> None:
        """The subclass's own options."""

    @classmethod
    def main(cls, description: str, argv=None) -> int:
        return cls(cls.parser(description).parse_args(argv)).run()

    def run(self) -> int:  # pragma: no cover - every subclass has its own
        raise NotImplementedError

    # ---- set-up --------------------------------------------------------------------------------
    def load_plant(self):
        """The robot's and the task's parameters (``--t-end`` overrides t_end_s) and the plant,
        reset: :attr:`robot`, :attr:`task`, :attr:`plant`."""
        from dualarm_msgs_util.robot import RobotParams, TaskParams
        from dualarm_sim.params import PlantParams
        from dualarm_sim.plants import make_plant

        ov = None if self.args.t_end is None else {"t_end_s": self.args.t_end}
        self.robot = RobotParams.from_files(self.files, node="plant")
        self.task = TaskParams.from_files(self.files, node="plant", overrides=ov)
        self.plant = make_plant(
            self.robot, self.task, PlantParams.from_files(self.files, node="plant")
        )
        self.plant.reset()
        return self.plant

    def use_robot_names(self) -> None:
        """List the joints in the robot's own order (:func:`robot_joint_order`)."""
        self.names, self.order = robot_joint_order()

    def robot_values(self, vals: list) -> list:
        """Vectors in JOINT_NAMES order as the robot lists them (NaN for a joint not ours)."""
        if self.order is None:
            return vals
        return [[math.nan if i is None else float(v[i]) for i in self.order] for v in vals]

    def create_node(self, rclpy_args: list[str] | None = None):
        """rclpy without its signal handlers (the process handles its own), and the node."""
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=rclpy_args, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(self.NODE_NAME)
        return self.node

    def subscribe_commands(self, on_vector: Callable[[np.ndarray], None]) -> None:
        """``effort_controller/commands``: a vector of the wrong size or with a non-finite value
        is dropped (counted in :attr:`dropped`), as the JointGroupEffortController drops it;
        ``on_vector`` gets every other."""
        from std_msgs.msg import Float64MultiArray

        from dualarm_msgs_util.qos import DATA_QOS

        def on_command(msg: Float64MultiArray) -> None:
            data = np.array(msg.data, dtype=float)
            if data.shape != (len(JOINT_NAMES),):
                self.dropped["size"] += 1
            elif not np.isfinite(data).all():
                self.dropped["non_finite"] += 1
            else:
                on_vector(data)

        self.node.create_subscription(
            Float64MultiArray, EFFORT_COMMANDS_TOPIC, on_command, DATA_QOS
        )

    def shutdown(self) -> None:
        import rclpy

        if self.node is not None:
            self.node.destroy_node()
        rclpy.try_shutdown()
