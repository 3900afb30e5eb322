"""Disturbance torques (paper Section 3, Fig. 7; MODEL-NOTES §5-6): noise and the elastic element.
No rclpy.

* Noise: normally distributed torque on every joint, a fresh sample per control step, standard
  deviation ``noise_std_N_m``. The sample of step k comes from ``numpy.random.default_rng([seed,
  k])``
  alone, so it does not depend on call order (an in-process run and a ROS node that skips or
  repeats
  a step give the same value for the same k).
* Elastic element (Eq. 7): a spring of stiffness k catches link 1 of arm 1 at ``t >= onset``. It is
  attached at P = base1 + c (cos q1, sin q1) (distance c from joint 1 along link 1) and anchored
  at a
  fixed world point A. Its natural length L0 is |A - P| at the first step with t_k >= onset (so it
  starts slack-free, with zero force). Extension x = |A - P| - L0; the force on P is
  k x (A - P)/|A - P| (tension only by default: zero when x < 0). The torque about joint 1 is the z
  component of (P - base1) x force. Writing the force direction as the angle phi of A - P, that is
  ``k x c sin(phi - q1) = -k x c sin(q1 + beta)`` with ``beta = -phi``: Eq. 7, with the paper's
  unspecified beta given by the geometry. Only arm1_joint1 gets it.
  The paper gives d3 = 1.35 m without using it in any equation; the default anchor is (d3, 0), on
  the x axis beyond arm 1's base (MODEL-NOTES §5), and c = L1/2 = 0.45 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from dualarm_msgs_util.params import ParamSpec, merge_schemas, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA, RobotParams, TaskParams
from dualarm_msgs_util.timing import step_time

from dualarm_msgs_util.lazy import lazy_module

# numba's import (and scipy's, through it) only when a kernel is first called: a process that only
# reads this module's parameters (the orchestrator) does without them.
kernels = lazy_module("dualarm_sim.kernels", globals(), "kernels")

DISTURBANCE_SCHEMA = (
    ParamSpec(
        "noise_enabled", "bool", True, "add Gaussian torque noise on every joint (paper Fig. 7a)"
    ),
    ParamSpec(
        "noise_std_N_m",
        "double",
        2.0,
        "standard deviation of the torque noise, every joint (N m)",
        min=0.0,
    ),
    ParamSpec(
        "noise_seed",
        "int",
        0,
        "seed of the noise; step k draws from numpy.random.default_rng([seed, k])",
        min=0,
    ),
    ParamSpec(
        "elastic_enabled",
        "bool",
        True,
        "the elastic element of Eq. 7 catches link 1 of arm 1 at the onset time",
    ),
    ParamSpec(
        "elastic_stiffness_N_per_m",
        "double",
        1000.0,
        "stiffness k of the elastic element (N/m), paper Appendix",
        min=0.0,
    ),
    ParamSpec(
        "elastic_onset_s",
        "double",
        2.2,
        "time the elastic element catches arm 1 (s), Eq. 7",
        min=0.0,
    ),
    ParamSpec(
        "elastic_attachment_m",
        "double",
        0.45,
        "distance c from arm1_joint1 along link 1 of arm 1 to the spring's attachment point (m); "
        "default L1/2",
        min=0.0,
    ),
    ParamSpec(
        "elastic_anchor_m",
        "double_array",
        [1.35, 0.0],
        "fixed world point (x, y) the spring is anchored to (m); default (d3, 0) with d3 = 1.35 "
        "m from the "
        "paper Appendix",
        length=2,
    ),
    ParamSpec(
        "elastic_tension_only",
        "bool",
        True,
        "the element pulls only (a rope-like catch): no force while shorter than its natural "
        "length",
    ),
)

#: Full schema of the disturbance node (it has no node-only parameters).
DISTURBANCE_NODE_SCHEMA = merge_schemas(ROBOT_SCHEMA, TASK_SCHEMA, DISTURBANCE_SCHEMA)


@dataclass(frozen=True)
class DisturbanceParams:
    noise_enabled: bool
    noise_std: float  # N m
    seed: int
    elastic_enabled: bool
    stiffness: float  # N/m
    onset: float  # s
    attachment: float  # m, c
    anchor: tuple[float, float]  # m, world frame
    tension_only: bool

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "DisturbanceParams":
        return cls(
            noise_enabled=bool(v["noise_enabled"]),
            noise_std=float(v["noise_std_N_m"]),
            seed=int(v["noise_seed"]),
            elastic_enabled=bool(v["elastic_enabled"]),
            stiffness=float(v["elastic_stiffness_N_per_m"]),
            onset=float(v["elastic_onset_s"]),
            attachment=float(v["elastic_attachment_m"]),
            anchor=tuple(float(x) for x in v["elastic_anchor_m"]),
            tension_only=bool(v["elastic_tension_only"]),
        )

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = "disturbance",
        overrides: Mapping[str, Any] | None = None,
    ) -> "DisturbanceParams":
        return cls.from_values(
            resolve_node_params(files, node, DISTURBANCE_SCHEMA, overrides).values
        )

    @classmethod
    def default(cls) -> "DisturbanceParams":
        return cls.from_values({s.name: s.default for s in DISTURBANCE_SCHEMA})


@dataclass(frozen=True)
class DisturbanceOutput:
    """Disturbance torques of one control step (4,) N m, JOINT_NAMES order; total = noise +
    elastic."""

    noise: np.ndarray
    elastic: np.ndarray
    total: np.ndarray


@dataclass(frozen=True)
class SpringState:
    """Geometry of the elastic element at one arm-1 shoulder angle."""

    attachment: np.ndarray  # (2,) m, P
    length: float  # m, |A - P|
    extension: float  # m, |A - P| - L0 (may be negative)
    tension: float  # N, force magnitude pulling P towards A (0 when slack, tension only)
    torque: float  # N m, about arm1_joint1


def noise_sample(seed: int, k: int, std: float) -> np.ndarray:
    """Noise torques (4,) N m of control step k, ``std * default_rng([seed, k])
    .standard_normal(4)``: a function of (seed, k) only. For seed, k < 2**32 the compiled core
    draws the same numbers (``kernels.noise_into``: numpy's SeedSequence, PCG64 and ziggurat
    re-implemented; tests compare every bit)."""
    if 0 <= seed < 2**32 and 0 <= k < 2**32:
        out = np.empty(4)
        kernels.noise_into(int(seed), int(k), float(std), out)
        return out
    return std * np.random.default_rng([int(seed), int(k)]).standard_normal(4)


class DisturbanceGenerator:
    """Noise + elastic element. ``step(k, q, dq)`` once per control step k (t_k = k * task.dt)."""

    # : Onset comparison tolerance in units of dt: an onset on the control grid (2.2 s = step 2200
    # at
    #: 1 ms) starts at that step although 2200 * 0.001 is not exactly 2.2 in binary floating point.
    ONSET_TOL_STEPS = 1e-6

    def __init__(self, robot: RobotParams, task: TaskParams, params: DisturbanceParams):
        self.robot = robot
        self.task = task
        self.params = params
        self.base1 = robot.base(0)
        self.anchor = np.array(params.anchor, dtype=float)  # (2,) m
        self.natural_length: float | None = None  # m, L0; set at the first step at/after the onset
        self.onset_k: int | None = None  # the step L0 was taken at
        self._dc = kernels.dist_constants(self)  # the compiled core's constants
        # The compiled noise covers seeds below 2**32 (one SeedSequence word); numpy the others.
        self._numpy_noise = self._dc[kernels.D_NOISE] != 0.0 and not 0 <= params.seed < 2**32
        if self._numpy_noise:
            self._dc[kernels.D_NOISE] = 0.0
        # compiled or loaded now (up to a second), not at the first control step
        scratch = np.array([math.nan, -1.0])
        kernels.dist_step(self._dc, float(task.dt), 0, 0.0, scratch, np.empty(4), np.empty(4))

    def reset(self) -> None:
        """Forget the spring's natural length (a new run)."""
        self.natural_length = None
        self.onset_k = None

    def active(self, k: int) -> bool:
        """Whether the elastic element acts at step k."""
        p = self.params
        return (
            p.elastic_enabled
            and step_time(k, self.task.dt) >= p.onset - self.ONSET_TOL_STEPS * self.task.dt
        )

    def spring(self, q1: float, natural_length: float) -> SpringState:
        """Spring geometry and torque about arm1_joint1 at shoulder angle q1 (rad) for natural
        length L0 (m)."""
        p = self.params
        c = p.attachment
        rx, ry = c * math.cos(q1), c * math.sin(q1)  # P - base1
        P = np.array([self.base1[0] + rx, self.base1[1] + ry])
        dx, dy = self.anchor[0] - P[0], self.anchor[1] - P[1]  # A - P
        length = math.hypot(dx, dy)
        ext = length - natural_length
        tension = p.stiffness * ext
        if p.tension_only and tension < 0.0:
            tension = 0.0
        if length > 0.0 and tension != 0.0:
            fx, fy = tension * dx / length, tension * dy / length
            torque = rx * fy - ry * fx
        else:
            torque = 0.0
        return SpringState(
            attachment=P, length=length, extension=ext, tension=tension, torque=torque
        )

    def attachment_distance(self, q1: float) -> float:
        """|A - P| (m) at shoulder angle q1 (rad)."""
        c = self.params.attachment
        return math.hypot(
            self.anchor[0] - self.base1[0] - c * math.cos(q1),
            self.anchor[1] - self.base1[1] - c * math.sin(q1),
        )

    def step(self, k: int, q, dq) -> DisturbanceOutput:
        """Disturbance torques (N m) of control step k at joint angles q (4,) rad, velocities dq
        (4,) rad/s. Computed by the compiled core (``kernels.dist_step``), as in the in-process
        engine's fused loop."""
        st = np.array(
            [
                math.nan if self.natural_length is None else self.natural_length,
                -1.0 if self.onset_k is None else float(self.onset_k),
            ]
        )
        noise, elastic = np.empty(4), np.empty(4)
        kernels.dist_step(self._dc, self.task.dt, int(k), float(q[0]), st, noise, elastic)
        if self._numpy_noise:
            noise = noise_sample(self.params.seed, k, self.params.noise_std)
        if st[0] == st[0]:
            self.natural_length = float(st[0])
            self.onset_k = int(st[1])
        return DisturbanceOutput(noise=noise, elastic=elastic, total=noise + elastic)
