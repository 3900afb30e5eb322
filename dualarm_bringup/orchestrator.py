"""The ROS engine of ``dualarm-run``: start the node graph as processes, run it, collect, stop.

:func:`run_ros_graph` runs one controller on one plant model through the ROS graph and returns the
same :class:`~dualarm_engine.inprocess.EngineResult` as the in-process engine:

1. every params file is checked against every node's schema (and the run's overrides against each
   node) before anything starts;
2. each node is its own process -- ``plant_node``, ``trajectory_node``, ``disturbance_node``, four
   ``fuzzy_controller_node`` (``-r __node:=<joint>_controller -p joint:=<joint>``), the collector
   and,
   when recording, ``dualarm-record`` -- with the params files and ``-p`` overrides (plant model,
   controller type, joint, timing mode), on the run's own ``ROS_DOMAIN_ID`` with
   ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; or, with ``composed=True``, all nodes in one
   process on
   one executor (``dualarm_bringup.composed``);
3. the collector waits until the graph is connected, then triggers the plant's start; progress (sim
   time) comes back on its stdout;
4. at t_end (or on a failure, or Ctrl-C) every process is stopped and reaped (SIGINT -> SIGTERM ->
   SIGKILL, bounded, per process group). A node that exits before the end makes the run fail with a
   :class:`GraphError` naming it. Logs: ``<out_dir>/logs/<controller>/<node>.log``.

Steps 3 and 4 are the launch loop both graphs share (:func:`dualarm_bringup.launch.launch_graph`).

The orchestrator itself does not use rclpy: it only supervises processes.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from dualarm_hardware.controller_manager import MANAGER_NODE
from dualarm_msgs_util import lifeline
from dualarm_model.scene import marker_every, marker_steps
from dualarm_msgs_util.guard import GRAPH_FILE_ENV
from dualarm_msgs_util.progress import Bar
from dualarm_msgs_util.names import (
    ARM1_TIP_WRENCH_TOPIC,
    ARM2_TIP_WRENCH_TOPIC,
    CLOCK_TOPIC,
    COLLECTOR_NODE,
    COLLECTOR_PROGRESS_TOPIC,
    COLLECTOR_WINDOW_STEPS,
    CONTROLLER_NODES,
    DIAGNOSTICS_TOPIC,
    DISTURBANCE_COMPONENTS_TOPIC,
    DISTURBANCE_NODE,
    DISTURBANCE_TORQUES_TOPIC,
    EFFORT_COMMANDS_TOPIC,
    EVENTS_TOPIC,
    GRIP_NODE,
    GRIP_TERMS_TOPIC,
    GRIP_TORQUES_TOPIC,
    MARKERS_TOPIC,
    INTERACTION_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    PLANT_NODE,
    REFERENCE_TOPIC,
    START_TOPIC,
    TIMING_MODES,
    TRAJECTORY_NODE,
    check_namespace,
    command_topic,
    resolve,
    terms_topic,
)
from dualarm_msgs_util.params import (
    WILDCARD,
    ParamError,
    check_files,
    resolve_node_params,
)

from . import supervisor
from .launch import GraphError as GraphError  # the package's public API (__init__)
from .launch import (
    RECORDER_NODE,
    LaunchOutcome,
    Timeouts,
    child_env,
    default_domain_id,
    executable,
    launch_graph,
    overrides_yaml,
    protocol_child,
    live_config,
    recorder_child,
    ros_args,
)
from dualarm_engine.inprocess import EngineResult
from dualarm_recording.bag import bag_counts, bag_lost, graph_topics, wait_for_counts
from dualarm_recording.live import DISPLAY_RATE_HZ, LiveAddress
from dualarm_engine.schemas import graph_schemas
from dualarm_engine.timeseries import read_csv

#: The graph's nodes: name -> (console script, module).
NODE_EXECUTABLES = {
    PLANT_NODE: ("plant_node", "dualarm_sim.plant_node"),
    TRAJECTORY_NODE: ("trajectory_node", "dualarm_trajectory.trajectory_node"),
    DISTURBANCE_NODE: ("disturbance_node", "dualarm_sim.disturbance_node"),
    **{
        n: ("fuzzy_controller_node", "dualarm_fuzzy_control.fuzzy_controller_node")
        for n in CONTROLLER_NODES
    },
    GRIP_NODE: ("grip_controller_node", "dualarm_fuzzy_control.grip_controller_node"),
    MANAGER_NODE: ("controller_manager_node", "dualarm_hardware.controller_manager_node"),
}
#: Role of each node (the composed process builds nodes by role).
NODE_ROLES = {
    PLANT_NODE: "plant",
    TRAJECTORY_NODE: "trajectory",
    DISTURBANCE_NODE: "disturbance",
    **{n: "controller" for n in CONTROLLER_NODES},
    GRIP_NODE: "grip",
    MANAGER_NODE: "manager",
}
#: Longest wait (s) at the end of a run for the recorder to hold every message of the run.
RECORDER_CATCH_UP_S = 10.0
#: Wall time without progress of sim time after which a started run is declared hung (s).
STALL_TIMEOUT_S = 60.0
#: The nodes of every simulated run with the per-joint controller side; a run with grip-force
#: control adds GRIP_NODE (graph_nodes).
GRAPH_NODES = (PLANT_NODE, TRAJECTORY_NODE, DISTURBANCE_NODE, *CONTROLLER_NODES)
#: The same with the controller manager in place of the trajectory and the four controllers.
MANAGER_GRAPH_NODES = (PLANT_NODE, DISTURBANCE_NODE, MANAGER_NODE)
#: ``controllers`` of a simulated run: one node per joint (the design card's graph, the default)
#: or the controller manager.
CONTROLLER_SIDES = ("per_joint", "manager")


def graph_nodes(grip: bool = False, controllers: str = "per_joint") -> tuple[str, ...]:
    """The graph's nodes, with the grip-force controller when ``grip``."""
    base = MANAGER_GRAPH_NODES if controllers == "manager" else GRAPH_NODES
    return base + ((GRIP_NODE,) if grip else ())


def manager_overrides(timing_mode: str) -> dict[str, Any]:
    """The controller manager's own values in the simulation graph: the plant's states are on the
    grid already and it never waits for a rate; in lockstep the plant waits for it, so no gap is
    the robot's fault."""
    return {
        "state_stamps": "grid",
        "state_topic": JOINT_STATES_TOPIC,
        "rate_check_periods": 0,
        "state_timeout_periods": 10**9,
        "autostart": True,
    }


def recorded_counts(
    timing_mode: str,
    n_steps: int,
    namespace: str = "/",
    marker_every: int = 0,
    grip: bool = False,
) -> dict[str, int]:
    """Messages per topic (fully qualified in ``namespace``, as the bag names them) a complete run
    publishes at least (steps 0..N; resends add more): in lockstep every data topic answers every
    state, in realtime only the plant's topics are sure; the plant's markers every
    ``marker_every`` steps and at step N (``dualarm_model.scene.marker_steps``; 0: none)."""
    topics = [JOINT_STATES_TOPIC, INTERACTION_TOPIC, ARM1_TIP_WRENCH_TOPIC, ARM2_TIP_WRENCH_TOPIC]
    if timing_mode == "lockstep":
        topics += [REFERENCE_TOPIC, DISTURBANCE_TORQUES_TOPIC, DISTURBANCE_COMPONENTS_TOPIC]
        topics += [t for j in JOINT_NAMES for t in (command_topic(j), terms_topic(j))]
        if grip:
            topics += [GRIP_TORQUES_TOPIC, GRIP_TERMS_TOPIC]
    out = {resolve(t, namespace): n_steps + 1 for t in topics}
    frames = len(marker_steps(n_steps, marker_every))
    if frames:
        out[resolve(MARKERS_TOPIC, namespace)] = frames
    return out


def plant_values(
    files: Sequence[Path], overrides: Mapping[str, Mapping[str, Any]]
) -> Mapping[str, Any]:
    """The run's plant parameters, resolved (files, then overrides)."""
    schemas = graph_schemas()
    return resolve_node_params(
        files, PLANT_NODE, schemas[PLANT_NODE], node_params(PLANT_NODE, overrides, schemas)
    ).values


def plant_marker_every(files: Sequence[Path], overrides: Mapping[str, Mapping[str, Any]]) -> int:
    """Steps between two marker frames of the run's plant (its ``marker_period_s`` and dt)."""
    v = plant_values(files, overrides)
    return marker_every(v["marker_period_s"], v["dt_s"])


def expected_graph(
    record: bool,
    recorded_topics: Sequence[str] = (),
    namespace: str = "/",
    grip: bool = False,
    controllers: str = "per_joint",
) -> dict[str, dict[str, list[str]]]:
    """{topic: {"pub": [nodes], "sub": [nodes]}} that must be present before sim time starts;
    topics fully qualified in ``namespace`` (as the nodes' diagnostics report them); ``grip``:
    with the grip-force controller; ``controllers``: the per-joint nodes or the manager."""
    manager = controllers == "manager"
    ctrl = [MANAGER_NODE] if manager else list(CONTROLLER_NODES)
    g: dict[str, dict[str, list[str]]] = {
        JOINT_STATES_TOPIC: {
            "pub": [PLANT_NODE],
            "sub": ctrl + [DISTURBANCE_NODE] + ([] if manager else [TRAJECTORY_NODE]),
        },
        REFERENCE_TOPIC: {"pub": [MANAGER_NODE if manager else TRAJECTORY_NODE], "sub": []}
        if manager
        else {"pub": [TRAJECTORY_NODE], "sub": ctrl},
        DISTURBANCE_TORQUES_TOPIC: {"pub": [DISTURBANCE_NODE], "sub": [PLANT_NODE]},
        DISTURBANCE_COMPONENTS_TOPIC: {"pub": [DISTURBANCE_NODE], "sub": []},
        INTERACTION_TOPIC: {"pub": [PLANT_NODE], "sub": []},
        ARM1_TIP_WRENCH_TOPIC: {"pub": [PLANT_NODE], "sub": []},
        ARM2_TIP_WRENCH_TOPIC: {"pub": [PLANT_NODE], "sub": []},
        EVENTS_TOPIC: {"pub": [PLANT_NODE], "sub": []},
        MARKERS_TOPIC: {"pub": [PLANT_NODE], "sub": []},
        START_TOPIC: {"pub": [], "sub": [PLANT_NODE]},
    }
    for j, n in zip(JOINT_NAMES, ctrl * 4 if manager else ctrl):
        g[command_topic(j)] = {"pub": [n], "sub": [PLANT_NODE]}
        g[terms_topic(j)] = {"pub": [n], "sub": []}
    if manager:  # the vector a ros2_control robot would take, for the recorders
        g[EFFORT_COMMANDS_TOPIC] = {"pub": [MANAGER_NODE], "sub": []}
    if grip:
        for t in (JOINT_STATES_TOPIC, ARM1_TIP_WRENCH_TOPIC, ARM2_TIP_WRENCH_TOPIC):
            g[t]["sub"].append(GRIP_NODE)
        g[GRIP_TORQUES_TOPIC] = {"pub": [GRIP_NODE], "sub": [PLANT_NODE]}
        g[GRIP_TERMS_TOPIC] = {"pub": [GRIP_NODE], "sub": []}
    g = {resolve(t, namespace): spec for t, spec in g.items()}
    if record:
        for topic in recorded_topics:
            if topic in g:
                g[topic]["sub"].append(RECORDER_NODE)
    return g


def graph_publishers(
    record: bool,
    recorded_topics: Sequence[str] = (),
    namespace: str = "/",
    grip: bool = False,
    controllers: str = "per_joint",
) -> dict[str, list[str]]:
    """{fully qualified topic: [the nodes that publish it]} of every topic a node of the graph
    subscribes to: the graph file of :mod:`dualarm_msgs_util.guard` (a publisher of any other node,
    or a second one of a listed name, is foreign)."""
    exp = expected_graph(record, recorded_topics, namespace, grip, controllers)
    pubs = {t: list(spec["pub"]) for t, spec in exp.items()}
    pubs[resolve(START_TOPIC, namespace)] = [COLLECTOR_NODE]
    pubs[resolve(COLLECTOR_PROGRESS_TOPIC, namespace)] = [COLLECTOR_NODE]
    pubs[DIAGNOSTICS_TOPIC] = list(graph_nodes(grip, controllers))
    pubs[CLOCK_TOPIC] = [PLANT_NODE]
    for t in recorded_topics:  # recorded, but published by nobody in a simulated run (hardware)
        pubs.setdefault(t, [])
    return pubs


def node_params(
    node: str, overrides: Mapping[str, Mapping[str, Any]], schemas: Mapping
) -> dict[str, Any]:
    """The ``-p`` overrides of ``node``: wildcard ones it has, then its own."""
    names = {s.name for s in schemas[node]}
    out = {k: v for k, v in overrides.get(WILDCARD, {}).items() if k in names}
    out.update(overrides.get(node, {}))
    return out


def run_overrides(
    plant_model: str,
    controller: str,
    timing_mode: str,
    overrides: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    """The run's overrides per node: the caller's, plus model, controller type, joint, timing
    mode."""
    ov: dict[str, dict[str, Any]] = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault(PLANT_NODE, {}).update(
        {"model": plant_model, "timing_mode": timing_mode, "start_on_trigger": True}
    )
    if timing_mode == "lockstep":  # the collector is in the run: never run away from it
        ov[PLANT_NODE].setdefault("collector_window_steps", COLLECTOR_WINDOW_STEPS)
    for j, n in zip(JOINT_NAMES, CONTROLLER_NODES):
        ov.setdefault(n, {}).update({"controller_type": controller, "joint": j})
        if timing_mode == "realtime":  # the plant does not wait: answer the newest state only
            ov[n].setdefault("state_policy", "latest")
    if timing_mode == "realtime":
        ov.setdefault(TRAJECTORY_NODE, {}).setdefault("state_policy", "latest")
    for k, v in manager_overrides(timing_mode).items():
        ov.setdefault(MANAGER_NODE, {}).setdefault(k, v)
    return ov


def check_run(
    files: Sequence[Path],
    overrides: Mapping[str, Mapping[str, Any]],
    grip: bool = False,
    controllers: str = "per_joint",
) -> None:
    """Every file against every schema, then each node's resolved values with its overrides
    (ParamError); the manager reads the controllers' and the trajectory's sections too."""
    schemas = graph_schemas()
    check_files(files, schemas)
    nodes = graph_nodes(grip, controllers)
    if controllers == "manager":
        from dualarm_hardware.controller_manager import ManagerSetup

        ManagerSetup.from_files(files, overrides=overrides)
        nodes = tuple(n for n in nodes if n != MANAGER_NODE)
    for node in nodes:
        resolve_node_params(files, node, schemas[node], node_params(node, overrides, schemas))


@dataclass
class SimRun:
    """One simulated run, resolved before anything starts: its files and overrides, its nodes,
    its task, its directories and what its bag must hold."""

    files: list[Path]
    ov: dict[str, dict[str, Any]]
    plant_model: str
    controller: str
    timing_mode: str
    controllers: str
    namespace: str
    grip: bool
    nodes: tuple[str, ...]
    task: Any
    name: str
    out_dir: Path
    log_dir: Path
    result_path: Path
    bag_dir: Path
    record: bool
    recorded: Sequence[str]
    expected: dict[str, int]
    domain: int
    #: the live view's collector configuration (launch.live_config), None without --live
    live: dict[str, Any] | None = None


def run_ros_graph(
    files: Sequence[str | Path],
    plant_model: str,
    controller: str,
    out_dir: str | Path,
    *,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    domain_id: int | None = None,
    composed: bool = False,
    timing_mode: str = "lockstep",
    record: bool = True,
    progress: bool = True,
    connect_timeout_s: float = 60.0,
    run_timeout_s: float | None = None,
    stall_timeout_s: float = STALL_TIMEOUT_S,
    stop_timeout_s: float = supervisor.INT_TIMEOUT_S,
    namespace: str = "/",
    on_started: Callable[[dict[str, supervisor.Child]], None] | None = None,
    load_series: bool = True,
    run_name: str | None = None,
    controllers: str = "per_joint",
    live: LiveAddress | None = None,
    live_rate_hz: float = DISPLAY_RATE_HZ,
) -> EngineResult:
    """Run ``controller`` on ``plant_model`` through the ROS graph; return the collected result.

    files: params files (later wins). overrides: ``{node or '/**': {param: value}}`` as
    :func:`dualarm_engine.inprocess.node_overrides` gives. out_dir: logs go to
    ``out_dir/logs/<controller>/``, the bag (``record``) to ``out_dir/bag/<controller>/``, the
    time series, streamed row by row as the collector assembles it, to
    ``out_dir/timeseries_<controller>.csv`` (``EngineResult.series_path``; ``load_series``: also
    read it back into ``EngineResult.series``, else that is None and memory stays flat).
    domain_id: ROS_DOMAIN_ID of the run (default :func:`default_domain_id`). composed: every node
    in one process on one executor. timing_mode: ``lockstep`` | ``realtime``. run_timeout_s:
    wall-time limit of the whole run (default: none in lockstep -- the plant's own timeout ends a
    stalled run -- and 10 x t_end + 60 s in realtime). stall_timeout_s: wall time without any
    progress of sim time (once started) after which the run fails -- the plant's lockstep timeout
    names a missing answer much sooner, so this catches a process that hangs outright; before
    stopping, every child is asked to write the stacks of all its threads to its log (SIGUSR1).
    stop_timeout_s: how long each node has to end by itself on the stop request (SIGINT) before
    SIGTERM.
    namespace: ROS namespace of every node (``-r __ns:=``), so the graph's relative topic names
    resolve under it. on_started: called with the children once sim time started (tests use it
    to kill a node). run_name: the run's name in ``out_dir`` (logs, bag, time series; default
    ``controller``; ``dualarm-run --grip`` names a grip run ``<controller>_grip``). controllers:
    ``per_joint`` (trajectory_node and four fuzzy_controller_node, the default) or ``manager``
    (controller_manager_node: the same cores in one node and one update loop). live: serve the
    run to Foxglove on this address (``dualarm-live``, :mod:`dualarm_recording.live`) at
    ``live_rate_hz`` messages per topic per second.

    Raises ParamError (bad parameters; nothing was started), GraphError (a node failed; every
    process stopped), KeyboardInterrupt (after stopping every process).
    """
    run = resolve_run(
        files,
        plant_model,
        controller,
        out_dir,
        overrides=overrides,
        domain_id=domain_id,
        timing_mode=timing_mode,
        record=record,
        namespace=namespace,
        run_name=run_name,
        controllers=controllers,
    )
    if live is not None:  # served by the collector, which takes every data topic anyway
        run.live = live_config(live, live_rate_hz, run.log_dir)
    children, protocol = graph_children(run, composed, connect_timeout_s)
    if run_timeout_s is None and timing_mode == "realtime":
        run_timeout_s = 10.0 * run.task.t_end + 60.0
    bar = Bar(
        run.task.t_end,
        f"{plant_model}/{run.name} (ros{', composed' if composed else ''})",
        enabled=progress,
    )
    outcome = launch_graph(
        children,
        protocol,
        graph_run_env(run),
        run.result_path,
        bar,
        timeouts=Timeouts(
            start_s=connect_timeout_s + 30.0,
            stall_s=stall_timeout_s,
            run_s=run_timeout_s,
            stop_s=stop_timeout_s,
        ),
        on_started=on_started,
        log_dir=run.log_dir,
        catch_up=_recorder_catch_up(run) if record else None,
    )
    return collect_result(run, outcome, composed, load_series)


def resolve_run(
    files: Sequence[str | Path],
    plant_model: str,
    controller: str,
    out_dir: str | Path,
    *,
    overrides: Mapping[str, Mapping[str, Any]] | None,
    domain_id: int | None,
    timing_mode: str,
    record: bool,
    namespace: str,
    run_name: str | None,
    controllers: str,
) -> SimRun:
    """Check the options and every parameter (ParamError; nothing started), then prepare the run
    directory: the logs' (an old result removed) and, when recording, an empty bag's."""
    if timing_mode not in TIMING_MODES:
        raise ParamError(
            f"timing_mode = {timing_mode!r}: must be one of {', '.join(TIMING_MODES)}"
        )
    if controllers not in CONTROLLER_SIDES:
        raise ParamError(
            f"controllers = {controllers!r}: must be one of {', '.join(CONTROLLER_SIDES)}"
        )
    files = [Path(f).resolve() for f in files]
    namespace = check_namespace(namespace)
    ov = run_overrides(plant_model, controller, timing_mode, overrides)
    check_run(files, ov, controllers=controllers)
    # grip-force control: the plant waits for the grip torques, so the grip node must run too
    grip = bool(plant_values(files, ov)["grip_torques_enabled"])
    if grip:
        check_run(files, ov, grip, controllers)
    from .collector import robot_task

    _, task = robot_task(files, ov)

    out_dir = Path(out_dir)
    name = run_name or controller
    log_dir = out_dir / "logs" / name
    log_dir.mkdir(parents=True, exist_ok=True)
    result_path = log_dir / "result.pkl"
    if result_path.exists():
        result_path.unlink()
    domain = default_domain_id() if domain_id is None else int(domain_id)
    recorded: Sequence[str] = ()
    bag_dir = out_dir / "bag" / name
    if record:
        recorded = [t.name for t in graph_topics(namespace)]
        if bag_dir.exists():
            shutil.rmtree(bag_dir)
        bag_dir.parent.mkdir(parents=True, exist_ok=True)
    expected = (
        recorded_counts(timing_mode, task.n_steps, namespace, plant_marker_every(files, ov), grip)
        if record
        else {}
    )
    return SimRun(
        files=files,
        ov=ov,
        plant_model=plant_model,
        controller=controller,
        timing_mode=timing_mode,
        controllers=controllers,
        namespace=namespace,
        grip=grip,
        nodes=graph_nodes(grip, controllers),
        task=task,
        name=name,
        out_dir=out_dir,
        log_dir=log_dir,
        result_path=result_path,
        bag_dir=bag_dir,
        record=record,
        recorded=recorded,
        expected=expected,
        domain=domain,
    )


def graph_run_env(run: SimRun) -> dict[str, str]:
    """The children's environment: the run's domain; every child dies with us
    (lifeline.install); only the graph's own publishers (guard.py; its graph file written
    here)."""
    env = child_env(run.domain)
    env[lifeline.PARENT_ENV] = str(os.getpid())
    graph_file = run.log_dir / "graph.json"
    pubs = graph_publishers(run.record, run.recorded, run.namespace, run.grip, run.controllers)
    graph_file.write_text(json.dumps(pubs, indent=1) + "\n")
    env[GRAPH_FILE_ENV] = str(graph_file)
    return env


def collector_config(run: SimRun, connect_timeout_s: float) -> dict[str, Any]:
    """The collector's configuration (its own process, or in the composed one)."""
    return {
        "files": [str(f) for f in run.files],
        "overrides": run.ov,
        "result": str(run.result_path),
        "expect": expected_graph(
            run.record, run.recorded, run.namespace, run.grip, run.controllers
        ),
        "namespace": run.namespace,
        "connect_timeout_s": connect_timeout_s,
        "final_wait_s": 2.0,
        "progress": True,
        "diagnostics_from": list(run.nodes),
        "grip": run.grip,
        "timing_mode": run.timing_mode,
        # rows streamed to the run directory as they are assembled (flat memory)
        "series_csv": str(run.out_dir / f"timeseries_{run.name}.csv"),
        "live": run.live,
    }


def graph_node_args(run: SimRun) -> dict[str, list[str]]:
    """Each node's ``--ros-args``; the manager reads the four controllers' and the trajectory's
    sections: their overrides go in a params file of the run, after the others."""
    schemas = graph_schemas()
    node_args = {
        n: ros_args(n, run.files, node_params(n, run.ov, schemas), run.namespace)
        for n in run.nodes
        if n != MANAGER_NODE
    }
    if MANAGER_NODE in run.nodes:
        ov_file = run.log_dir / "overrides.yaml"
        ov_file.write_text(overrides_yaml(run.ov))
        node_args[MANAGER_NODE] = ros_args(MANAGER_NODE, run.files + [ov_file], {}, run.namespace)
    return node_args


def graph_children(
    run: SimRun, composed: bool, connect_timeout_s: float
) -> tuple[dict[str, supervisor.Child], str]:
    """The run's children (their configuration files written) and the protocol child's name: the
    collector and one process per node, or the composed process; then the recorder."""
    collector_cfg = collector_config(run, connect_timeout_s)
    node_args = graph_node_args(run)
    children: dict[str, supervisor.Child] = {}
    log_dir = run.log_dir
    if composed:
        cfg_path = log_dir / "composed.json"
        nodes = [{"name": n, "role": NODE_ROLES[n], "ros_args": node_args[n]} for n in run.nodes]
        cfg_path.write_text(json.dumps({"nodes": nodes, "collector": collector_cfg}, indent=1))
        children["composed"] = protocol_child(
            "composed", "dualarm_bringup.composed", cfg_path, log_dir / "composed.log"
        )
        protocol = "composed"
    else:
        cfg_path = log_dir / "collector.json"
        cfg_path.write_text(json.dumps(collector_cfg, indent=1))
        children[COLLECTOR_NODE] = protocol_child(
            COLLECTOR_NODE,
            "dualarm_bringup.collector",
            cfg_path,
            log_dir / f"{COLLECTOR_NODE}.log",
        )
        for n in run.nodes:
            script, module = NODE_EXECUTABLES[n]
            children[n] = supervisor.Child(
                n, executable(script, module) + node_args[n], log_dir / f"{n}.log", module=module
            )
        protocol = COLLECTOR_NODE
    if run.record:
        children[RECORDER_NODE] = recorder_child(
            run.bag_dir, log_dir, sim_time=True, namespace=run.namespace
        )
    return children, protocol


def _recorder_catch_up(run: SimRun) -> Callable[[supervisor.SignalCounter], None]:
    """Wait (bounded) until the bag holds every message a complete run publishes."""

    def catch_up(sigs: supervisor.SignalCounter) -> None:
        wait_for_counts(run.bag_dir, run.expected, timeout_s=RECORDER_CATCH_UP_S, stop=sigs)

    return catch_up


def collect_result(
    run: SimRun, outcome: LaunchOutcome, composed: bool, load_series: bool
) -> EngineResult:
    """The collector's result file, the launch's times and the bag's counts as an
    :class:`EngineResult`."""
    with open(outcome.done_path, "rb") as fh:
        res = pickle.load(fh)
    info_in = res["info"]
    ros_info = _ros_info(run, outcome, info_in, composed)
    if run.timing_mode == "realtime":
        ros_info["realtime"] = _realtime_info(info_in)
    if run.record:
        ros_info["bag"] = str(run.bag_dir)
        ros_info["bag_lost_messages"] = _bag_lost(run)
    series_path = Path(res["series_csv"]) if res.get("series_csv") else None
    series = res["series"]
    if series is None and load_series:
        series = read_csv(series_path)
    return EngineResult(
        series=series,
        series_path=series_path,
        events=res["events"],
        wall_s=float(info_in.get("loop_wall_s") or 0.0),
        info={"ros": ros_info, "saturation": _saturation(info_in.get("diagnostics") or {})},
    )


def _ros_info(run: SimRun, outcome: LaunchOutcome, info_in: Mapping, composed: bool) -> dict:
    report = info_in.get("plant_report") or {}
    return {
        "engine": "ros",
        "controllers": run.controllers,
        "composed": composed,
        "timing_mode": run.timing_mode,
        "domain_id": run.domain,
        "startup_wall_s": outcome.startup_wall_s,
        "loop_wall_s": info_in.get("loop_wall_s"),
        "total_wall_s": outcome.total_wall_s,
        "rejected_messages": {n: r for n, r in info_in.get("rejected_messages", {}).items() if r},
        "lockstep_resends": report.get("resends", 0),
        # times the plant held a state because the collector was collector_window_steps behind
        "lockstep_held_for_collector": report.get("held", 0),
        "stopped": outcome.stopped,
        "cpu_s": outcome.cpu_rounded(),
    }


def _realtime_info(info_in: Mapping) -> dict:
    report = info_in.get("plant_report") or {}
    out = {
        k: report.get(k)
        for k in (
            "period_target_s",
            "period_mean_s",
            "period_max_s",
            "missed_deadlines",
            "late_answers",
            "watchdog_trips",
            "sim_over_wall",
        )
    }
    out["incomplete_rows"] = info_in.get("incomplete_rows", 0)
    # answering the newest state only, a controller drops a state it could not answer in
    # time: that row has no command (NaN), the plant held the previous one
    diags = info_in.get("diagnostics") or {}
    out["dropped_states"] = {n: diags.get(n, {}).get("dropped_states") for n in CONTROLLER_NODES}
    return out


def _bag_lost(run: SimRun) -> dict[str, int]:
    """Messages lost per topic: the bag's sequence gaps, and the tail short of the expected
    counts."""
    lost = dict(bag_lost(run.bag_dir) or {})
    got = bag_counts(run.bag_dir)
    for topic, n in run.expected.items():  # a tail that never arrived leaves no sequence gap
        short = n - got.get(topic, 0) - lost.get(topic, 0)
        if short > 0:
            lost[topic] = lost.get(topic, 0) + short
    return lost


def _saturation(diagnostics: Mapping[str, dict]) -> dict:
    """The controllers' final counters, as :func:`dualarm_engine.inprocess.saturation_info`
    gives them."""
    m = diagnostics.get(MANAGER_NODE)
    if m is not None:  # the manager reports them as lists, JOINT_NAMES order
        return {
            k: list(m.get(k) or [None] * 4)
            for k in ("effort_limit_N_m", "saturated_samples", "windup_held_samples")
        }
    d = [diagnostics.get(n, {}) for n in CONTROLLER_NODES]
    return {
        "effort_limit_N_m": [x.get("effort_limit_N_m") for x in d],
        "saturated_samples": [x.get("saturated_samples") for x in d],
        "windup_held_samples": [x.get("windup_held_samples") for x in d],
    }
