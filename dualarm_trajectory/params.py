"""Parameters of the trajectory generator (node ``trajectory``): schema and loader. No rclpy.

Values live in ``params/trajectory.yaml`` under ``trajectory:``; robot and task values come from
the
``/**`` sections (``dualarm_msgs_util.robot``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from dualarm_msgs_util.params import ParamSpec, merge_schemas, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA

#: Time-scaling profiles of the approach phase (tip space, straight line).
APPROACH_PROFILES = ("quintic", "septic")

TRAJECTORY_SCHEMA = (
    ParamSpec(
        "approach_profile",
        "string",
        "quintic",
        "time scaling of the straight tip-space approach: quintic (minimum jerk: zero velocity "
        "and "
        "acceleration at both ends) or septic (also zero jerk at both ends)",
        choices=APPROACH_PROFILES,
    ),
    ParamSpec(
        "singularity_margin_min_abs_sin",
        "double",
        0.1,
        "smallest |sin(elbow angle)| any joint reference may have (0 = stretched or folded arm); "
        "check() refuses a task that comes closer",
        min=0.0,
        max=1.0,
    ),
    ParamSpec(
        "workspace_margin_m",
        "double",
        0.02,
        "smallest distance of a tip target from the boundary of its arm's reach annulus "
        "[|L1 - L2|, L1 + L2] (m); check() refuses a task that comes closer",
        min=0.0,
    ),
    ParamSpec(
        "check_step_s",
        "double",
        0.001,
        "sample step of check() over [0, t_end] (s); t_grasp and t_end are always sampled",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "grip_feedforward_enabled",
        "bool",
        True,
        "add the grip feed-forward torques J_i^T h_i to the references (Reference.tau_ff) while "
        "grasped",
    ),
    ParamSpec(
        "grip_safety_factor",
        "double",
        1.0,
        "squeeze of the grip feed-forward = factor x the minimum-grip squeeze min(F1, F2) of the "
        "load's "
        "reference motion; 1.0 reproduces the paper's residual force Mg/(2 mu)",
        min=0.0,
    ),
)


#: Parameters only the trajectory node has.
_NODE_ONLY = (
    ParamSpec(
        "lookahead_steps",
        "int",
        50,
        "the reference depends only on time, so it is no hop in the control loop: the node keeps "
        "the "
        "references of up to lookahead_steps steps ahead of the latest state published, sending "
        "them in "
        "batches (at least every lookahead_steps/2 steps); the controllers match them by stamp",
        min=1,
        max=500,
    ),
    ParamSpec(
        "state_policy",
        "string",
        "every",
        "every: read every joint_states message in order; latest: keep-last 1, only the newest "
        "state says where the run is (realtime and hardware runs: a backlog of old states would "
        "hold the references back)",
        choices=("every", "latest"),
    ),
)

#: Full schema of the trajectory node.
TRAJECTORY_NODE_SCHEMA = merge_schemas(ROBOT_SCHEMA, TASK_SCHEMA, TRAJECTORY_SCHEMA, _NODE_ONLY)


@dataclass(frozen=True)
class TrajectoryParams:
    approach_profile: str  # "quintic" | "septic"
    singularity_margin: float  # min |sin(elbow)|, dimensionless
    workspace_margin: float  # m
    check_step: float  # s
    grip_feedforward_enabled: bool
    grip_safety_factor: float  # dimensionless

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "TrajectoryParams":
        return cls(
            approach_profile=str(v["approach_profile"]),
            singularity_margin=float(v["singularity_margin_min_abs_sin"]),
            workspace_margin=float(v["workspace_margin_m"]),
            check_step=float(v["check_step_s"]),
            grip_feedforward_enabled=bool(v["grip_feedforward_enabled"]),
            grip_safety_factor=float(v["grip_safety_factor"]),
        )

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = "trajectory",
        overrides: Mapping[str, Any] | None = None,
    ) -> "TrajectoryParams":
        return cls.from_values(
            resolve_node_params(files, node, TRAJECTORY_SCHEMA, overrides).values
        )

    @classmethod
    def default(cls) -> "TrajectoryParams":
        return cls.from_values({s.name: s.default for s in TRAJECTORY_SCHEMA})
