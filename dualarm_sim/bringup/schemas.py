"""Every node of the graph and its full parameter schema, for checking whole params files before
anything starts. No rclpy: the schemas are the core packages' (plus the node-only parameters the
ROS adapters declare, which are defined beside the core schemas so this module stays rclpy-free)."""

from __future__ import annotations

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA


def _merge(*schemas):
    seen, out = set(), []
    for schema in schemas:
        for s in schema:
            if s.name not in seen:
                seen.add(s.name)
                out.append(s)
    return tuple(out)


def graph_schemas() -> dict:
    """{node name: schema} of every node a run may start."""
    from dualarm_fuzzy_control.params import CONTROLLER_SCHEMA
    from dualarm_sim.disturbances import DISTURBANCE_SCHEMA
    from dualarm_sim.params import PLANT_SCHEMA
    from dualarm_trajectory.params import TRAJECTORY_SCHEMA

    import dualarm_sim.params as sim_params
    import dualarm_trajectory.params as traj_params
    import dualarm_fuzzy_control.params as ctrl_params
    import dualarm_sim.disturbances as dist

    shared = ROBOT_SCHEMA + TASK_SCHEMA
    # Node-only (ROS adapter) parameters, when a core module defines them: <NAME>_NODE_SCHEMA.
    # (or, for the node-only parameters of the ROS adapters, dualarm_msgs_util.node_schemas).
    import dualarm_msgs_util.node_schemas as node_schemas
    extra = lambda mod, name: getattr(mod, name, ()) or getattr(node_schemas, name, ())  # noqa: E731
    out = {
        "plant": _merge(shared, PLANT_SCHEMA, extra(sim_params, "PLANT_NODE_SCHEMA")),
        "trajectory": _merge(shared, TRAJECTORY_SCHEMA, extra(traj_params, "TRAJECTORY_NODE_SCHEMA")),
        "disturbance": _merge(shared, DISTURBANCE_SCHEMA, extra(dist, "DISTURBANCE_NODE_SCHEMA")),
    }
    for j in JOINT_NAMES:
        out[f"{j}_controller"] = _merge(shared, CONTROLLER_SCHEMA, extra(ctrl_params, "CONTROLLER_NODE_SCHEMA"))
    # The hardware swap's bridge (docs/hardware.md); it needs no robot or task values.
    from dualarm_fuzzy_control.effort_bridge import BRIDGE_NODE, EFFORT_BRIDGE_SCHEMA
    out[BRIDGE_NODE] = _merge(EFFORT_BRIDGE_SCHEMA)
    return out
