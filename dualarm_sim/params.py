"""Parameters of the plant node (section ``plant:`` of ``params/plant.yaml``). No rclpy."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Sequence

from dualarm_msgs_util.names import PLANT_MODELS, TIMING_MODES
from dualarm_msgs_util.params import ParamSpec, merge_schemas, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA

SLIP_POLICIES = ("warn", "release")
MUJOCO_INTEGRATORS = ("Euler", "implicitfast", "implicit", "RK4")
MUJOCO_CONES = ("elliptic", "pyramidal")

PLANT_SCHEMA = (
    ParamSpec(
        "model",
        "string",
        "paper",
        "interaction model while grasped: paper (minimum-grip law from the load reference, arms "
        "integrated separately), closed_chain (tips rigidly on the load faces, forces from the "
        "dynamics) or mujoco (MuJoCo soft contacts with friction hold the load)",
        choices=PLANT_MODELS,
    ),
    ParamSpec(
        "substeps",
        "int",
        8,
        "fixed RK4 steps per control period dt (torques held over dt) of the paper and "
        "closed_chain models; see docs/plant.md for the step-halving study behind the default",
        min=1,
    ),
    ParamSpec(
        "slip_policy",
        "string",
        "warn",
        "what a violated grasp condition (F_i < 0 or Eqs. 12-13) does: warn (event, load stays "
        "attached) or release (the load is let go, the arms continue free); paper, closed_chain",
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
    # --- the mujoco model (docs/plant.md, "mujoco model") ---
    ParamSpec(
        "mujoco_timestep_s",
        "double",
        0.000125,
        "MuJoCo physics timestep (s); must divide dt_s",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_integrator",
        "string",
        "implicitfast",
        "MuJoCo integrator",
        choices=MUJOCO_INTEGRATORS,
    ),
    ParamSpec(
        "mujoco_cone",
        "string",
        "elliptic",
        "friction cone: elliptic (the Coulomb cone) or pyramidal",
        choices=MUJOCO_CONES,
    ),
    ParamSpec(
        "mujoco_condim",
        "int",
        4,
        "contact dimensionality: 1 (frictionless), 3 (point contact: normal and sliding "
        "friction) or 4 (soft finger: also torsional friction about the normal)",
        min=1,
        max=4,
    ),
    ParamSpec(
        "mujoco_torsional_friction_m",
        "double",
        0.005,
        "torsional friction coefficient of condim 4 (m): the friction torque about the "
        "contact normal is at most this times the normal force",
        min=0.0,
    ),
    ParamSpec(
        "mujoco_impratio",
        "double",
        10.0,
        "ratio of frictional to normal constraint impedance (stiffer friction, less creep)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_noslip_iterations",
        "int",
        20,
        "iterations of MuJoCo's no-slip post-solver (0: off; removes soft-contact creep)",
        min=0,
    ),
    ParamSpec("mujoco_solver_iterations", "int", 100, "main constraint solver iterations", min=1),
    ParamSpec(
        "mujoco_solver_tolerance", "double", 1e-10, "main constraint solver tolerance", min=0.0
    ),
    ParamSpec(
        "mujoco_solref",
        "double_array",
        [0.00025, 1.0],
        "contact solref (time constant s, damping ratio); MuJoCo raises a time constant "
        "below 2 timesteps to 2 timesteps",
        min=0.0,
        exclusive_min=True,
        length=2,
    ),
    ParamSpec(
        "mujoco_solimp",
        "double_array",
        [0.9, 0.95, 0.001, 0.5, 2.0],
        "contact and weld solimp (dmin, dmax, width m, midpoint, power)",
        length=5,
        min=0.0,
    ),
    ParamSpec(
        "mujoco_weld_solref",
        "double_array",
        [0.00025, 1.0],
        "solref of the weld that holds the load until t_grasp (time constant s, damping ratio)",
        min=0.0,
        exclusive_min=True,
        length=2,
    ),
    ParamSpec(
        "mujoco_fingertip_radius_m",
        "double",
        0.005,
        "radius of the fingertip spheres, centred on the tip points (m); the load box is "
        "load_width_m - 2 r wide so that touching tips are load_width_m apart",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_load_depth_m",
        "double",
        0.1,
        "extent of the load box along y (m)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_load_height_m",
        "double",
        0.1,
        "extent of the load box along z (m)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_slip_speed_m_s",
        "double",
        0.001,
        "a tangential sliding speed at a tip contact above this is slip (m/s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_drop_height_m",
        "double",
        0.01,
        "the load has dropped when it is this far below its height at the grasp (m)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "mujoco_contact_loss_s",
        "double",
        0.02,
        "... or when no force has acted between the load and either tip for this long (s)",
        min=0.0,
        exclusive_min=True,
    ),
    # --- the simulated tip force/torque sensors (every model) ---
    ParamSpec(
        "tip_wrench_noise_std_N",
        "double",
        0.0,
        "standard deviation of the Gaussian noise on each tip force component (N); 0: off",
        min=0.0,
    ),
    ParamSpec(
        "tip_wrench_noise_std_N_m",
        "double",
        0.0,
        "standard deviation of the Gaussian noise on each tip torque component (N m); 0: off",
        min=0.0,
    ),
    ParamSpec(
        "tip_wrench_noise_seed",
        "int",
        0,
        "seed of the tip wrench noise: step k draws from numpy.random.default_rng([seed, k])",
        min=0,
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
        "grip_torques_enabled",
        "bool",
        False,
        "lockstep: also wait for grip/torques stamped t_k (the grip-force controller's "
        "internal-force torques, N m) and add them to the four joint commands (dualarm-run --grip "
        "on); false: no grip-force loop",
    ),
    ParamSpec(
        "collector_window_steps",
        "int",
        0,
        "lockstep: publish the state of step k only once the collector reports (on "
        "collector/progress) that it has assembled the rows up to k minus this, so a slow "
        "collector slows the run instead of losing messages (dualarm-run sets it to half the "
        "topics' history depth); 0: do not wait for a collector (e.g. the nodes started by "
        "hand)",
        min=0,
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
    """Plant settings (field names as the parameters, units in the names)."""

    model: str = "paper"
    substeps: int = 8
    slip_policy: str = "warn"
    slip_tolerance_N: float = 1e-6
    mujoco_timestep_s: float = 0.000125
    mujoco_integrator: str = "implicitfast"
    mujoco_cone: str = "elliptic"
    mujoco_condim: int = 4
    mujoco_torsional_friction_m: float = 0.005
    mujoco_impratio: float = 10.0
    mujoco_noslip_iterations: int = 20
    mujoco_solver_iterations: int = 100
    mujoco_solver_tolerance: float = 1e-10
    mujoco_solref: tuple = (0.00025, 1.0)
    mujoco_solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    mujoco_weld_solref: tuple = (0.00025, 1.0)
    mujoco_fingertip_radius_m: float = 0.005
    mujoco_load_depth_m: float = 0.1
    mujoco_load_height_m: float = 0.1
    mujoco_slip_speed_m_s: float = 0.001
    mujoco_drop_height_m: float = 0.01
    mujoco_contact_loss_s: float = 0.02
    tip_wrench_noise_std_N: float = 0.0
    tip_wrench_noise_std_N_m: float = 0.0
    tip_wrench_noise_seed: int = 0

    @property
    def slip_tolerance(self) -> float:
        """Alias of ``slip_tolerance_N`` (N)."""
        return self.slip_tolerance_N

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "PlantParams":
        """From a mapping of parameter names (as in PLANT_SCHEMA) to validated values; names
        that are missing keep their defaults."""
        out = {}
        for f in fields(cls):
            if f.name in v:
                val = v[f.name]
                if isinstance(f.default, tuple):
                    val = tuple(float(x) for x in val)
                else:
                    val = type(f.default)(val)
                out[f.name] = val
        return cls(**out)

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
