"""Parameters of the plant node (section ``plant:`` of ``params/plant.yaml``). No rclpy."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from dualarm_msgs_util.names import PLANT_MODELS, TIMING_MODES
from dualarm_msgs_util.params import ParamSpec, merge_schemas, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA

SLIP_POLICIES = ("warn", "release")

PLANT_SCHEMA = (
    ParamSpec(
        "model",
        "string",
        "paper",
        "interaction model while grasped: paper (minimum-grip law from the load reference, arms "
        "integrated separately) or closed_chain (tips rigidly on the load faces, forces from the "
        "dynamics)",
        choices=PLANT_MODELS,
    ),
    ParamSpec(
        "substeps",
        "int",
        8,
        "fixed RK4 steps per control period dt (torques held over dt); see docs/plant.md for the "
        "step-halving study behind the default",
        min=1,
    ),
    ParamSpec(
        "slip_policy",
        "string",
        "warn",
        "what a violated grasp condition (F_i < 0 or Eqs. 12-13) does: warn (event, load stays "
        "attached) or release (the load is let go, the arms continue free)",
        choices=SLIP_POLICIES,
    ),
    ParamSpec(
        "slip_tolerance_N",
        "double",
        1e-6,
        "a friction margin below -slip_tolerance_N counts as slip (N); the paper model sits "
        "exactly "
        "at the limit by construction, so this only absorbs rounding",
        min=0.0,
    ),
)


#: Parameters only the plant node has (timing, timeouts, the start trigger, the watchdog).
_NODE_ONLY = (
    ParamSpec(
        "timing_mode",
        "string",
        "lockstep",
        "lockstep: the plant owns sim time and integrates step k only when all four commands and "
        "the "
        "disturbance for step k have arrived (deterministic); realtime: it steps on a wall-clock "
        "timer "
        "at dt with the latest command of each joint (zero-order hold), as hardware would",
        choices=TIMING_MODES,
    ),
    ParamSpec(
        "lockstep_timeout_s",
        "double",
        10.0,
        "lockstep: wall time the plant waits for the commands and the disturbance of one step "
        "before it "
        "ends the run with an error naming what is missing (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "resend_after_s",
        "double",
        1.0,
        "lockstep: wall time after which (and then every such interval) the plant publishes the "
        "state of a "
        "step again when answers are missing (answers are idempotent by stamp, so a lost message "
        "costs time, never a result) (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "watchdog_periods",
        "int",
        10,
        "realtime: a joint's torque is zeroed (and an event reported) while its latest command "
        "answers a "
        "state more than this many control periods old; the same holds for the disturbance "
        "torques",
        min=1,
    ),
    ParamSpec(
        "real_time_factor",
        "double",
        1.0,
        "realtime: sim seconds per wall second; the step timer period is dt / real_time_factor "
        "(Gazebo's "
        "real_time_factor). Below 1 gives a graph slower than the control rate time to answer",
        min=0.0,
        max=10.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "start_on_trigger",
        "bool",
        True,
        "wait for a message on /plant/start (std_msgs/Empty) before sim time starts; false: "
        "start as soon "
        "as the node is up (e.g. run alone)",
    ),
    ParamSpec(
        "clock_period_s",
        "double",
        0.01,
        "sim-time period of /clock (s): published at step 0, at every step whose time is a "
        "multiple of it, "
        "and at t_end; a value <= dt publishes every step. Nothing in the graph runs on the node "
        "clock "
        "(everything is matched by stamp), so a coarser /clock only spares every use_sim_time "
        "node a "
        "wake-up per step (gazebo_ros' pub_clock_frequency, 100 Hz by default, did the same)",
        min=0.0,
    ),
    ParamSpec(
        "marker_period_s",
        "double",
        0.02,
        "sim-time period of visualization/markers (s): the robot, the load and its paths are "
        "published at step 0, at every step whose time is a multiple of it, and at t_end "
        "(docs/interfaces.md); 0 publishes none",
        min=0.0,
    ),
    ParamSpec(
        "match_timeout_s",
        "double",
        5.0,
        "after the start trigger, wall time the plant waits until every subscriber it sees in "
        "the graph is "
        "matched to its publishers before it publishes step 0 (s)",
        min=0.0,
    ),
)

#: Full schema of the plant node: robot and task (``/**``), the plant model, the node's own.
PLANT_NODE_SCHEMA = merge_schemas(ROBOT_SCHEMA, TASK_SCHEMA, PLANT_SCHEMA, _NODE_ONLY)


@dataclass(frozen=True)
class PlantParams:
    """Plant settings (field names as the parameters; ``slip_tolerance_N`` in N)."""

    model: str = "paper"
    substeps: int = 8
    slip_policy: str = "warn"
    slip_tolerance_N: float = 1e-6

    @property
    def slip_tolerance(self) -> float:
        """Alias of ``slip_tolerance_N`` (N)."""
        return self.slip_tolerance_N

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "PlantParams":
        """From a mapping of parameter names (as in PLANT_SCHEMA) to validated values."""
        return cls(
            model=str(v["model"]),
            substeps=int(v["substeps"]),
            slip_policy=str(v["slip_policy"]),
            slip_tolerance_N=float(v["slip_tolerance_N"]),
        )

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = "plant",
        overrides: Mapping[str, Any] | None = None,
    ) -> "PlantParams":
        """From ROS 2 parameter files (later wins) and ``overrides``; errors name file, key and
        value."""
        return cls.from_values(resolve_node_params(files, node, PLANT_SCHEMA, overrides).values)

    @classmethod
    def default(cls) -> "PlantParams":
        return cls.from_values({s.name: s.default for s in PLANT_SCHEMA})
