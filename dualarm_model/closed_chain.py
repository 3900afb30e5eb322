"""The rigid closed chain as a model: the tip forces that joint torques cause while the load is
held. No rclpy.

With both tips rigidly on a translating load (MODEL-NOTES item 2), the reduced dynamics
``(M I + Lambda_1 + Lambda_2) p'' = h_1 + h_2`` give the load's acceleration and, with it, the
force ``phi_i = Lambda_i p'' - h_i`` the load exerts on each tip, an affine function of the joint
torques tau (``h_i`` holds ``J_i^-T tau_i``, the Coriolis, damping and ``J-dot q-dot`` terms). The
closed-chain plant integrates exactly this (``kernels.cc_solve``); the grip controller evaluates it
once per sample to predict the internal wrench of the joint controllers' commands, which it then
takes out (docs/controller.md, "Grip-force control").

Sign conventions as ``dualarm_fuzzy_control.grip_control``: F1, F2 > 0 squeeze, Fs1y, Fs2y the
in-plane friction forces on the load (N).
"""

from __future__ import annotations


import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams

from . import kernels
from .kinematics import WorkspaceError, jacobian

__all__ = ["ClosedChainModel"]


class ClosedChainModel:
    """The closed chain of ``robot`` holding its load (mass ``robot.load_mass``, width
    ``robot.d1``)."""

    def __init__(self, robot: RobotParams, task: TaskParams):
        self.robot = robot
        self._c = kernels.arm_constants(robot)
        self._tc = kernels.task_constants(robot, task)
        self._qw = np.empty(8)
        self._forces = np.empty(4)

    def load_state(self, q, dq) -> tuple[float, float, float, float]:
        """The load's position (m) and velocity (m/s), (px, py, vx, vy), from joint angles ``q``
        (4,) rad and rates ``dq`` (4,) rad/s: the mean of what the two tips say (their faces
        are d1 apart). In the rigid chain both say the same; on a compliant plant (MuJoCo) the mean
        is the best single guess."""
        c = self._c
        x1, y1 = kernels.arm_fk(c[0], float(q[0]), float(q[1]))
        x2, y2 = kernels.arm_fk(c[1], float(q[2]), float(q[3]))
        v = jacobian(self.robot, 0, q[0:2]) @ np.asarray(dq[0:2], dtype=float)
        v += jacobian(self.robot, 1, q[2:4]) @ np.asarray(dq[2:4], dtype=float)
        return 0.5 * (x1 + x2), 0.5 * (y1 + y2), 0.5 * float(v[0]), 0.5 * float(v[1])

    def face_forces(self, q, dq, tau) -> tuple[float, float, float, float]:
        """(F1, F2, Fs1y, Fs2y) N that joint torques ``tau`` (4,) N m cause at joint state ``q``
        (4,) rad, ``dq`` (4,) rad/s of the held load. Raises WorkspaceError when a face is out
        of reach."""
        px, py, vx, vy = self.load_state(q, dq)
        tau = np.asarray(tau, dtype=float)
        _, _, ok = kernels.cc_solve(self._c, self._tc, px, py, vx, vy, tau, self._qw, self._forces)
        if not ok:
            raise WorkspaceError(f"load at ({px:.6g}, {py:.6g}) m: a face is out of reach")
        f = self._forces
        return float(f[0]), float(f[1]), float(f[2]), float(f[3])

    def internal_wrench(self, q, dq, tau) -> tuple[float, float]:
        """(squeeze (F1 + F2)/2, shear (Fs1y - Fs2y)/2) in N that ``tau`` (4,) N m causes at
        ``q`` (4,) rad, ``dq`` (4,) rad/s."""
        F1, F2, Fs1y, Fs2y = self.face_forces(q, dq, tau)
        return 0.5 * (F1 + F2), 0.5 * (Fs1y - Fs2y)
