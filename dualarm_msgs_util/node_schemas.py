"""Parameters that only the ROS adapters (nodes) have, beside the core schemas. No rclpy.

The core packages define what the numerics need (``PLANT_SCHEMA``, ``CONTROLLER_SCHEMA`` ...);
these are about running as a node: timing mode, timeouts, the start trigger, the watchdog.
``dualarm_sim.bringup.schemas.graph_schemas`` merges them into every node's full schema, so
``check_files`` knows them and the nodes declare them with descriptors like every other parameter.
"""

from __future__ import annotations

from .params import ParamSpec

TIMING_MODES = ("lockstep", "realtime")

PLANT_NODE_SCHEMA = (
    ParamSpec("timing_mode", "string", "lockstep",
              "lockstep: the plant owns sim time and integrates step k only when all four commands and the "
              "disturbance for step k have arrived (deterministic); realtime: it steps on a wall-clock timer "
              "at dt with the latest command of each joint (zero-order hold), as hardware would",
              choices=TIMING_MODES),
    ParamSpec("lockstep_timeout_s", "double", 10.0,
              "lockstep: wall time the plant waits for the commands and the disturbance of one step before it "
              "ends the run with an error naming what is missing (s)", min=0.0, exclusive_min=True),
    ParamSpec("resend_after_s", "double", 1.0,
              "lockstep: wall time after which (and then every such interval) the plant publishes the state of a "
              "step again when answers are missing (answers are idempotent by stamp, so a lost message costs time, never a result) (s)",
              min=0.0, exclusive_min=True),
    ParamSpec("watchdog_periods", "int", 10,
              "realtime: a joint's torque is zeroed (and an event reported) while its latest command answers a "
              "state more than this many control periods old; the same holds for the disturbance torques",
              min=1),
    ParamSpec("real_time_factor", "double", 1.0,
              "realtime: sim seconds per wall second; the step timer period is dt / real_time_factor (Gazebo's "
              "real_time_factor). Below 1 gives a graph slower than the control rate time to answer",
              min=0.0, max=10.0, exclusive_min=True),
    ParamSpec("start_on_trigger", "bool", True,
              "wait for a message on /plant/start (std_msgs/Empty) before sim time starts; false: start as soon "
              "as the node is up (e.g. run alone)"),
    ParamSpec("clock_period_s", "double", 0.01,
              "sim-time period of /clock (s): published at step 0, at every step whose time is a multiple of it, "
              "and at t_end; a value <= dt publishes every step. Nothing in the graph runs on the node clock "
              "(everything is matched by stamp), so a coarser /clock only spares every use_sim_time node a "
              "wake-up per step (gazebo_ros' pub_clock_frequency, 100 Hz by default, did the same)", min=0.0),
    ParamSpec("match_timeout_s", "double", 5.0,
              "after the start trigger, wall time the plant waits until every subscriber it sees in the graph is "
              "matched to its publishers before it publishes step 0 (s)", min=0.0),
)

TRAJECTORY_NODE_SCHEMA = (
    ParamSpec("lookahead_steps", "int", 50,
              "the reference depends only on time, so it is no hop in the control loop: the node keeps the "
              "references of up to lookahead_steps steps ahead of the latest state published, sending them in "
              "batches (at least every lookahead_steps/2 steps); the controllers match them by stamp",
              min=1, max=500),
)

CONTROLLER_NODE_SCHEMA = (
    ParamSpec("max_pending_steps", "int", 1000,
              "states or references waiting for their partner (matched by stamp) that are kept; older ones are "
              "dropped and counted", min=1),
)

DISTURBANCE_NODE_SCHEMA: tuple[ParamSpec, ...] = ()

#: Node-only schema by node role (the node name for plant/trajectory/disturbance; 'controller').
NODE_ONLY_SCHEMAS = {
    "plant": PLANT_NODE_SCHEMA,
    "trajectory": TRAJECTORY_NODE_SCHEMA,
    "disturbance": DISTURBANCE_NODE_SCHEMA,
    "controller": CONTROLLER_NODE_SCHEMA,
}
