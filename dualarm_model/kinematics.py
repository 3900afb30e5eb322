"""Kinematics of the two planar two-link arms (paper Eqs. 8-9). No rclpy.

``arm`` is 0 for arm 1 (base at (+d2/2, 0), joints arm1_joint1/2) and 1 for arm 2 (base at
(-d2/2, 0), joints arm2_joint1/2). ``q`` is that arm's pair of joint angles (rad), shape (2,).
Elbow branches: arm 1 keeps q[1] > 0, arm 2 keeps q[1] < 0 (the signs of the initial angles).
Arm 1's shoulder angle is returned in (-pi, pi], arm 2's in (0, 2 pi], so that arm 2, which starts
at pi, never wraps.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_msgs_util.robot import RobotParams

ELBOW_SIGN = (1.0, -1.0)
SHOULDER_CENTRE = (0.0, math.pi)


class WorkspaceError(ValueError):
    """A point the arm cannot reach."""


def _links(robot: RobotParams, arm: int) -> tuple[float, float]:
    return float(robot.L[2 * arm]), float(robot.L[2 * arm + 1])


def fk(robot: RobotParams, arm: int, q) -> np.ndarray:
    """Tip position (2,) in m of ``arm`` at joint angles ``q`` (2,) rad."""
    L1, L2 = _links(robot, arm)
    b = robot.base(arm)
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [
            b[0] + L1 * math.cos(q1) + L2 * math.cos(q12),
            b[1] + L1 * math.sin(q1) + L2 * math.sin(q12),
        ]
    )


def elbow_position(robot: RobotParams, arm: int, q) -> np.ndarray:
    """Position (2,) in m of the elbow joint of ``arm``."""
    L1, _ = _links(robot, arm)
    b = robot.base(arm)
    return np.array([b[0] + L1 * math.cos(q[0]), b[1] + L1 * math.sin(q[0])])


def jacobian(robot: RobotParams, arm: int, q) -> np.ndarray:
    """Tip Jacobian d(tip)/dq (2, 2) in m/rad."""
    L1, L2 = _links(robot, arm)
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def jacobian_dot(robot: RobotParams, arm: int, q, dq) -> np.ndarray:
    """Time derivative of :func:`jacobian` (2, 2) in m/(rad s) at velocities ``dq`` (2,) rad/s."""
    L1, L2 = _links(robot, arm)
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w1, w12 = dq[0], dq[0] + dq[1]
    return np.array(
        [
            [-L1 * c1 * w1 - L2 * c12 * w12, -L2 * c12 * w12],
            [-L1 * s1 * w1 - L2 * s12 * w12, -L2 * s12 * w12],
        ]
    )


def singularity_margin(robot: RobotParams, arm: int, q) -> float:
    """|sin(elbow angle)|: 0 at a singularity (arm stretched or folded), 1 at a right angle."""
    return abs(math.sin(q[1]))


def ik(robot: RobotParams, arm: int, p) -> np.ndarray:
    """Joint angles (2,) rad that put ``arm``'s tip at ``p`` (2,) m, on the arm's elbow branch.

    Raises WorkspaceError when ``p`` is out of reach.
    """
    L1, L2 = _links(robot, arm)
    b = robot.base(arm)
    rx, ry = p[0] - b[0], p[1] - b[1]
    r2 = rx * rx + ry * ry
    c2 = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= c2 <= 1.0:
        raise WorkspaceError(
            f"arm {arm + 1}: point ({p[0]:.6g}, {p[1]:.6g}) m is at {math.sqrt(r2):.6g} m from "
            f"the base; "
            f"reach is [{abs(L1 - L2):.6g}, {L1 + L2:.6g}] m"
        )
    q2 = ELBOW_SIGN[arm] * math.acos(c2)
    q1 = math.atan2(ry, rx) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    centre = SHOULDER_CENTRE[arm]
    q1 = centre + math.remainder(q1 - centre, 2.0 * math.pi)
    if q1 <= centre - math.pi:
        q1 += 2.0 * math.pi
    return np.array([q1, q2])
