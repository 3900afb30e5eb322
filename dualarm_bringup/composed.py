"""Every node of the graph in one process on one executor (``dualarm-run --composed``).

    python -m dualarm_bringup.composed CONFIG.json

CONFIG (JSON, written by the orchestrator): ``nodes`` = [{name, role, ros_args}], ``collector`` =
the collector's config. The nodes are the same classes as the separate processes, each with its own
ROS arguments (params files, ``-r __node:=``, ``-p``); messages still go through the middleware,
but there are no process hops, which makes a lockstep step several times cheaper (ROS-NOTES).
A node failure is reported on stdout as ``@@failed <node>: <message>``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.runtime import (
    EXIT_BAD_PARAMS,
    EXIT_OK,
    StopFlag,
    exit_now,
    make_executor,
    run_nodes,
    shutdown_nodes,
)

from dualarm_msgs_util.progress import emit, failed_line

from .collector import Collector


def node_class(role: str):
    if role == "plant":
        from dualarm_sim.plant_node import PlantNode

        return PlantNode
    if role == "trajectory":
        from dualarm_trajectory.trajectory_node import TrajectoryNode

        return TrajectoryNode
    if role == "disturbance":
        from dualarm_sim.disturbance_node import DisturbanceNode

        return DisturbanceNode
    if role == "controller":
        from dualarm_fuzzy_control.fuzzy_controller_node import FuzzyControllerNode

        return FuzzyControllerNode
    if role == "grip":
        from dualarm_fuzzy_control.grip_controller_node import GripControllerNode

        return GripControllerNode
    if role == "relay":
        from dualarm_hardware.stamp_relay_node import StampRelayNode

        return StampRelayNode
    if role == "bridge":
        from dualarm_hardware.effort_bridge_node import EffortBridgeNode

        return EffortBridgeNode
    if role == "manager":
        from dualarm_hardware.controller_manager_node import composed_manager

        return composed_manager
    raise ValueError(f"unknown node role {role!r}")


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    cfg = json.loads(Path(argv[1]).read_text())
    prio = int(cfg.get("fifo_priority") or 0)
    if prio > 0:
        # Before rclpy starts its middleware threads, so that they inherit the policy.
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            print(f"composed: SCHED_FIFO priority {prio}", file=sys.stderr, flush=True)
        except OSError as exc:
            print(
                f"composed: warning: SCHED_FIFO {prio} not permitted ({exc}); default policy",
                file=sys.stderr,
                flush=True,
            )
    stop = StopFlag()
    stop.install()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    ex = make_executor()
    code = EXIT_OK
    try:
        for spec in cfg["nodes"]:
            try:
                nodes.append(node_class(spec["role"])(spec["ros_args"]))
            except (ParamError, ValueError, RuntimeError) as exc:
                msg = " ".join(str(exc).split())
                print(f"{spec['name']}: error: {msg}", file=sys.stderr, flush=True)
                emit(failed_line(spec["name"], msg))
                return EXIT_BAD_PARAMS
        if "monitor" in cfg:  # a hardware run: the monitor reads /diagnostics only
            from .hardware_monitor import HardwareMonitor

            collector = HardwareMonitor(cfg["monitor"])
        else:
            collector = Collector(cfg["collector"], callbacks=True)
        for n in nodes:
            ex.add_node(n)

        # The collector takes its messages in callbacks of the same executor and assembles rows
        # on a timer: while the lockstep loop keeps the executor busy, spin_until_future_complete
        # does not come back to Python, and a reader polled from outside would lose samples.
        def tick():
            collector.poll()
            if collector.exit_request is not None:
                fut = getattr(nodes[0], "_exit_future", None)
                if fut is not None and not fut.done():
                    fut.set_result(collector.exit_request[0])

        collector.node.create_timer(
            0.05 if "monitor" in cfg else 0.005,
            tick,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        ex.add_node(collector.node)
        code = run_nodes(
            nodes, ex, stop, done=lambda: collector.exit_request is not None, poll_s=0.1
        )
        if collector.exit_request is not None and collector.exit_request[0] != EXIT_OK:
            code = collector.exit_request[0]
        failed = [n for n in nodes if n.exit_request is not None and n.exit_request[0] != EXIT_OK]
        if failed:
            emit(failed_line(failed[0].get_name(), " ".join(failed[0].exit_request[1].split())))
        nodes.append(collector)
    except KeyboardInterrupt:
        code = EXIT_OK
    finally:
        for n in nodes:
            if not isinstance(n, Node):  # the collector or the monitor
                try:
                    ex.remove_node(n.node)
                except Exception:  # noqa: BLE001 - never added (failed before)
                    pass
                n.destroy()
        shutdown_nodes([n for n in nodes if isinstance(n, Node)], ex, drain_s=1.0)
        rclpy.try_shutdown()
    exit_now(code)  # as the nodes do: no interpreter teardown (seconds on a loaded machine)


if __name__ == "__main__":
    sys.exit(main())
