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
              "lockstep: wall time after which the plant publishes the state of a step again when answers are "
              "missing (answers are idempotent by stamp, so a lost message costs time, never a result) (s)",
              min=0.0, exclusive_min=True),
    ParamSpec("watchdog_periods", "int", 10,
              "realtime: a joint's torque is zeroed (and an event reported) while its latest command answers a "
              "state more than this many control periods old; the same holds for the disturbance torques",
              min=1),
    ParamSpec("start_on_trigger", "bool", True,
              "wait for a message on /plant/start (std_msgs/Empty) before sim time starts; false: start as soon "
              "as the node is up (e.g. run alone)"),
    ParamSpec("match_timeout_s", "double", 5.0,
              "after the start trigger, wall time the plant waits until every subscriber it sees in the graph is "
              "matched to its publishers before it publishes step 0 (s)", min=0.0),
)

TRAJECTORY_NODE_SCHEMA = (
    ParamSpec("lookahead_steps", "int", 1,
              "the reference depends only on time: on the state of step k the node publishes the reference of "
              "steps k+1 .. k+lookahead_steps (and of step k itself when it was not sent yet), so it is no hop "
              "in the control loop", min=1, max=1000),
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
