"""The collector: the orchestrator's node inside the graph (its own process, or composed).

It (1) waits until the graph is connected -- every expected publisher and subscriber of every topic
present, and its own subscriptions matched -- then publishes the plant's start trigger; (2)
subscribes to the state, reference, commands, controller terms, disturbance components, interaction,
events and diagnostics, and assembles row k of the time series from the messages stamped t_k with
the same :class:`~dualarm_sim.bringup.timeseries.TimeSeriesBuilder` the in-process engine uses;
(3) when row N is in and the plant reported ``run_complete``, writes the result (pickle) and stops.

Progress goes to stdout as lines ``@@progress <sim time s>`` (the orchestrator draws the bar).

    python -m dualarm_sim.bringup.collector CONFIG.json [--ros-args ...]

CONFIG (JSON): files, overrides ({node: {name: value}}), result (path), expect ({topic: {"pub":
[nodes], "sub": [nodes]}}), connect_timeout_s, final_wait_s, progress (bool).
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String

from dualarm_msgs_util.conversions import (
    MessageError, parse_diagnostic, parse_event, read_joint_state, read_labelled, step_of)
from dualarm_msgs_util.layouts import DISTURBANCE_FIELDS, INTERACTION_FIELDS, TERMS_FIELDS
from dualarm_msgs_util.names import (
    COLLECTOR_NODE, DIAGNOSTICS_TOPIC, DISTURBANCE_COMPONENTS_TOPIC, EVENTS_TOPIC, INTERACTION_TOPIC, JOINT_NAMES,
    JOINT_STATES_TOPIC, PLANT_NODE, REFERENCE_TOPIC, START_TOPIC, command_topic, terms_topic)
from dualarm_msgs_util.params import WILDCARD, resolve_node_params
from dualarm_msgs_util.qos import DATA_QOS, DIAGNOSTICS_QOS, EVENTS_QOS, START_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import EXIT_OK, EXIT_RUN_FAILED

from .schemas import graph_schemas
from .timeseries import TimeSeriesBuilder

#: Event kinds of the node layer that are reported in ``info``, not in the run's event list.
NODE_REPORT_KINDS = ("run_complete", "lockstep_timeout")


def robot_task(files, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> tuple[RobotParams, TaskParams]:
    """Robot and task as the plant node resolves them (files, then the wildcard and plant overrides)."""
    schema = graph_schemas()[PLANT_NODE]
    names = {s.name for s in schema}
    ov = {**(overrides or {}).get(WILDCARD, {}), **(overrides or {}).get(PLANT_NODE, {})}
    v = resolve_node_params(files, PLANT_NODE, schema, {k: x for k, x in ov.items() if k in names}).values
    return RobotParams.from_values(v), TaskParams.from_values(v)


def emit(line: str) -> None:
    """A protocol line for the orchestrator on stdout."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


class Collector(Node):
    def __init__(self, cfg: Mapping[str, Any], *, context=None):
        super().__init__(COLLECTOR_NODE, context=context, use_global_arguments=False)
        self.cfg = dict(cfg)
        self.robot, self.task = robot_task(cfg["files"], cfg.get("overrides"))
        self.dt, self.n = self.task.dt, self.task.n_steps
        self.builder = TimeSeriesBuilder(self.robot, self.task)
        self.exit_request: tuple[int, str] | None = None
        self.done = False
        self.rejected: dict[str, int] = {}
        self.js: dict[int, tuple] = {}
        self.ref: dict[int, tuple] = {}
        self.cmd: list[dict[int, float]] = [{} for _ in JOINT_NAMES]
        self.terms: list[dict[int, np.ndarray]] = [{} for _ in JOINT_NAMES]
        self.dist: dict[int, np.ndarray] = {}
        self.inter: dict[int, np.ndarray] = {}
        self.events: list[dict] = []
        self.node_events: list[dict] = []
        self.plant_report: dict | None = None
        self.diagnostics: dict[str, dict] = {}
        self.next_row = 0
        self.subs = [
            self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_state, DATA_QOS),
            self.create_subscription(JointState, REFERENCE_TOPIC, self._on_reference, DATA_QOS),
            self.create_subscription(Float64MultiArray, DISTURBANCE_COMPONENTS_TOPIC, self._on_disturbance, DATA_QOS),
            self.create_subscription(Float64MultiArray, INTERACTION_TOPIC, self._on_interaction, DATA_QOS),
            self.create_subscription(String, EVENTS_TOPIC, self._on_event, EVENTS_QOS),
        ]
        for j, joint in enumerate(JOINT_NAMES):
            self.subs.append(self.create_subscription(
                JointState, command_topic(joint), lambda m, j=j: self._on_command(j, m), DATA_QOS))
            self.subs.append(self.create_subscription(
                Float64MultiArray, terms_topic(joint), lambda m, j=j: self._on_terms(j, m), DATA_QOS))
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, DIAGNOSTICS_QOS)
        self.pub_start = self.create_publisher(Empty, START_TOPIC, START_QOS)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.t0 = time.monotonic()
        self.t_start: float | None = None
        self.t_rows_done: float | None = None
        self.progress_every = max(1, self.n // 200)
        self._graph_timer = self.create_timer(0.02, self._check_graph, clock=self.steady)
        self._end_timer = None

    # -- graph connection and start ----------------------------------------------------------------
    def missing_endpoints(self) -> list[str]:
        """What the graph still lacks: '<topic>: no publisher <node>' / 'no subscriber <node>' lines."""
        out = []
        for topic, spec in self.cfg["expect"].items():
            pubs = {i.node_name for i in self.get_publishers_info_by_topic(topic)}
            subs = {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}
            out += [f"{topic}: no publisher {n}" for n in spec.get("pub", ()) if n not in pubs]
            out += [f"{topic}: no subscriber {n}" for n in spec.get("sub", ()) if n not in subs]
        for sub in self.subs:
            if sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: collector subscription not matched yet")
        if self.pub_start.get_subscription_count() < 1:
            out.append(f"{START_TOPIC}: start trigger not matched to the plant yet")
        return out

    def _check_graph(self) -> None:
        missing = self.missing_endpoints()
        if not missing:
            self._graph_timer.cancel()
            self.t_start = time.monotonic()
            self.pub_start.publish(Empty())
            emit(f"@@started {self.t_start - self.t0:.3f}")
            return
        if time.monotonic() - self.t0 > self.cfg.get("connect_timeout_s", 60.0):
            self._graph_timer.cancel()
            msg = ("graph not connected after %.0f s: " % (time.monotonic() - self.t0)) + "; ".join(missing)
            emit("@@failed collector: " + msg)
            self.get_logger().error(msg)
            self.exit_request = (EXIT_RUN_FAILED, msg)

    # -- messages ----------------------------------------------------------------------------------
    def _reject(self, topic: str, exc: MessageError) -> None:
        key = f"{topic}: {exc.reason}"
        self.rejected[key] = self.rejected.get(key, 0) + 1
        if self.rejected[key] == 1:
            self.get_logger().warning(f"rejected a message on {topic}: {exc}")

    def _on_state(self, msg: JointState) -> None:
        try:
            k = step_of(msg.header.stamp, self.dt)
            q, dq = read_joint_state(msg, JOINT_NAMES, ("position", "velocity"))
        except MessageError as exc:
            return self._reject(JOINT_STATES_TOPIC, exc)
        if k >= self.next_row:
            self.js.setdefault(k, (q, dq))
            self._rows()

    def _on_reference(self, msg: JointState) -> None:
        try:
            k = step_of(msg.header.stamp, self.dt)
            q, dq = read_joint_state(msg, JOINT_NAMES, ("position", "velocity"))
        except MessageError as exc:
            return self._reject(REFERENCE_TOPIC, exc)
        if k >= self.next_row:
            self.ref.setdefault(k, (q, dq))
            self._rows()

    def _on_command(self, j: int, msg: JointState) -> None:
        try:
            k = step_of(msg.header.stamp, self.dt)
            (u,) = read_joint_state(msg, [JOINT_NAMES[j]], ("effort",))
        except MessageError as exc:
            return self._reject(command_topic(JOINT_NAMES[j]), exc)
        if k >= self.next_row:
            self.cmd[j].setdefault(k, u[0])
            self._rows()

    def _labelled(self, topic, msg, fields, allow_inf=()):
        try:
            v = read_labelled(msg, fields, allow_inf)
            k = int(round(v[0] / self.dt))
            if abs(v[0] - k * self.dt) > 1e-9 or k < 0:
                raise MessageError("stamp", f"stamp_s = {v[0]!r} is not on the control grid")
        except MessageError as exc:
            self._reject(topic, exc)
            return None, None
        return k, v

    def _on_terms(self, j: int, msg: Float64MultiArray) -> None:
        k, v = self._labelled(terms_topic(JOINT_NAMES[j]), msg, TERMS_FIELDS)
        if k is not None and k >= self.next_row:
            self.terms[j].setdefault(k, v)
            self._rows()

    def _on_disturbance(self, msg: Float64MultiArray) -> None:
        k, v = self._labelled(DISTURBANCE_COMPONENTS_TOPIC, msg, DISTURBANCE_FIELDS)
        if k is not None and k >= self.next_row:
            self.dist.setdefault(k, v)
            self._rows()

    def _on_interaction(self, msg: Float64MultiArray) -> None:
        k, v = self._labelled(INTERACTION_TOPIC, msg, INTERACTION_FIELDS, allow_inf=("friction_margin_N",))
        if k is not None and k >= self.next_row:
            self.inter.setdefault(k, v)
            self._rows()

    def _on_event(self, msg: String) -> None:
        try:
            ev = parse_event(msg)
        except MessageError as exc:
            return self._reject(EVENTS_TOPIC, exc)
        if ev["kind"] == "run_complete":
            self.plant_report = ev["detail"]
            self._maybe_end()
        elif ev["kind"] in NODE_REPORT_KINDS:
            self.node_events.append(ev)
        else:
            self.events.append(ev)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diagnostics[st.name] = parse_diagnostic(st)

    # -- rows --------------------------------------------------------------------------------------
    def _complete(self, k: int) -> bool:
        return (k in self.js and k in self.ref and k in self.dist and k in self.inter
                and all(k in c for c in self.cmd) and all(k in t for t in self.terms))

    def _rows(self) -> None:
        while self.next_row <= self.n and self._complete(self.next_row):
            k = self.next_row
            q, dq = self.js.pop(k)
            q_ref, dq_ref = self.ref.pop(k)
            u = np.array([c.pop(k) for c in self.cmd])
            terms = [t.pop(k) for t in self.terms]
            d = self.dist.pop(k)
            i = self.inter.pop(k)
            self.builder.add_row(
                k, q=q, dq=dq, q_ref=q_ref, dq_ref=dq_ref, u=u,
                u_pd=[t[1] for t in terms], u_pi=[t[2] for t in terms], u_ff=[t[3] for t in terms],
                noise=d[1:5], elastic=d[5:9], F1=i[1], F2=i[2], Fs1y=i[3], Fs2y=i[4], friction_margin=i[5],
                mismatch=(i[6], i[7]), grasped=bool(i[8] > 0.5), load_pos=(i[9], i[10]))
            self.next_row = k + 1
            if k % self.progress_every == 0 or k == self.n:
                if self.cfg.get("progress", True):
                    emit(f"@@progress {k * self.dt:.6f}")
        if self.next_row > self.n and self.t_rows_done is None:
            self.t_rows_done = time.monotonic()
            self._maybe_end()

    # -- end ---------------------------------------------------------------------------------------
    def _maybe_end(self) -> None:
        if self.t_rows_done is None or self.plant_report is None or self._end_timer is not None:
            return
        # Give the responders a moment for their final diagnostics (their counters), then finish.
        self._end_t0 = time.monotonic()
        self._end_timer = self.create_timer(0.01, self._end_check, clock=self.steady)

    def _end_check(self) -> None:
        want = set(self.cfg.get("diagnostics_from", ()))
        final = {n for n, d in self.diagnostics.items() if d.get("final")}
        if not want <= final and time.monotonic() - self._end_t0 < self.cfg.get("final_wait_s", 2.0):
            return
        self._end_timer.cancel()
        self.write_result()
        self.done = True
        self.exit_request = (EXIT_OK, "")

    def result(self) -> dict:
        loop = (self.t_rows_done - self.t_start) if self.t_start is not None else None
        diag_rejected = {n: d.get("rejected", {}) for n, d in self.diagnostics.items()}
        info = {
            "startup_wall_s": (self.t_start - self.t0) if self.t_start is not None else None,
            "loop_wall_s": loop,
            "plant_report": self.plant_report,
            "node_events": self.node_events,
            "diagnostics": self.diagnostics,
            "rejected_messages": {"collector": dict(self.rejected), **diag_rejected},
        }
        return {"series": self.builder.finish(), "events": self.events, "info": info}

    def write_result(self) -> None:
        path = Path(self.cfg["result"])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as fh:
            pickle.dump(self.result(), fh)
        tmp.replace(path)
        emit(f"@@done {path}")


def main(argv=None) -> int:
    from dualarm_msgs_util.runtime import _Stop, make_executor, run_nodes, shutdown_nodes
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2:
        print("usage: python -m dualarm_sim.bringup.collector CONFIG.json [--ros-args ...]", file=sys.stderr)
        return 2
    cfg = json.loads(Path(argv[1]).read_text())
    stop = _Stop()
    stop.install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = Collector(cfg)
    ex = make_executor()
    ex.add_node(node)
    try:
        code = run_nodes([node], ex, stop)
    finally:
        shutdown_nodes([node], ex, drain_s=0.2)
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
