"""Grip feed-forward for the closed-chain model (MODEL-NOTES §2). No rclpy.

With the load rigidly held, a torque ``J_i(q)^T h_i`` with ``h_1 = -h_2`` changes only the internal
(squeeze) force between the tips, never the motion. ``h_i`` is the force tip i exerts *on the load*
(statics: an arm whose tip pushes on its environment with ``h`` needs ``tau = J^T h``):

* arm 1 pushes the load's right face towards -x: ``h_1 = (-f, 0)``;
* arm 2 pushes the left face towards +x:         ``h_2 = (+f, 0)``.

Which squeeze f: the minimum-grip law (``load_reference.min_grip_forces``) gives F1, F2 with
``F2 - F1 = M x''``. That difference is the net force that *moves* the load; in the closed chain it
comes out of the dynamics (the tracking torques accelerate arms and load together), so the
feed-forward must not add it again. What no tracking torque provides is the internal force, and
the law says how much of it is needed: the smaller of the two normal forces,
``min(F1, F2) = sqrt(Fs_y^2 + (Mg/2)^2) / mu``, the squeeze at which the less-loaded contact just
holds (Eqs. 12-13 at equality). So ``f = grip_safety_factor * min(F1, F2)``; at rest it is
``Mg/(2 mu)`` = 18.39 N, the paper's residual force. Whether the closed chain then *keeps* both
F_i above that value depends on how its dynamics split ``M x''`` between the arms (uncontrolled by
per-joint controllers); the plant reports the friction margin.
"""

from __future__ import annotations

import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams

from dualarm_model.kinematics import jacobian
from dualarm_model.load_reference import min_grip_forces
from .params import TrajectoryParams


def grip_squeeze(robot: RobotParams, load_acc, safety_factor: float = 1.0) -> float:
    """Squeeze f (N) of the grip feed-forward for a load accelerating at ``load_acc`` (2,) m/s^2:
    ``safety_factor * min(F1, F2)`` of the minimum-grip law."""
    g = min_grip_forces(robot, load_acc)
    return float(safety_factor) * min(g.F1, g.F2)


def grip_tip_forces(squeeze: float) -> np.ndarray:
    """Forces (2, 2) N the tips exert on the load for squeeze f: rows h_1 = (-f, 0), h_2 = (+f,
    0)."""
    return np.array([[-squeeze, 0.0], [squeeze, 0.0]])


def grip_torques(robot: RobotParams, q, squeeze: float) -> np.ndarray:
    """Joint torques (4,) N m, JOINT_NAMES order, ``J_i(q_i)^T h_i`` for squeeze ``squeeze`` (N) at
    joint angles ``q`` (4,) rad."""
    q = np.asarray(q, dtype=float)
    h = grip_tip_forces(squeeze)
    tau = np.empty(4)
    for arm in (0, 1):
        tau[2 * arm : 2 * arm + 2] = jacobian(robot, arm, q[2 * arm : 2 * arm + 2]).T @ h[arm]
    return tau


class GripFeedForward:
    """Grip feed-forward of a task: zero before ``task.t_grasp`` and when disabled."""

    def __init__(self, robot: RobotParams, task: TaskParams, params: TrajectoryParams):
        self.robot = robot
        self.t_grasp = float(task.t_grasp)
        self.enabled = bool(params.grip_feedforward_enabled)
        self.factor = float(params.grip_safety_factor)

    def squeeze(self, t: float, load_acc) -> float:
        """Commanded squeeze f (N) at time t (s) for the load's reference acceleration (2,)
        m/s^2."""
        if not self.enabled or t < self.t_grasp:
            return 0.0
        return grip_squeeze(self.robot, load_acc, self.factor)

    def torques(self, t: float, q_ref, load_acc) -> np.ndarray:
        """Feed-forward torques (4,) N m at time t (s), evaluated at the joint references
        ``q_ref`` (4,) rad."""
        f = self.squeeze(t, load_acc)
        if f == 0.0:
            return np.zeros(4)
        return grip_torques(self.robot, q_ref, f)
