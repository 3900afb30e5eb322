"""The hardware engine of ``dualarm-run`` (``--engine hardware``): the controller side against a
robot.

:func:`run_hardware_graph` starts, watches and stops what runs on our side of a ros2_control robot
(docs/hardware.md): ``stamp_relay``, ``trajectory``, the four ``<joint>_controller`` and
``effort_bridge`` -- no plant, no disturbance. By default they are composed in one process (each
still its own rclpy node, as in a component container; ``dualarm_bringup.composed``), or each
in its own process (``composed=False``). With them run the monitor (``hardware_monitor``: it reads
``/diagnostics`` only, so it costs the 1 kHz loop nothing) and, when recording, ``dualarm-record``
on the wall clock. The params files get ``params/hardware.yaml`` appended (wall clock, controllers
answering the newest state only, the bridge's section).

The run starts when the relay takes the robot's first state (the robot is started by the user,
before or after), ends ``final_wait_s`` after the relay reported t_end (the bridge has then sent
its
safe command), and every process is stopped and reaped on success, failure and Ctrl-C by the
launch loop ``run_ros_graph`` uses too (:func:`dualarm_bringup.launch.launch_graph`).
The result (:class:`EngineResult`): the time series rebuilt from the bag (one
row per state the relay forwarded; commands NaN where a state was not answered), no events, and in
``info["hardware"]`` the relay's rate statistics, the bridge's command latency and counters, and
each controller's counters (states dropped, saturated samples).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from dualarm_msgs_util.progress import Bar
from dualarm_msgs_util.names import CONTROLLER_NODES, JOINT_NAMES, TRAJECTORY_NODE
from dualarm_hardware.controller_manager import MANAGER_NODE
from dualarm_msgs_util.params import WILDCARD, check_files, resolve_node_params

from . import supervisor
from dualarm_engine.inprocess import EngineResult
from .launch import (
    LIVE_NODE,
    RECORDER_NODE,
    LaunchOutcome,
    Timeouts,
    child_env,
    default_domain_id,
    executable,
    launch_graph,
    overrides_yaml,
    protocol_child,
    live_child,
    recorder_child,
    ros_args,
)
from dualarm_engine.schemas import graph_schemas
from dualarm_recording.live import DISPLAY_RATE_HZ, LiveAddress

RELAY_NODE = "stamp_relay"
BRIDGE_NODE = "effort_bridge"
MONITOR = "hardware_monitor"
#: The controller side: node -> (role, console script, module).
HARDWARE_NODES = {
    TRAJECTORY_NODE: ("trajectory", "trajectory_node", "dualarm_trajectory.trajectory_node"),
    **{
        n: ("controller", "fuzzy_controller_node", "dualarm_fuzzy_control.fuzzy_controller_node")
        for n in CONTROLLER_NODES
    },
    BRIDGE_NODE: ("bridge", "effort_bridge_node", "dualarm_hardware.effort_bridge_node"),
    RELAY_NODE: ("relay", "stamp_relay_node", "dualarm_hardware.stamp_relay_node"),
}


def hardware_params_file() -> Path:
    """``params/hardware.yaml`` (the source tree's, or the installed share directory's)."""
    from dualarm_msgs_util.param_files import params_dir

    return params_dir() / "hardware.yaml"


def _node_params(
    node: str, overrides: Mapping[str, Mapping[str, Any]], schemas: Mapping
) -> dict[str, Any]:
    names = {s.name for s in schemas[node]}
    out = {k: v for k, v in overrides.get(WILDCARD, {}).items() if k in names}
    out.update({k: v for k, v in overrides.get(node, {}).items() if k in names})
    return out


#: ``controllers``: the controller manager (one node, one update loop; the default) or the
#: per-joint nodes (relay, trajectory, four controllers, bridge).
CONTROLLER_SIDES = ("manager", "per_joint")


def run_hardware_graph(
    files: Sequence[str | Path],
    controller: str,
    out_dir: str | Path,
    *,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    domain_id: int | None = None,
    controllers: str = "manager",
    composed: bool = True,
    record: bool = True,
    progress: bool = True,
    robot_timeout_s: float = 60.0,
    final_wait_s: float = 2.0,
    fifo_priority: int = 0,
    on_started: Callable[[dict], None] | None = None,
    live: LiveAddress | None = None,
    live_rate_hz: float = DISPLAY_RATE_HZ,
) -> EngineResult:
    """Run the controller side (``controller`` = pi_pd | pd) against the robot; see the module doc.

    files: the run's params files (``params/hardware.yaml`` is appended). overrides: ``{node or
    '/**': {param: value}}``. domain_id: the robot's ROS_DOMAIN_ID (default: one per run, which
    only a robot started on it can reach -- tests and the bench pass theirs). controllers:
    ``manager`` (``controller_manager_node``, driven through its lifecycle by the monitor) or
    ``per_joint`` (the six nodes, ``composed`` in one process or not). robot_timeout_s: wall time
    to the first robot state. fifo_priority > 0: the manager's (or the composed) process asks for
    SCHED_FIFO at that priority (falls back with a warning when not permitted). live: serve the
    run to Foxglove on this address (``dualarm-live``; wall-clock log time) at ``live_rate_hz``.

    Raises ParamError (before anything starts), GraphError (a node failed, or no robot), and
    KeyboardInterrupt (after stopping everything).
    """
    if controllers not in CONTROLLER_SIDES:
        raise ValueError(f"controllers = {controllers!r}: expected one of {CONTROLLER_SIDES}")
    files, ov = hardware_files(files, controller, overrides)
    schemas = graph_schemas()
    check_files(files, schemas)
    log_dir, result_path, bag_dir = run_dirs(out_dir, controller, record)
    side = HardwareSide(files, ov, log_dir, result_path, robot_timeout_s, final_wait_s)
    # The run starts once the recorder reads the states. Not the live view: it subscribes only
    # while a client does, so waiting for it would wait for someone to open Foxglove.
    observers = int(record)
    if controllers == "manager":
        side.manager(fifo_priority, observers)
    else:
        side.per_joint(schemas, composed, fifo_priority, observers)
    children = side.children
    if record:
        children[RECORDER_NODE] = recorder_child(bag_dir, log_dir, sim_time=False)
    if live is not None:
        children[LIVE_NODE] = live_child(live, log_dir, sim_time=False, rate_hz=live_rate_hz)
    domain = default_domain_id() if domain_id is None else int(domain_id)
    task = side.task
    desc = f"hardware/{controller}" + (
        " (manager)" if controllers == "manager" else (" (composed)" if composed else "")
    )
    outcome = launch_graph(
        children,
        side.protocol,
        child_env(domain),
        result_path,
        Bar(task.t_end, desc, enabled=progress, time_label="s step time"),
        timeouts=Timeouts(t_end_s=10.0 * task.t_end + 60.0),
        first=(RECORDER_NODE,),
        on_started=on_started,
    )
    info = run_info(outcome, controllers, composed, domain)
    series = None
    if record:
        info["bag"] = str(bag_dir)
        from dualarm_msgs_util.robot import RobotParams

        robot = RobotParams.from_files(files, node=TRAJECTORY_NODE)
        series = hardware_series(bag_dir, robot, task)
    return EngineResult(
        series=series,
        events=[],
        wall_s=float(info.get("loop_wall_s") or 0.0),
        info={"hardware": info},
    )


def hardware_files(
    files: Sequence[str | Path], controller: str, overrides: Mapping[str, Mapping[str, Any]] | None
) -> tuple[list[Path], dict[str, dict[str, Any]]]:
    """The run's params files (``params/hardware.yaml`` appended) and overrides (each
    controller's type and joint)."""
    files = [Path(f).resolve() for f in files]
    hw = hardware_params_file().resolve()
    if hw not in files:
        files = files + [hw]
    ov: dict[str, dict[str, Any]] = {k: dict(v) for k, v in (overrides or {}).items()}
    for j, n in zip(JOINT_NAMES, CONTROLLER_NODES):
        ov.setdefault(n, {}).update({"controller_type": controller, "joint": j})
    return files, ov


def run_dirs(out_dir: str | Path, controller: str, record: bool) -> tuple[Path, Path, Path]:
    """The run's log directory (an old result removed), result file and bag directory (emptied
    when recording)."""
    out_dir = Path(out_dir)
    log_dir = out_dir / "logs" / controller
    log_dir.mkdir(parents=True, exist_ok=True)
    result_path = log_dir / "hardware.json"
    if result_path.exists():
        result_path.unlink()
    bag_dir = out_dir / "bag" / controller
    if record:
        if bag_dir.exists():
            shutil.rmtree(bag_dir)
        bag_dir.parent.mkdir(parents=True, exist_ok=True)
    return log_dir, result_path, bag_dir


def run_info(outcome: LaunchOutcome, controllers: str, composed: bool, domain: int) -> dict:
    """The monitor's result (the nodes' last diagnostics) and the launch's times, in the
    report's terms."""
    diags = json.loads(outcome.done_path.read_text())["diagnostics"]
    extra = dict(
        composed=composed if controllers == "per_joint" else None,
        controllers=controllers,
        domain=domain,
        cpu_s=outcome.cpu_rounded(),
        how=outcome.stopped,
        startup_wall_s=outcome.startup_wall_s,
        total_wall_s=outcome.total_wall_s,
    )
    if controllers == "manager":
        return manager_info(diags.get(MANAGER_NODE, {}), **extra)
    return hardware_info(diags, **extra)


class HardwareSide:
    """The processes of one controller side, their monitor, and the run's task."""

    def __init__(self, files, overrides, log_dir, result_path, robot_timeout_s, final_wait_s):
        self.files, self.ov, self.log_dir = files, overrides, log_dir
        self.children: dict[str, supervisor.Child] = {}
        self.monitor_cfg = {
            "result": str(result_path),
            "robot_timeout_s": robot_timeout_s,
            "final_wait_s": final_wait_s,
        }
        self.protocol = MONITOR
        self.task = None

    def _monitor(self, **cfg) -> None:
        self.monitor_cfg.update(cfg, dt_s=self.task.dt)
        cfg_path = self.log_dir / "monitor.json"
        cfg_path.write_text(json.dumps(self.monitor_cfg, indent=1))
        self.children[MONITOR] = protocol_child(
            MONITOR, "dualarm_bringup.hardware_monitor", cfg_path, self.log_dir / f"{MONITOR}.log"
        )

    def manager(self, fifo_priority: int, observers: int) -> None:
        """``controller_manager_node`` (the lifecycle transitions from the monitor); observers:
        1 when the run records, else 0."""
        from dualarm_hardware.controller_manager import ManagerSetup

        ov = self.ov
        # k = 0 once the recorder reads the grid states: the bag holds the run from step 0 on
        ov.setdefault(MANAGER_NODE, {}).setdefault("min_subscribers", observers)
        ov_file = self.log_dir / "overrides.yaml"
        ov_file.write_text(overrides_yaml(ov))
        files = self.files + [ov_file]
        setup = ManagerSetup.from_files(files)  # every value checked before anything starts
        self.task = setup.task
        module = "dualarm_hardware.controller_manager_node"
        cmd = executable("controller_manager_node", module)
        if fifo_priority > 0:
            cmd += ["--fifo-priority", str(int(fifo_priority))]
        self.children[MANAGER_NODE] = supervisor.Child(
            MANAGER_NODE,
            cmd + ros_args(MANAGER_NODE, files, {}),
            self.log_dir / f"{MANAGER_NODE}.log",
            module=module,
        )
        self._monitor(relay=MANAGER_NODE, bridge=MANAGER_NODE, manage=[MANAGER_NODE])

    def per_joint(self, schemas, composed: bool, fifo_priority: int, observers: int) -> None:
        """The relay, the trajectory, the four controllers and the bridge; observers: as in
        :meth:`manager`."""
        ov, files = self.ov, self.files
        # k = 0 once the relay's state reaches the controllers, the trajectory, the bridge and
        # the observers: discovery of another process can take a second or more.
        ov.setdefault(RELAY_NODE, {}).setdefault("min_subscribers", 6 + observers)
        values = {
            node: resolve_node_params(
                files, node, schemas[node], _node_params(node, ov, schemas)
            ).values
            for node in HARDWARE_NODES
        }
        from dualarm_msgs_util.robot import TaskParams

        self.task = TaskParams.from_values(values[RELAY_NODE])
        node_args = {n: ros_args(n, files, _node_params(n, ov, schemas)) for n in HARDWARE_NODES}
        if not composed:
            self._monitor(relay=RELAY_NODE)
            for n, (_role, script, module) in HARDWARE_NODES.items():
                self.children[n] = supervisor.Child(
                    n,
                    executable(script, module) + node_args[n],
                    self.log_dir / f"{n}.log",
                    module=module,
                )
            return
        self.monitor_cfg.update(relay=RELAY_NODE, dt_s=self.task.dt)
        cfg_path = self.log_dir / "composed.json"
        cfg_path.write_text(
            json.dumps(
                {
                    "nodes": [
                        {"name": n, "role": HARDWARE_NODES[n][0], "ros_args": node_args[n]}
                        for n in HARDWARE_NODES
                    ],
                    "monitor": self.monitor_cfg,
                    "fifo_priority": int(fifo_priority),
                },
                indent=1,
            )
        )
        self.children["composed"] = protocol_child(
            "composed", "dualarm_bringup.composed", cfg_path, self.log_dir / "composed.log"
        )
        self.protocol = "composed"


#: The robot's rate statistics both controller sides report (``stamp_relay.RelayStats``).
PERIOD_KEYS = (
    "periods",
    "period_mean_s",
    "period_jitter_s",
    "period_min_s",
    "period_max_s",
    "max_period_error_s",
    "periods_outside_tolerance",
    "rate_mismatch",
    "drift_s",
)


def manager_info(d: Mapping[str, Any], **extra) -> dict:
    """The manager's last diagnostics in the report's terms (its relay part as ``relay``, its
    writes and latency as ``bridge``, per joint as ``controllers``) and whole as ``manager``."""
    loop = None
    if d.get("first_in_stamp_ns") is not None and d.get("last_in_stamp_ns") is not None:
        loop = (d["last_in_stamp_ns"] - d["first_in_stamp_ns"]) * 1e-9
    relay = {
        "accepted": d.get("accepted"),
        "published": d.get("answered"),
        "not_forwarded": d.get("not_answered"),
        "rejected_total": d.get("rejected_total"),
        "after_end": d.get("after_end"),
        **{k: d.get(k) for k in PERIOD_KEYS},
        "vectors_per_state": (d["vectors_sent"] / d["accepted"] if d.get("accepted") else None),
    }
    bridge = {
        "sent": d.get("vectors_sent"),
        "complete": d.get("vectors_sent"),
        "filled": 0,
        "expired_dropped": 0,
        "superseded": d.get("not_answered"),
        "non_finite": d.get("non_finite_commands"),
        "safe_sent": d.get("safe_sent"),
        "states_seen": d.get("states_taken"),
        "overruns": d.get("overruns"),
        **{
            k: d.get(k)
            for k in ("latency_p50_s", "latency_p99_s", "latency_max_s", "latency_histogram")
        },
    }
    ctrl = {
        n: {
            "answered": d.get("answered"),
            "dropped_states": d.get("not_answered"),
            "saturated_samples": (d.get("saturated_samples") or [None] * 4)[i],
            "windup_held_samples": (d.get("windup_held_samples") or [None] * 4)[i],
            "effort_limit_N_m": (d.get("effort_limit_N_m") or [None] * 4)[i],
        }
        for i, n in enumerate(CONTROLLER_NODES)
    }
    return {
        "engine": "hardware",
        **extra,
        "dt_s": d.get("dt_s"),
        "loop_wall_s": loop,
        "relay": relay,
        "bridge": bridge,
        "controllers": ctrl,
        "manager": dict(d),
        "rejected_messages": {MANAGER_NODE: d.get("rejected")} if d.get("rejected") else {},
    }


def hardware_info(diags: Mapping[str, dict], **extra) -> dict:
    """The relay's, the bridge's and the controllers' last diagnostics, in the report's terms."""
    relay = diags.get(RELAY_NODE, {})
    bridge = diags.get(BRIDGE_NODE, {})
    keys_relay = (
        "accepted",
        "published",
        "not_forwarded",
        "rejected_total",
        "after_end",
        "waiting",
        *PERIOD_KEYS,
        "vectors_per_state",
    )
    keys_bridge = (
        "sent",
        "complete",
        "filled",
        "expired_dropped",
        "superseded",
        "stale",
        "non_finite",
        "watchdog_filled",
        "watchdog_trips",
        "safe_sent",
        "states_seen",
        "latency_p50_s",
        "latency_p99_s",
        "latency_max_s",
        "lag_p50_steps",
        "lag_p99_steps",
        "lag_max_steps",
        "latency_histogram",
    )
    ctrl = {}
    for n in CONTROLLER_NODES:
        d = diags.get(n, {})
        ctrl[n] = {
            k: d.get(k)
            for k in (
                "answered",
                "dropped_states",
                "stale",
                "saturated_samples",
                "windup_held_samples",
                "effort_limit_N_m",
            )
        }
    dt = relay.get("dt_s")
    loop = None
    if relay.get("first_in_stamp_ns") is not None and relay.get("last_in_stamp_ns") is not None:
        loop = (relay["last_in_stamp_ns"] - relay["first_in_stamp_ns"]) * 1e-9
    return {
        "engine": "hardware",
        **extra,
        "dt_s": dt,
        "loop_wall_s": loop,
        "relay": {k: relay.get(k) for k in keys_relay},
        "bridge": {k: bridge.get(k) for k in keys_bridge},
        "controllers": ctrl,
        "rejected_messages": {n: d.get("rejected") for n, d in diags.items() if d.get("rejected")},
    }


def hardware_series(bag: str | Path, robot, task) -> dict[str, np.ndarray]:
    """One row per state the relay forwarded (``/joint_states`` with its reference); the
    controllers'
    commands and terms where they answered it, NaN where not; plant columns NaN (no plant)."""
    from dualarm_model.kinematics import fk

    from dualarm_recording.reader import header_stamp_ns, read_bag, vector_fields
    from dualarm_engine.timeseries import COLUMNS
    from dualarm_msgs_util import layouts, names

    msgs, _ = read_bag(bag)
    dt_ns = task.dt * 1e9
    state = {}
    for _t, m in msgs.get(names.JOINT_STATES_TOPIC, []):
        state[int(round(header_stamp_ns(m.header.stamp) / dt_ns))] = m
    ref = {
        int(round(header_stamp_ns(m.header.stamp) / dt_ns)): m
        for _t, m in msgs.get(names.REFERENCE_TOPIC, [])
    }
    ks = sorted(k for k in state if k in ref)
    idx = {k: i for i, k in enumerate(ks)}
    s = {c: np.full(len(ks), np.nan) for c in COLUMNS}
    s["t_s"] = np.array([k * task.dt for k in ks])
    for k, i in idx.items():
        m, r = state[k], ref[k]
        for jj, j in enumerate(JOINT_NAMES):
            s[f"q_{j}"][i], s[f"dq_{j}"][i] = m.position[jj], m.velocity[jj]
            s[f"q_ref_{j}"][i], s[f"dq_ref_{j}"][i] = r.position[jj], r.velocity[jj]
            s[f"e_{j}"][i] = r.position[jj] - m.position[jj]
            s[f"de_{j}"][i] = r.velocity[jj] - m.velocity[jj]
    for j in JOINT_NAMES:
        for _t, m in msgs.get(names.command_topic(j), []):
            i = idx.get(int(round(header_stamp_ns(m.header.stamp) / dt_ns)))
            if i is not None and len(m.effort) == 1:
                s[f"u_{j}"][i] = m.effort[0]
        for _t, m in msgs.get(names.terms_topic(j), []):
            d = dict(zip(vector_fields(m, layouts.TERMS_FIELDS), m.data))
            i = idx.get(int(round(d["stamp_s"] / task.dt)))
            if i is not None:
                s[f"u_pd_{j}"][i], s[f"u_pi_{j}"][i], s[f"u_ff_{j}"][i] = (
                    d["u_pd_N_m"],
                    d["u_pi_N_m"],
                    d["u_ff_N_m"],
                )
    q = np.column_stack([s[f"q_{j}"] for j in JOINT_NAMES]) if ks else np.zeros((0, 4))
    for i, row in enumerate(q):
        t1, t2 = fk(robot, 0, row[0:2]), fk(robot, 1, row[2:4])
        s["tip1_x_m"][i], s["tip1_y_m"][i], s["tip2_x_m"][i], s["tip2_y_m"][i] = (
            t1[0],
            t1[1],
            t2[0],
            t2[1],
        )
    return s


def hardware_metrics(series: Mapping[str, np.ndarray] | None, info: Mapping, task) -> dict:
    """Tracking (answered or not, every forwarded state) and the hardware counters of one run."""
    out: dict[str, Any] = {
        "rows": 0 if series is None else int(len(series["t_s"])),
        "steps": task.n_steps + 1,
    }
    if series is not None and len(series["t_s"]):
        from dualarm_engine.timeseries import joint_columns

        t = series["t_s"]
        e = np.column_stack([series[c] for c in joint_columns("e")])
        u = np.column_stack([series[c] for c in joint_columns("u")])
        approach = t < task.t_grasp - 0.5 * task.dt
        absmax = lambda a: np.nanmax(np.abs(a), axis=0).tolist() if len(a) else [None] * 4  # noqa: E731
        out.update(
            {
                "rows": int(len(t)),
                "steps": task.n_steps + 1,
                "final_abs_error_rad": np.abs(e[-1]).tolist(),
                "max_abs_error_rad": {
                    "approach": absmax(e[approach]),
                    "transport": absmax(e[~approach]),
                },
                "answered_fraction": float(np.mean(np.all(np.isfinite(u), axis=1))),
                "max_abs_torque_Nm": absmax(u),
            }
        )
    out.update(
        {
            k: info.get(k)
            for k in ("relay", "bridge", "controllers", "composed", "cpu_s", "loop_wall_s")
        }
    )
    return out
