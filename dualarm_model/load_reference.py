"""The load's reference motion (paper Eqs. 29-30) and the minimum-grip force law (MODEL-NOTES §1).

Both the trajectory (joint references, grip feed-forward) and the plant's ``paper`` interaction
model use these, so they live here once. No rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams


class LoadReference:
    """x_M,r(t) = x_f + (x_i - x_f) exp(-a (t - t_g)^2) for t >= t_g, same for y; (x_i, y_i)
    before.

    Velocity and acceleration are analytic (m/s, m/s^2); all are zero/constant before t_g.
    """

    def __init__(self, task: TaskParams):
        self.p_i = np.array(task.load_initial, dtype=float)
        self.p_f = np.array(task.load_final, dtype=float)
        self.a = float(task.transport_rate)
        self.t_g = float(task.t_grasp)

    def position(self, t: float) -> np.ndarray:
        """Reference load centre (2,) m at time t (s)."""
        if t < self.t_g:
            return self.p_i.copy()
        s = t - self.t_g
        return self.p_f + (self.p_i - self.p_f) * math.exp(-self.a * s * s)

    def velocity(self, t: float) -> np.ndarray:
        """Reference load velocity (2,) m/s."""
        if t < self.t_g:
            return np.zeros(2)
        s = t - self.t_g
        return (self.p_i - self.p_f) * (-2.0 * self.a * s) * math.exp(-self.a * s * s)

    def acceleration(self, t: float) -> np.ndarray:
        """Reference load acceleration (2,) m/s^2. Jumps at t_g from 0 to -2 a (p_i - p_f)."""
        if t < self.t_g:
            return np.zeros(2)
        s = t - self.t_g
        return (
            (self.p_i - self.p_f)
            * (4.0 * self.a * self.a * s * s - 2.0 * self.a)
            * math.exp(-self.a * s * s)
        )


@dataclass(frozen=True)
class GripForces:
    """Contact forces of the minimum-grip law (N): F1, F2 >= 0 squeeze; Fs1y = Fs2y in-plane
    friction."""

    F1: float
    F2: float
    Fs1y: float
    Fs2y: float


def min_grip_forces(robot: RobotParams, load_acc) -> GripForces:
    """Minimum-grip distribution for a load accelerating at ``load_acc`` (2,) m/s^2.

    Fs1y = Fs2y = M y''/2 (Eq. 11 with Eq. 1), F2 - F1 = M x'' (Eq. 10), and the smaller squeeze
    just holds the load: min(F1, F2) = sqrt(Fs^2 + (Mg/2)^2) / mu (Eqs. 12-13 at equality).
    """
    M, g, mu = robot.load_mass, robot.g, robot.mu
    fs = 0.5 * M * float(load_acc[1])
    f_min = math.sqrt(fs * fs + (0.5 * M * g) ** 2) / mu
    dx = M * float(load_acc[0])  # F2 - F1
    if dx >= 0.0:
        return GripForces(F1=f_min, F2=f_min + dx, Fs1y=fs, Fs2y=fs)
    return GripForces(F1=f_min - dx, F2=f_min, Fs1y=fs, Fs2y=fs)
