"""Dynamics of one planar two-link arm in the form of the paper's Eqs. 3-6. No rclpy.

For arm ``arm`` (0: arm 1, joints alpha_1, alpha_2; 1: arm 2, joints alpha_3, alpha_4) with joint
angles q = (q1, q2) rad and velocities dq (rad/s)::

    M(q) ddq + C(q, dq) + B dq = tau + J(q)^T phi

    M = [[A1 + A2 + 2 A3 cos q2,  A2 + A3 cos q2],
         [A2 + A3 cos q2,         A2           ]]          kg m^2
    C = [-A3 sin q2 (dq2^2 + 2 dq1 dq2),  A3 sin q2 dq1^2]   N m  (Coriolis / centrifugal)
    B = diag(b1, b2)                                         N m s/rad (viscous joint friction)

with (A1, A2, A3) = ``RobotParams.A(arm)``, tau (2,) N m the sum of control and disturbance torques
and phi (2,) N the force the load exerts on the tip, in the world frame. The paper's contact terms
are
J^T phi with phi_1 = (F1, -Fs1y) on arm 1 and phi_2 = (-F2, -Fs2y) on arm 2 (MODEL-NOTES).

The functions taking ``robot`` are the readable reference form (numpy, (2,)/(2, 2) arrays).
:class:`ArmModel` is the same model in scalar float arithmetic, compiled (``kernels.py``, numba),
as the plant's inner integration loop runs it; tests check that the two agree, and both against
an independent Lagrangian derivation.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_msgs_util.robot import RobotParams
from dualarm_model import kernels as model_kernels
from dualarm_model.kinematics import ELBOW_SIGN, SHOULDER_CENTRE, WorkspaceError, jacobian

from . import kernels


def mass_matrix(robot: RobotParams, arm: int, q) -> np.ndarray:
    """Joint-space inertia matrix M(q) (2, 2) in kg m^2 of ``arm`` at angles ``q`` (2,) rad."""
    A1, A2, A3 = robot.A(arm)
    c2 = math.cos(q[1])
    m12 = A2 + A3 * c2
    return np.array([[A1 + A2 + 2.0 * A3 * c2, m12], [m12, A2]])


def bias(robot: RobotParams, arm: int, q, dq) -> np.ndarray:
    """Coriolis and centrifugal torques C(q, dq) (2,) in N m (left-hand side of Eqs. 3-6)."""
    _, _, A3 = robot.A(arm)
    s2 = math.sin(q[1])
    return np.array([-A3 * s2 * (dq[1] * dq[1] + 2.0 * dq[0] * dq[1]), A3 * s2 * dq[0] * dq[0]])


def damping(robot: RobotParams, arm: int) -> np.ndarray:
    """Viscous joint friction matrix B = diag(b) (2, 2) in N m s/rad."""
    return np.diag(np.asarray(robot.b[2 * arm : 2 * arm + 2], dtype=float))


def forward_dynamics(robot: RobotParams, arm: int, q, dq, tau, phi) -> np.ndarray:
    """Joint accelerations ddq (2,) rad/s^2 of ``arm``.

    q (2,) rad, dq (2,) rad/s, tau (2,) N m (control + disturbance torque), phi (2,) N the force
    the
    load exerts on the tip (world frame); it enters as J(q)^T phi.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    rhs = (
        np.asarray(tau, dtype=float)
        + jacobian(robot, arm, q).T @ np.asarray(phi, dtype=float)
        - bias(robot, arm, q, dq)
        - damping(robot, arm) @ dq
    )
    return np.linalg.solve(mass_matrix(robot, arm, q), rhs)


def kinetic_energy(robot: RobotParams, arm: int, q, dq) -> float:
    """Kinetic energy 0.5 dq^T M(q) dq (J) of ``arm``."""
    dq = np.asarray(dq, dtype=float)
    return 0.5 * float(dq @ mass_matrix(robot, arm, q) @ dq)


class ArmModel:
    """One arm's model in scalar float arithmetic (same equations as the functions above), compiled
    (``dualarm_sim.kernels``, numba): the kernels the plant's RK4 runs.

    All arguments are floats; angles rad, velocities rad/s, torques N m, forces N, positions m.
    """

    __slots__ = (
        "arm",
        "A1",
        "A2",
        "A3",
        "L1",
        "L2",
        "b1",
        "b2",
        "bx",
        "by",
        "elbow",
        "centre",
        "_c",
    )

    def __init__(self, robot: RobotParams, arm: int):
        self.arm = arm
        self.A1, self.A2, self.A3 = robot.A(arm)
        self.L1, self.L2 = float(robot.L[2 * arm]), float(robot.L[2 * arm + 1])
        self.b1, self.b2 = float(robot.b[2 * arm]), float(robot.b[2 * arm + 1])
        base = robot.base(arm)
        self.bx, self.by = float(base[0]), float(base[1])
        self.elbow = ELBOW_SIGN[arm]
        self.centre = SHOULDER_CENTRE[arm]
        self._c = np.ascontiguousarray(model_kernels.arm_constants(robot)[arm])

    def accel(self, q1, q2, w1, w2, t1, t2, fx, fy):
        """ddq (two floats) for torques (t1, t2) N m and a load force (fx, fy) N on the tip."""
        return kernels.arm_accel(self._c, q1, q2, w1, w2, t1, t2, fx, fy)

    def ik(self, x, y):
        """Joint angles (q1, q2) rad putting the tip at (x, y) m, on the arm's elbow branch.

        Same branch and shoulder range as ``dualarm_model.kinematics.ik``; raises WorkspaceError.
        """
        q1, q2, ok = model_kernels.arm_ik(self._c, x, y)
        if not ok:
            raise WorkspaceError(f"arm {self.arm + 1}: point ({x:.6g}, {y:.6g}) m is out of reach")
        return q1, q2

    def constrained_terms(self, q1, q2, vx, vy, t1, t2):
        """Pieces of the closed-chain reduced form for a tip moving with the load at (vx, vy) m/s.

        Returns (w1, w2, l11, l12, l22, h1, h2): joint velocities dq = J^-1 v (rad/s), the
        task-space inertia Lambda = J^-T M J^-1 (kg, symmetric) and h = Lambda Jdot dq + J^-T (tau
        - C - B dq) (N), so that the arm's tip force on the load obeys  Lambda p'' - h = phi (phi:
        load on tip).
        """
        return model_kernels.arm_constrained_terms(self._c, q1, q2, vx, vy, t1, t2)
