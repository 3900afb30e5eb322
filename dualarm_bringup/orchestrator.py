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

The orchestrator itself does not use rclpy: it only supervises processes.
"""

from __future__ import annotations

import json
import os
import pickle
import queue
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from dualarm_hardware.controller_manager import MANAGER_NODE
from dualarm_msgs_util import lifeline
from dualarm_model.scene import marker_every, marker_steps
from dualarm_msgs_util.dds import graph_env
from dualarm_msgs_util.guard import GRAPH_FILE_ENV
from dualarm_msgs_util.progress import (
    DONE,
    FAILED,
    PROGRESS,
    STARTED,
    Bar,
    eof_line,
    is_protocol,
    parse,
)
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
    yaml_text,
)

from . import supervisor
from dualarm_engine.inprocess import EngineResult
from dualarm_recording.bag import bag_counts, bag_lost, graph_topics, wait_for_counts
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
RECORDER_NODE = "recorder"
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


# : Default range of per-run domain ids (Fast DDS: 0..232; 0 is everyone's default, stay away from
# it).
DOMAIN_RANGE = (100, 200)


class GraphError(RuntimeError):
    """The ROS run failed. ``node`` names the node (or 'collector' / 'orchestrator')."""

    def __init__(self, node: str, message: str):
        super().__init__(f"node '{node}': {message}")
        self.node = node


def default_domain_id() -> int:
    """A domain id for this run, derived from the pid (so parallel runs rarely collide)."""
    lo, hi = DOMAIN_RANGE
    return lo + os.getpid() % (hi - lo)


def _executable(script: str, module: str) -> list[str]:
    """The console script next to this interpreter, else ``python -m module``."""
    exe = Path(sys.executable).parent / script
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", module]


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


def ros_args(
    node: str, files: Sequence[Path], params: Mapping[str, Any], namespace: str = "/"
) -> list[str]:
    args = ["--ros-args", "-r", f"__node:={node}"]
    if namespace != "/":
        args += ["-r", f"__ns:={namespace}"]
    for f in files:
        args += ["--params-file", str(f)]
    for k, v in params.items():
        args += ["-p", f"{k}:={yaml_text(v)}"]
    return args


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


class _Lines(threading.Thread):
    """Reads protocol lines (``@@...``) of a child's stdout into a queue; other lines go to its
    log."""

    def __init__(self, child: supervisor.Child, q: queue.Queue):
        super().__init__(daemon=True)
        self.child, self.q = child, q

    def run(self):
        for line in self.child.proc.stdout:
            line = line.rstrip("\n")
            if is_protocol(line):
                self.q.put((self.child.name, line))
            elif self.child.log is not None:
                try:
                    self.child.log.write(line + "\n")
                except ValueError:
                    break
        self.q.put((self.child.name, eof_line()))


def poll_children(
    children: Mapping[str, supervisor.Child], protocol: str, result_path: Path
) -> Path | None:
    """The result file once the ``protocol`` child (collector or composed process) has exited 0
    having written it; None while every child runs. Any other exit: GraphError naming the child,
    its last error line and its log."""
    for c in children.values():
        code = c.poll()
        if code is None:
            continue
        if c.name == protocol and code == 0 and result_path.exists():
            return result_path
        detail = c.error_line()
        raise GraphError(
            c.name,
            f"exited with code {code} before the end of the run"
            + (f": {detail}" if detail else "")
            + f" (log: {c.log_path})",
        )
    return None


def _hurried(count: int) -> None:
    what = "killing what is left" if count > 1 else "stopping now, the recorder closes its bag"
    print(f"dualarm-run: interrupted again: {what}", file=sys.stderr, flush=True)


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
    namespace: str = "/",
    on_started: Callable[[dict[str, supervisor.Child]], None] | None = None,
    load_series: bool = True,
    run_name: str | None = None,
    controllers: str = "per_joint",
) -> EngineResult:
    """Run ``controller`` on ``plant_model`` through the ROS graph; return the collected result.

    files: params files (later wins). overrides: ``{node or '/**': {param: value}}`` as
    :func:`dualarm_engine.inprocess.node_overrides` gives. out_dir: logs go to
    ``out_dir/logs/<controller>/``, the bag (``record``) to ``out_dir/bag/<controller>/``, the
    time series, streamed row by row as the collector assembles it, to
    ``out_dir/timeseries_<controller>.csv`` (``EngineResult.series_path``; ``load_series``: also
    read it back into ``EngineResult.series``, else that is None and memory stays flat).
    domain_id: ROS_DOMAIN_ID of the run (default :func:`default_domain_id`). composed: every node
    in
    one process on one executor. timing_mode: ``lockstep`` | ``realtime``. run_timeout_s: wall-time
    limit of the whole run (default: none in lockstep -- the plant's own timeout ends a stalled
    run --
    and 10 x t_end + 60 s in realtime). stall_timeout_s: wall time without any progress of sim time
    (once started) after which the run fails -- the plant's lockstep timeout names a missing answer
    much sooner, so this catches a process that hangs outright; before stopping, every child is
    asked to write the stacks of all its threads to its log (SIGUSR1). namespace: ROS namespace of
    every
    node (``-r __ns:=``), so the graph's relative topic names resolve under it. on_started: called
    with the children once sim time started
    (tests use it to kill a node). run_name: the run's name in ``out_dir`` (logs, bag, time series;
    default ``controller``; ``dualarm-run --grip`` names a grip run ``<controller>_grip``).
    controllers: ``per_joint`` (trajectory_node and four fuzzy_controller_node, the default) or
    ``manager`` (controller_manager_node: the same cores in one node and one update loop).

    Raises ParamError (bad parameters; nothing was started), GraphError (a node failed; every
    process stopped), KeyboardInterrupt (after stopping every process).
    """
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
    nodes = graph_nodes(grip, controllers)
    schemas = graph_schemas()
    from .collector import robot_task

    _, task = robot_task(files, ov)

    out_dir = Path(out_dir)
    run_name = run_name or controller
    log_dir = out_dir / "logs" / run_name
    log_dir.mkdir(parents=True, exist_ok=True)
    result_path = log_dir / "result.pkl"
    if result_path.exists():
        result_path.unlink()
    domain = default_domain_id() if domain_id is None else int(domain_id)
    env = graph_env(domain)
    env.update({"PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0"})
    env[lifeline.PARENT_ENV] = str(os.getpid())  # every child dies with us (lifeline.install)

    recorded: Sequence[str] = ()
    bag_dir = out_dir / "bag" / run_name
    if record:
        recorded = [t.name for t in graph_topics(namespace)]
        if bag_dir.exists():
            shutil.rmtree(bag_dir)
        bag_dir.parent.mkdir(parents=True, exist_ok=True)
    collector_cfg = {
        "files": [str(f) for f in files],
        "overrides": ov,
        "result": str(result_path),
        "expect": expected_graph(record, recorded, namespace, grip, controllers),
        "namespace": namespace,
        "connect_timeout_s": connect_timeout_s,
        "final_wait_s": 2.0,
        "progress": True,
        "diagnostics_from": list(nodes),
        "grip": grip,
        "timing_mode": timing_mode,
        # rows streamed to the run directory as they are assembled (flat memory)
        "series_csv": str(out_dir / f"timeseries_{run_name}.csv"),
    }

    graph_file = log_dir / "graph.json"
    graph_file.write_text(
        json.dumps(graph_publishers(record, recorded, namespace, grip, controllers), indent=1)
        + "\n"
    )
    env[GRAPH_FILE_ENV] = str(graph_file)  # only the graph's own publishers (guard.py)

    children: dict[str, supervisor.Child] = {}
    node_args = {
        n: ros_args(n, files, node_params(n, ov, schemas), namespace)
        for n in nodes
        if n != MANAGER_NODE
    }
    if MANAGER_NODE in nodes:
        # it reads the four controllers' and the trajectory's sections: their overrides go in a
        # params file of the run, after the others
        from .hardware import overrides_yaml

        ov_file = log_dir / "overrides.yaml"
        ov_file.write_text(overrides_yaml(ov))
        node_args[MANAGER_NODE] = ros_args(MANAGER_NODE, files + [ov_file], {}, namespace)
    if composed:
        cfg_path = log_dir / "composed.json"
        cfg_path.write_text(
            json.dumps(
                {
                    "nodes": [
                        {"name": n, "role": NODE_ROLES[n], "ros_args": node_args[n]} for n in nodes
                    ],
                    "collector": collector_cfg,
                },
                indent=1,
            )
        )
        children["composed"] = supervisor.Child(
            "composed",
            [sys.executable, "-m", "dualarm_bringup.composed", str(cfg_path)],
            log_dir / "composed.log",
            stdout_pipe=True,
        )
        protocol = "composed"
    else:
        cfg_path = log_dir / "collector.json"
        cfg_path.write_text(json.dumps(collector_cfg, indent=1))
        children[COLLECTOR_NODE] = supervisor.Child(
            COLLECTOR_NODE,
            [sys.executable, "-m", "dualarm_bringup.collector", str(cfg_path)],
            log_dir / f"{COLLECTOR_NODE}.log",
            stdout_pipe=True,
        )
        for n in nodes:
            children[n] = supervisor.Child(
                n, _executable(*NODE_EXECUTABLES[n]) + node_args[n], log_dir / f"{n}.log"
            )
        protocol = COLLECTOR_NODE
    if record:
        children[RECORDER_NODE] = supervisor.Child(
            RECORDER_NODE,
            _executable("dualarm-record", "dualarm_recording.record_node")
            + [
                "--out",
                str(bag_dir),
                "--namespace",
                namespace,
                "--ros-args",
                "-r",
                f"__node:={RECORDER_NODE}",
                "-r",
                f"__ns:={namespace}",
                "-p",
                "use_sim_time:=true",
            ],
            log_dir / f"{RECORDER_NODE}.log",
        )

    if run_timeout_s is None and timing_mode == "realtime":
        run_timeout_s = 10.0 * task.t_end + 60.0
    bar = Bar(
        task.t_end,
        f"{plant_model}/{run_name} (ros{', composed' if composed else ''})",
        enabled=progress,
    )
    lines: queue.Queue = queue.Queue()
    t_launch = time.monotonic()
    t_started = None
    t_moved = None  # wall time (monotonic) of the last start/progress line
    t_sim_last = 0.0
    done_path = None
    failure: GraphError | None = None
    how: dict[str, str] = {}
    try:
        for c in children.values():
            supervisor.start(c, env)
        _Lines(children[protocol], lines).start()
        while done_path is None:
            try:
                _name, line = lines.get(timeout=0.05)
            except queue.Empty:
                line = None
            msg = parse(line) if line is not None else None
            if msg is not None:
                if msg.kind == PROGRESS:
                    t_moved = time.monotonic()
                    t_sim_last = round(min(msg.t_s, task.t_end), 6)
                    bar.update_to(t_sim_last)
                elif msg.kind == STARTED:
                    t_started = t_moved = time.monotonic()
                    if on_started is not None:
                        on_started(children)
                elif msg.kind == DONE:
                    done_path = Path(msg.path)
                    break
                elif msg.kind == FAILED:
                    raise GraphError(msg.who, msg.message)
            done_path = poll_children(children, protocol, result_path)
            if t_started is None and time.monotonic() - t_launch > connect_timeout_s + 30.0:
                raise GraphError(
                    "orchestrator",
                    f"the graph did not start within {connect_timeout_s + 30.0:.0f} s",
                )
            if t_moved is not None and time.monotonic() - t_moved > stall_timeout_s:
                supervisor.dump_stacks(children.values())
                raise GraphError(
                    "orchestrator",
                    f"no progress for {stall_timeout_s:.0f} s of wall time (sim time at "
                    f"{t_sim_last:g} s); the stacks of every process are at the end of its log "
                    f"({log_dir})",
                )
            if run_timeout_s is not None and time.monotonic() - t_launch > run_timeout_s:
                raise GraphError(
                    "orchestrator",
                    f"the run did not finish within {run_timeout_s:.0f} s of wall time",
                )
    except GraphError as exc:
        failure = exc
    finally:
        # A Ctrl-C (or SIGTERM/SIGHUP) from here on shortens the stop instead of cutting it off.
        with supervisor.SignalCounter(_hurried) as sigs:
            t_end_loop = time.monotonic()
            cpu = {n: supervisor.cpu_seconds(c) for n, c in children.items()}
            graph = [c for n, c in children.items() if n != RECORDER_NODE]
            expected = (
                recorded_counts(
                    timing_mode, task.n_steps, namespace, plant_marker_every(files, ov), grip
                )
                if record
                else {}
            )
            if (
                expected
                and failure is None
                and done_path is not None
                and children[RECORDER_NODE].poll() is None
            ):
                # The publishers' queues go with them: let a lagging recorder take the tail first.
                wait_for_counts(bag_dir, expected, timeout_s=RECORDER_CATCH_UP_S, stop=sigs)
            how = supervisor.stop(graph, hurry=sigs)
            if RECORDER_NODE in children:
                how.update(
                    supervisor.stop(
                        [children[RECORDER_NODE]],
                        int_timeout_s=20.0,
                        term_timeout_s=5.0,
                        hurry=sigs,
                    )
                )
            bar.close()
        if sigs.count and failure is None:
            raise KeyboardInterrupt
    if failure is not None:
        raise failure
    with open(done_path, "rb") as fh:
        res = pickle.load(fh)
    info_in = res["info"]
    report = info_in.get("plant_report") or {}
    ros_info = {
        "engine": "ros",
        "controllers": controllers,
        "composed": composed,
        "timing_mode": timing_mode,
        "domain_id": domain,
        "startup_wall_s": (t_started - t_launch) if t_started else None,
        "loop_wall_s": info_in.get("loop_wall_s"),
        "total_wall_s": t_end_loop - t_launch,
        "rejected_messages": {n: r for n, r in info_in.get("rejected_messages", {}).items() if r},
        "lockstep_resends": report.get("resends", 0),
        # times the plant held a state because the collector was collector_window_steps behind
        "lockstep_held_for_collector": report.get("held", 0),
        "stopped": how,
        "cpu_s": {n: (round(v, 3) if v is not None else None) for n, v in cpu.items()},
    }
    if timing_mode == "realtime":
        ros_info["realtime"] = {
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
        ros_info["realtime"]["incomplete_rows"] = info_in.get("incomplete_rows", 0)
        # answering the newest state only, a controller drops a state it could not answer in
        # time: that row has no command (NaN), the plant held the previous one
        diags = info_in.get("diagnostics") or {}
        ros_info["realtime"]["dropped_states"] = {
            n: diags.get(n, {}).get("dropped_states") for n in CONTROLLER_NODES
        }
    if record:
        ros_info["bag"] = str(bag_dir)
        lost = dict(bag_lost(bag_dir) or {})
        got = bag_counts(bag_dir)
        for topic, n in expected.items():  # a tail that never arrived leaves no sequence gap
            short = n - got.get(topic, 0) - lost.get(topic, 0)
            if short > 0:
                lost[topic] = lost.get(topic, 0) + short
        ros_info["bag_lost_messages"] = lost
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
