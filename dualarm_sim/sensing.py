"""Simulated fingertip force/torque sensors (every plant model). No rclpy.

Each arm carries a 6-axis force/torque sensor at its tip point, fixed to link 2. Its frame
(``frame_id`` ``arm1_tip`` / ``arm2_tip``): origin at the tip point (the end of link 2, the
paper's contact point), x along link 2 pointing out of the tip, z = the world z (up, out of the
arms' plane), y = z x x. In the world frame the sensor is rotated by theta = q_1 + q_2 of its arm
about z.

A reading is the wrench the *load exerts on the tip* (what a wrist sensor between link and finger
measures, up to the sign convention of a particular device): force (N) and its moment about the tip
point (N m), averaged over the last control period (t_{k-1}, t_k], as the plant's ``tip_wrench()``
returns it; it is published with the state s_k, stamped t_k; 0 at k = 0. Optional Gaussian noise,
seeded per step: ``default_rng([seed, k])``, like the disturbance noise.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_msgs_util.names import TIP_FRAMES  # frame_id of the sensor of arm 1 and arm 2

__all__ = ["TIP_FRAMES", "TipWrenchSensor", "sensor_to_world", "world_to_sensor"]


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sensor_to_world(wrench, q_arm) -> np.ndarray:
    """A (6,) wrench [f (N), m (N m)] in the tip sensor frame of an arm at joint angles ``q_arm``
    (2,) rad, in world axes (same origin, the tip point)."""
    w = np.asarray(wrench, dtype=float)
    R = _rot(float(q_arm[0]) + float(q_arm[1]))
    return np.concatenate([R @ w[0:3], R @ w[3:6]])


def world_to_sensor(wrench, q_arm) -> np.ndarray:
    """Inverse of :func:`sensor_to_world`."""
    w = np.asarray(wrench, dtype=float)
    Rt = _rot(float(q_arm[0]) + float(q_arm[1])).T
    return np.concatenate([Rt @ w[0:3], Rt @ w[3:6]])


class TipWrenchSensor:
    """Both tip sensors: the plant's averaged tip wrench plus optional seeded Gaussian noise.

    ``std_N`` (N) on each force component, ``std_N_m`` (N m) on each torque component; both 0:
    exact.
    """

    def __init__(self, std_N: float = 0.0, std_N_m: float = 0.0, seed: int = 0):
        if std_N < 0.0 or std_N_m < 0.0:
            raise ValueError(f"tip wrench noise std {std_N!r} N, {std_N_m!r} N m: must be >= 0")
        self.std = np.array([std_N] * 3 + [std_N_m] * 3)
        self.seed = int(seed)
        self.noisy = bool(std_N > 0.0 or std_N_m > 0.0)

    @classmethod
    def from_params(cls, params) -> "TipWrenchSensor":
        """From a :class:`~dualarm_sim.params.PlantParams`."""
        return cls(
            params.tip_wrench_noise_std_N,
            params.tip_wrench_noise_std_N_m,
            params.tip_wrench_noise_seed,
        )

    def measure(self, k: int, wrench) -> np.ndarray:
        """The (2, 6) reading published with state k from the plant's ``tip_wrench()`` (2, 6)."""
        w = np.array(wrench, dtype=float).reshape(2, 6)
        if self.noisy:
            w = w + np.random.default_rng([self.seed, int(k)]).standard_normal((2, 6)) * self.std
        return w
