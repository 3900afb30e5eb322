"""Robot geometry and task parameters that several nodes share (they live in ``/**`` sections).

``params/robot.yaml`` holds the robot (paper Appendix), ``params/scenarios/*.yaml`` the task.
Imports without rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .params import ParamSpec, resolve_node_params

ROBOT_SCHEMA = (
    ParamSpec(
        "link_mass_kg",
        "double_array",
        [2.0] * 4,
        "mass of each link m_i (kg), joint order",
        min=0.0,
        exclusive_min=True,
        length=4,
    ),
    ParamSpec(
        "link_inertia_kg_m2",
        "double_array",
        [0.135] * 4,
        "inertia of each link about its centre I_i (kg m^2)",
        min=0.0,
        length=4,
    ),
    ParamSpec(
        "link_length_m",
        "double_array",
        [0.9] * 4,
        "length of each link L_i (m)",
        min=0.0,
        exclusive_min=True,
        length=4,
    ),
    ParamSpec(
        "link_com_m",
        "double_array",
        [0.36] * 4,
        "joint-to-centre-of-mass distance a_i (m)",
        min=0.0,
        length=4,
    ),
    ParamSpec(
        "joint_damping_N_m_s_rad",
        "double_array",
        [90.0] * 4,
        "viscous friction b_ii of each joint (N m s/rad)",
        min=0.0,
        length=4,
    ),
    ParamSpec("load_mass_kg", "double", 1.5, "load mass M (kg)", min=0.0, exclusive_min=True),
    ParamSpec(
        "friction_coefficient",
        "double",
        0.4,
        "dry friction coefficient mu between tips and load",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "load_width_m",
        "double",
        0.15,
        "distance d1 between the load's two contact faces (m)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "base_distance_m",
        "double",
        0.9,
        "distance d2 between the two arm bases (m); arm 1 at (+d2/2, 0)",
        min=0.0,
    ),
    ParamSpec(
        "gravity_m_s2",
        "double",
        9.81,
        "gravity g along -z (m/s^2); gives no joint torque in the horizontal plane",
        min=0.0,
    ),
)

TASK_SCHEMA = (
    ParamSpec(
        "dt_s",
        "double",
        0.001,
        "control period: every controller samples and the plant holds torques for dt (s)",
        min=0.0,
        exclusive_min=True,
        max=0.1,
    ),
    ParamSpec(
        "t_end_s", "double", 4.0, "end of the run in sim time (s)", min=0.0, exclusive_min=True
    ),
    ParamSpec(
        "t_grasp_s",
        "double",
        2.0,
        "time the tips reach the load faces and the grasp engages (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "initial_joint_positions_rad",
        "double_array",
        [0.0, 0.9 * math.pi, math.pi, -0.9 * math.pi],
        "joint angles at t = 0, at rest (rad), joint order",
        length=4,
    ),
    ParamSpec(
        "load_initial_m",
        "double_array",
        [0.3, 0.8],
        "load centre (x_i, y_i) before transport (m)",
        length=2,
    ),
    ParamSpec(
        "load_final_m",
        "double_array",
        [-0.3, 1.2],
        "load centre (x_f, y_f) after transport (m)",
        length=2,
    ),
    ParamSpec(
        "transport_rate_1_s2",
        "double",
        20.0,
        "rate a of the transport reference x_f + (x_i - x_f) exp(-a (t - t_grasp)^2) (1/s^2)",
        min=0.0,
        exclusive_min=True,
    ),
)


@dataclass(frozen=True)
class RobotParams:
    """Both arms and the load. Arrays are in joint order (arm1_joint1, arm1_joint2, arm2_joint1,
    arm2_joint2)."""

    m: np.ndarray  # (4,) kg
    inertia: np.ndarray  # (4,) kg m^2
    L: np.ndarray  # (4,) m
    a: np.ndarray  # (4,) m
    b: np.ndarray  # (4,) N m s/rad
    load_mass: float  # kg
    mu: float
    d1: float  # m, load width
    d2: float  # m, base distance
    g: float  # m/s^2

    @classmethod
    def from_values(cls, v) -> "RobotParams":
        arr = lambda k: np.array(v[k], dtype=float)  # noqa: E731
        return cls(
            m=arr("link_mass_kg"),
            inertia=arr("link_inertia_kg_m2"),
            L=arr("link_length_m"),
            a=arr("link_com_m"),
            b=arr("joint_damping_N_m_s_rad"),
            load_mass=float(v["load_mass_kg"]),
            mu=float(v["friction_coefficient"]),
            d1=float(v["load_width_m"]),
            d2=float(v["base_distance_m"]),
            g=float(v["gravity_m_s2"]),
        )

    @classmethod
    def from_files(cls, files: Sequence[str | Path], node: str = "plant") -> "RobotParams":
        return cls.from_values(resolve_node_params(files, node, ROBOT_SCHEMA, partial=True).values)

    @classmethod
    def default(cls) -> "RobotParams":
        return cls.from_values({s.name: s.default for s in ROBOT_SCHEMA})

    def base(self, arm: int) -> np.ndarray:
        """Base position of arm 0 (arm 1, at (+d2/2, 0)) or arm 1 (arm 2, at (-d2/2, 0)) in m."""
        return np.array([self.d2 / 2.0 if arm == 0 else -self.d2 / 2.0, 0.0])

    def A(self, arm: int) -> tuple[float, float, float]:
        """(A1, A2, A3) of arm 0 or (A4, A5, A6) of arm 1 (kg m^2), paper Appendix."""
        i, j = 2 * arm, 2 * arm + 1
        A1 = self.m[i] * self.a[i] ** 2 + self.m[j] * self.L[i] ** 2 + self.inertia[i]
        A2 = self.m[j] * self.a[j] ** 2 + self.inertia[j]
        A3 = self.m[j] * self.L[i] * self.a[j]
        return float(A1), float(A2), float(A3)

    @property
    def min_grip_force_N(self) -> float:
        """Mg/(2 mu): the smallest squeeze that holds the load at rest (N)."""
        return self.load_mass * self.g / (2.0 * self.mu)


@dataclass(frozen=True)
class TaskParams:
    dt: float  # s
    t_end: float  # s
    t_grasp: float  # s
    q0: np.ndarray  # (4,) rad
    load_initial: np.ndarray  # (2,) m
    load_final: np.ndarray  # (2,) m
    transport_rate: float  # 1/s^2

    @classmethod
    def from_values(cls, v) -> "TaskParams":
        return cls(
            dt=float(v["dt_s"]),
            t_end=float(v["t_end_s"]),
            t_grasp=float(v["t_grasp_s"]),
            q0=np.array(v["initial_joint_positions_rad"], dtype=float),
            load_initial=np.array(v["load_initial_m"], dtype=float),
            load_final=np.array(v["load_final_m"], dtype=float),
            transport_rate=float(v["transport_rate_1_s2"]),
        )

    @classmethod
    def from_files(
        cls, files: Sequence[str | Path], node: str = "plant", overrides=None
    ) -> "TaskParams":
        return cls.from_values(
            resolve_node_params(files, node, TASK_SCHEMA, overrides, partial=True).values
        )

    @classmethod
    def default(cls) -> "TaskParams":
        return cls.from_values({s.name: s.default for s in TASK_SCHEMA})

    @property
    def n_steps(self) -> int:
        """Number of control steps from 0 to t_end."""
        return int(round(self.t_end / self.dt))
