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
:class:`ArmModel` is the same model in plain float arithmetic with the constants cached, for the
plant's inner integration loop (a few microseconds per evaluation instead of tens); tests check
that the two agree, and both against an independent Lagrangian derivation.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_msgs_util.robot import RobotParams
from dualarm_model.kinematics import ELBOW_SIGN, SHOULDER_CENTRE, WorkspaceError, jacobian

_TWO_PI = 2.0 * math.pi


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
    """One arm's model in plain float arithmetic (same equations as the functions above).

    Used by the plant's RK4 loop. All arguments are floats; angles rad, velocities rad/s, torques
    N m,
    forces N, positions m.
    """

    __slots__ = ("arm", "A1", "A2", "A3", "L1", "L2", "b1", "b2", "bx", "by", "elbow", "centre")

    def __init__(self, robot: RobotParams, arm: int):
        self.arm = arm
        self.A1, self.A2, self.A3 = robot.A(arm)
        self.L1, self.L2 = float(robot.L[2 * arm]), float(robot.L[2 * arm + 1])
        self.b1, self.b2 = float(robot.b[2 * arm]), float(robot.b[2 * arm + 1])
        base = robot.base(arm)
        self.bx, self.by = float(base[0]), float(base[1])
        self.elbow = ELBOW_SIGN[arm]
        self.centre = SHOULDER_CENTRE[arm]

    def accel(self, q1, q2, w1, w2, t1, t2, fx, fy):
        """ddq (two floats) for torques (t1, t2) N m and a load force (fx, fy) N on the tip."""
        L1, L2, A2, A3 = self.L1, self.L2, self.A2, self.A3
        s1, c1 = math.sin(q1), math.cos(q1)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        s2, c2 = math.sin(q2), math.cos(q2)
        # J^T phi
        g1 = (-L1 * s1 - L2 * s12) * fx + (L1 * c1 + L2 * c12) * fy
        g2 = -L2 * s12 * fx + L2 * c12 * fy
        r1 = t1 + g1 + A3 * s2 * (w2 * w2 + 2.0 * w1 * w2) - self.b1 * w1
        r2 = t2 + g2 - A3 * s2 * w1 * w1 - self.b2 * w2
        m11 = self.A1 + A2 + 2.0 * A3 * c2
        m12 = A2 + A3 * c2
        det = m11 * A2 - m12 * m12
        return (A2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def ik(self, x, y):
        """Joint angles (q1, q2) rad putting the tip at (x, y) m, on the arm's elbow branch.

        Same branch and shoulder range as ``dualarm_model.kinematics.ik``; raises WorkspaceError.
        """
        L1, L2 = self.L1, self.L2
        rx, ry = x - self.bx, y - self.by
        c2 = (rx * rx + ry * ry - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        if not -1.0 <= c2 <= 1.0:
            raise WorkspaceError(f"arm {self.arm + 1}: point ({x:.6g}, {y:.6g}) m is out of reach")
        q2 = self.elbow * math.acos(c2)
        q1 = math.atan2(ry, rx) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
        centre = self.centre
        q1 = centre + math.remainder(q1 - centre, _TWO_PI)
        if q1 <= centre - math.pi:
            q1 += _TWO_PI
        return q1, q2

    def constrained_terms(self, q1, q2, vx, vy, t1, t2):
        """Pieces of the closed-chain reduced form for a tip moving with the load at (vx, vy) m/s.

        Returns (w1, w2, l11, l12, l22, h1, h2): joint velocities dq = J^-1 v (rad/s), the
        task-space
        inertia Lambda = J^-T M J^-1 (kg, symmetric) and h = Lambda Jdot dq + J^-T (tau - C - B
        dq) (N),
        so that the arm's tip force on the load obeys  Lambda p'' - h = phi  (phi: load on tip).
        """
        L1, L2, A2, A3 = self.L1, self.L2, self.A2, self.A3
        s1, c1 = math.sin(q1), math.cos(q1)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        s2, c2 = math.sin(q2), math.cos(q2)
        j11, j12 = -L1 * s1 - L2 * s12, -L2 * s12
        j21, j22 = L1 * c1 + L2 * c12, L2 * c12
        det = j11 * j22 - j12 * j21  # = L1 L2 sin q2
        k11, k12, k21, k22 = j22 / det, -j12 / det, -j21 / det, j11 / det  # K = J^-1
        w1 = k11 * vx + k12 * vy
        w2 = k21 * vx + k22 * vy
        w12 = w1 + w2
        # Jdot dq: the tip's velocity-product acceleration
        ax = -L1 * c1 * w1 * w1 - L2 * c12 * w12 * w12
        ay = -L1 * s1 * w1 * w1 - L2 * s12 * w12 * w12
        m11 = self.A1 + A2 + 2.0 * A3 * c2
        m12 = A2 + A3 * c2
        # Lambda = K^T M K
        mk11 = m11 * k11 + m12 * k21
        mk12 = m11 * k12 + m12 * k22
        mk21 = m12 * k11 + A2 * k21
        mk22 = m12 * k12 + A2 * k22
        l11 = k11 * mk11 + k21 * mk21
        l12 = k11 * mk12 + k21 * mk22
        l22 = k12 * mk12 + k22 * mk22
        # tau - C - B dq
        r1 = t1 + A3 * s2 * (w2 * w2 + 2.0 * w1 * w2) - self.b1 * w1
        r2 = t2 - A3 * s2 * w1 * w1 - self.b2 * w2
        h1 = l11 * ax + l12 * ay + k11 * r1 + k21 * r2
        h2 = l12 * ax + l22 * ay + k12 * r1 + k22 * r2
        return w1, w2, l11, l12, l22, h1, h2
