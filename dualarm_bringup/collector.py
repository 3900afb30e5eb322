"""The collector: the orchestrator's node inside the graph (its own process, or composed).

It (1) waits until the graph is connected -- every expected publisher and subscriber of every topic
present, and its own subscriptions matched -- then publishes the plant's start trigger; (2)
subscribes to the state, reference, commands, controller terms, disturbance components,
interaction,
events and diagnostics, and assembles row k of the time series from the messages stamped t_k with
the same :class:`~dualarm_engine.timeseries.TimeSeriesBuilder` the in-process engine uses;
(3) when row N is in and the plant reported ``run_complete``, writes the result (pickle) and stops.

Progress goes to stdout as lines ``@@progress <sim time s>`` (the orchestrator draws the bar).

    python -m dualarm_bringup.collector CONFIG.json [--ros-args ...]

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
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String, UInt64

from dualarm_msgs_util.conversions import (
    MessageError,
    check_joint_arrays,
    check_labelled,
    parse_diagnostic,
    parse_event,
    parse_joint_state_raw,
    parse_labelled_raw,
)
from dualarm_msgs_util.guard import PublisherGuard, guarded, load_graph_publishers
from dualarm_msgs_util.layouts import (
    DISTURBANCE_FIELDS,
    GRIP_TERMS_FIELDS,
    INTERACTION_FIELDS,
    TERMS_FIELDS,
)
from dualarm_msgs_util.names import (
    COLLECTOR_NODE,
    COLLECTOR_PROGRESS_TOPIC,
    DIAGNOSTICS_TOPIC,
    DISTURBANCE_COMPONENTS_TOPIC,
    EVENTS_TOPIC,
    GRIP_TERMS_TOPIC,
    GRIP_TORQUES_TOPIC,
    INTERACTION_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    PLANT_NODE,
    REFERENCE_TOPIC,
    START_TOPIC,
    command_topic,
    resolve,
    terms_topic,
)
from dualarm_msgs_util.params import WILDCARD, resolve_node_params
from dualarm_msgs_util.progress import done_line, emit, failed_line, progress_line, started_line
from dualarm_msgs_util.qos import DATA_QOS, DIAGNOSTICS_QOS, EVENTS_QOS, LATEST_QOS, START_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import EXIT_OK, EXIT_RUN_FAILED, exit_now
from dualarm_msgs_util.timing import stamp_ns, step_index, step_time

from dualarm_engine.schemas import graph_schemas
from dualarm_engine.timeseries import COLUMNS, GRIP_COLUMNS, CsvRowSink, TimeSeriesBuilder

#: Event kinds of the node layer that are reported in ``info``, not in the run's event list.
NODE_REPORT_KINDS = ("run_complete", "lockstep_timeout")


def robot_task(
    files, overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> tuple[RobotParams, TaskParams]:
    """Robot and task as the plant node resolves them (files, then the wildcard and plant
    overrides)."""
    schema = graph_schemas()[PLANT_NODE]
    names = {s.name for s in schema}
    ov = {**(overrides or {}).get(WILDCARD, {}), **(overrides or {}).get(PLANT_NODE, {})}
    v = resolve_node_params(
        files, PLANT_NODE, schema, {k: x for k, x in ov.items() if k in names}
    ).values
    return RobotParams.from_values(v), TaskParams.from_values(v)


#: Lockstep: wall time (s) after the plant's end, with no row assembled, before the collector
#: declares the missing messages lost.
LOST_WAIT_S = 5.0


class Collector:
    """The orchestrator's node. Not on an executor: :meth:`poll` takes every queued message of its
    subscriptions in one go (raw CDR, decoded directly), so the collector wakes ~100 times a second
    instead of once per message -- on a 2-core machine its CPU competes with the control loop's."""

    def __init__(self, cfg: Mapping[str, Any], *, context=None, callbacks: bool = False):
        #: callbacks: messages are handled by subscription callbacks of an executor the node is
        #: added to (the composed process, where a polling reader would be starved by the busy
        #: executor and lose samples); else taken in :meth:`poll`.
        self.callbacks = callbacks
        # In the run's namespace, so its relative subscriptions resolve as the nodes' topics do.
        self.node = Node(
            COLLECTOR_NODE,
            namespace=cfg.get("namespace", "/"),
            context=context,
            use_global_arguments=False,
        )
        self.cfg = dict(cfg)
        self.robot, self.task = robot_task(cfg["files"], cfg.get("overrides"))
        self.dt, self.n = self.task.dt, self.task.n_steps
        #: grip-force control: the grip torques and terms are part of every row
        self.grip = bool(cfg.get("grip", False))
        # Rows go to the CSV as they are assembled (flat memory), when the config names one.
        cols = COLUMNS + (GRIP_COLUMNS if self.grip else ())
        self.sink = CsvRowSink(cfg["series_csv"], cols) if cfg.get("series_csv") else None
        self.builder = TimeSeriesBuilder(self.robot, self.task, sink=self.sink, grip=self.grip)
        self.exit_request: tuple[int, str] | None = None
        self.done = False
        self.rejected: dict[str, int] = {}
        self.js: dict[int, tuple] = {}
        self.ref: dict[int, tuple] = {}
        self.cmd: list[dict[int, float]] = [{} for _ in JOINT_NAMES]
        self.terms: list[dict[int, np.ndarray]] = [{} for _ in JOINT_NAMES]
        self.dist: dict[int, np.ndarray] = {}
        self.inter: dict[int, np.ndarray] = {}
        self.grip_tau: dict[int, np.ndarray] = {}
        self.grip_terms: dict[int, np.ndarray] = {}
        self.events: list[dict] = []
        self.node_events: list[dict] = []
        self.plant_report: dict | None = None
        self.diagnostics: dict[str, dict] = {}
        self.diag_t: dict[str, float] = {}  # when each node last reported (monotonic s)
        self.next_row = 0
        #: realtime: the plant does not wait, so a controller may skip states; a row's torque is
        #: then the one the plant applied over [t_k, t_k+1) (the effort of state k+1), and the
        #: parts nobody answered are NaN.
        self.realtime = cfg.get("timing_mode", "lockstep") == "realtime"
        self.applied: dict[int, np.ndarray] = {}
        self.filled_rows = 0
        self.max_lag = 0  # most states received ahead of the next row to assemble (steps)
        self.newest_state = -1
        self._progress_sent = -1
        node = self.node
        #: Started by dualarm-run: only the graph's own publishers (dualarm_msgs_util.guard).
        pubs = load_graph_publishers()
        self.guard = PublisherGuard(node, pubs) if pubs is not None else None
        self._topic_of: dict[int, str] = {}  # id(subscription) -> its topic as names gives it

        def noop(_m):  # never called: messages are taken in poll()
            pass

        self.live, self.live_view = self._live(cfg.get("live"), context)

        def sub(typ, topic, fn, qos, raw=False):
            fn = self._tapped(topic, fn, raw)
            g = self.guard if self.guard is not None and self.guard.guards(topic) else None
            call = noop
            if callbacks:  # diagnostics are needed before sealing (they say who is sealed)
                call = guarded(g, topic, fn, self._refused, topic == DIAGNOSTICS_TOPIC)
            events = g.event_callbacks(topic) if g is not None else None
            s = node.create_subscription(typ, topic, call, qos, raw=raw, event_callbacks=events)
            if g is not None:
                g.watch(topic, s)
            self._topic_of[id(s)] = topic
            return s, fn

        def raw(typ, topic, fn):
            return sub(typ, topic, fn, DATA_QOS, raw=True)

        self.data_subs = [
            raw(JointState, JOINT_STATES_TOPIC, self._on_state),
            raw(JointState, REFERENCE_TOPIC, self._on_reference),
            raw(Float64MultiArray, DISTURBANCE_COMPONENTS_TOPIC, self._on_disturbance),
            raw(Float64MultiArray, INTERACTION_TOPIC, self._on_interaction),
        ]
        for j, joint in enumerate(JOINT_NAMES):
            self.data_subs.append(
                raw(JointState, command_topic(joint), lambda b, j=j: self._on_command(j, b))
            )
            self.data_subs.append(
                raw(Float64MultiArray, terms_topic(joint), lambda b, j=j: self._on_terms(j, b))
            )
        if self.grip:
            self.data_subs.append(raw(JointState, GRIP_TORQUES_TOPIC, self._on_grip_torques))
            self.data_subs.append(raw(Float64MultiArray, GRIP_TERMS_TOPIC, self._on_grip_terms))
        self.msg_subs = [
            sub(String, EVENTS_TOPIC, self._on_event, EVENTS_QOS),
            sub(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, DIAGNOSTICS_QOS),
        ]
        self.pub_start = node.create_publisher(Empty, START_TOPIC, START_QOS)
        # How far the rows got: a lockstep plant with collector_window_steps waits for it.
        self.pub_progress = node.create_publisher(UInt64, COLLECTOR_PROGRESS_TOPIC, LATEST_QOS)
        self._rows_announced = 0
        self.t0 = time.monotonic()
        self.t_start: float | None = None
        self.t_rows_done: float | None = None
        self._end_t0: float | None = None
        self._t_last_row = 0.0
        self._next_graph_check = 0.0
        self._next_guard_check = 0.0
        if self.live_view is not None:  # the topics the collector does not take itself
            fed = {resolve(t, self.node.get_namespace()) for t in self._topic_of.values()}
            self.live_view.topics = tuple(t for t in self.live.channels if t not in fed)

    def get_name(self) -> str:
        return COLLECTOR_NODE

    # -- the live view
    # ---------------------------------------------------------------------------------
    def _live(self, live_cfg, context):
        """The live view of ``dualarm-run --live`` (config ``live``: address, rate_hz,
        address_file), served from here: the collector takes every data topic anyway, so the
        graph's writers get no extra reader for them (docs/recording.md, "Watch a run live")."""
        if not live_cfg:
            return None, None
        from dualarm_recording.bag import graph_topics
        from dualarm_recording.live import NODE_NAME, LiveServer, announce, parse_address
        from dualarm_recording.live_node import LiveView

        ns = self.node.get_namespace()
        server = LiveServer(
            parse_address(live_cfg["address"]), graph_topics(ns), live_cfg["rate_hz"], ns
        )
        announce(server, Path(live_cfg["address_file"]), COLLECTOR_NODE, sim=True)
        # The view's own subscriptions (topics set at the end of __init__) and /clock, on a node
        # of their own that no executor spins: taken at the display rate in poll(), never an
        # executor callback per message in the composed process's control loop.
        view_node = Node(NODE_NAME, namespace=ns, context=context, use_global_arguments=False)
        return server, LiveView(view_node, server, sim=True, topics=())

    def _tapped(self, topic: str, fn, raw: bool):
        """``fn``, and the message to the live view too (as CDR)."""
        if self.live is None:
            return fn
        name, live, view = resolve(topic, self.node.get_namespace()), self.live, self.live_view
        if raw:

            def tapped(data):
                fn(data)
                live.offer(name, data, view.clock_ns)

        else:
            from rclpy.serialization import serialize_message

            def tapped(msg):
                fn(msg)
                live.offer(name, serialize_message(msg), view.clock_ns)

        return tapped

    # -- the loop
    # ----------------------------------------------------------------------------------
    def poll(self) -> None:
        """Take and handle every queued message; check the graph (before start) and the end."""
        if not self.callbacks:
            self._take_all()
        if self.live_view is not None:
            self.live_view.step(time.monotonic())
        self._rows()
        if self.next_row > self._rows_announced:
            self._rows_announced = self.next_row
            self.pub_progress.publish(UInt64(data=self.next_row))
        # Progress = how far sim time got: the rows assembled, or (realtime, where a row can wait
        # for the end-fill) the newest state. The orchestrator also takes it as the sign of life.
        k = min(max(self.next_row - 1, self.newest_state), self.n)
        if k > self._progress_sent and self.cfg.get("progress", True):
            self._progress_sent = k
            emit(progress_line(k * self.dt))
        now = time.monotonic()
        if self.guard is not None and self.exit_request is None and now >= self._next_guard_check:
            self._next_guard_check = now + 0.05
            self._check_guard()
        if self.t_start is None and self.exit_request is None and now >= self._next_graph_check:
            self._next_graph_check = now + 0.02
            self._check_graph()
        if self.plant_report is not None and not self.done and self.exit_request is None:
            self._end_check()

    def _take_all(self) -> None:
        g = self.guard
        for subs, raw in ((self.data_subs, True), (self.msg_subs, False)):
            for sub, fn in subs:
                topic = self._topic_of[id(sub)]
                check = g is not None and g.guards(topic)
                early = topic == DIAGNOSTICS_TOPIC  # needed before sealing: who is sealed
                with sub.handle:
                    while (got := sub.handle.take_message(sub.msg_type, raw)) is not None:
                        if check and not g.admit(topic, sub, unsealed_ok=early):
                            self._refused(topic)
                        else:
                            fn(got[0])

    def _refused(self, topic: str) -> None:
        self._reject(topic, MessageError("foreign", "not from a publisher of this run's graph"))

    def _check_guard(self) -> bool:
        """The guard's check, and every node's (their diagnostics); False once the run failed."""
        failure = self.guard.check() if self.guard is not None else None
        who = "collector"
        if failure is None:
            for n, d in self.diagnostics.items():
                if d.get("foreign"):
                    who, failure = n, d["foreign"]
                    break
        if failure is None:
            return True
        if self.exit_request is None:
            emit(failed_line(who, failure))
            self.node.get_logger().error(f"{who}: {failure}")
            self.exit_request = (EXIT_RUN_FAILED, failure)
        return False

    def run(self, stop=None, period_s: float = 0.005) -> int:
        """Poll until done or failed (or a signal); the exit code."""
        while self.exit_request is None and (stop is None or stop.signal is None) and rclpy.ok():
            self.poll()
            time.sleep(period_s)
        return self.exit_request[0] if self.exit_request is not None else EXIT_OK

    # -- graph connection and start
    # ----------------------------------------------------------------
    def missing_endpoints(self) -> list[str]:
        """What the graph still lacks: '<topic>: no publisher <node>' / 'no subscriber <node>'
        lines."""
        out = []
        node = self.node
        for topic, spec in self.cfg["expect"].items():
            pubs = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
            subs = {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}
            out += [f"{topic}: no publisher {n}" for n in spec.get("pub", ()) if n not in pubs]
            out += [f"{topic}: no subscriber {n}" for n in spec.get("sub", ()) if n not in subs]
        for sub, _ in self.data_subs + self.msg_subs:
            if sub.topic_name != DIAGNOSTICS_TOPIC and sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: collector subscription not matched yet")
        if self.pub_start.get_subscription_count() < 1:
            out.append(f"{START_TOPIC}: start trigger not matched to the plant yet")
        if self.guard is not None:
            # every node (and the collector) holds its publishers' endpoint GIDs before the start
            if not self.guard.sealed:
                why = f" ({self.guard.waiting})" if self.guard.waiting else ""
                out.append(f"collector: the publishers of its subscriptions are not sealed{why}")
            for n in self.cfg.get("diagnostics_from", ()):
                d = self.diagnostics.get(n, {})
                if not d.get("sealed"):
                    t = self.diag_t.get(n)
                    age = f"its last report {time.monotonic() - t:.1f} s ago" if t else "no report"
                    why = ", ".join(filter(None, (d.get("waiting"), age)))
                    out.append(f"{n}: the publishers of its subscriptions are not sealed ({why})")
        # the writers' side, as each node reports it on /diagnostics: every reader the run needs
        ours = {sub.topic_name for sub, _ in self.data_subs + self.msg_subs}
        for topic, spec in self.cfg["expect"].items():
            want = len(spec.get("sub", ())) + (topic in ours)
            for n in spec.get("pub", ()):
                got = self.diagnostics.get(n, {}).get("matched", {}).get(topic)
                if got is None or got < want:
                    out.append(
                        f"{topic}: {n} has matched {got if got is not None else '?'} of {want} "
                        f"subscribers"
                    )
        return out

    def _check_graph(self) -> None:
        missing = self.missing_endpoints()
        if not missing:
            self.t_start = time.monotonic()
            self.pub_start.publish(Empty())
            emit(started_line(self.t_start - self.t0))
            return
        if time.monotonic() - self.t0 > self.cfg.get("connect_timeout_s", 60.0):
            msg = (
                "graph not connected after %.0f s: " % (time.monotonic() - self.t0)
            ) + "; ".join(missing)
            emit(failed_line("collector", msg))
            self.node.get_logger().error(msg)
            self.exit_request = (EXIT_RUN_FAILED, msg)

    # -- messages
    # ----------------------------------------------------------------------------------
    def _reject(self, topic: str, exc: MessageError) -> None:
        topic = self.node.resolve_topic_name(topic)
        key = f"{topic}: {exc.reason}"
        self.rejected[key] = self.rejected.get(key, 0) + 1
        if self.rejected[key] == 1:
            self.node.get_logger().warning(f"rejected a message on {topic}: {exc}")

    def _step(self, ns: int) -> int:
        k = step_index(ns, self.dt)
        if k < 0 or abs(ns - stamp_ns(k, self.dt)) > 1000:
            raise MessageError("stamp", f"stamp {ns} ns is not on the control grid")
        self._in_run(k)
        return k

    def _joint_state(self, topic: str, raw, names, fields):
        try:
            ns, got, pos, vel, eff = parse_joint_state_raw(raw)
            arrays = {"position": pos, "velocity": vel, "effort": eff}
            sel = [arrays[f] for f in fields]
            check_joint_arrays(got, names, *sel)
            return self._step(ns), sel
        except MessageError as exc:
            self._reject(topic, exc)
            return None, None

    def _on_state(self, raw) -> None:
        k, a = self._joint_state(
            JOINT_STATES_TOPIC, raw, JOINT_NAMES, ("position", "velocity", "effort")
        )
        if k is not None and k >= self.next_row:
            self.js.setdefault(k, (a[0], a[1]))
            self.max_lag = max(self.max_lag, k - self.next_row)
            self.newest_state = max(self.newest_state, k)
        if k is not None and k >= 1 and k - 1 >= self.next_row:
            # s_k's effort: the torques the plant applied over [t_k-1, t_k), what row k-1 records
            self.applied.setdefault(k - 1, np.asarray(a[2], dtype=float))

    def _in_run(self, k: int) -> None:
        """A stamp past t_end is never part of the run (MessageError 'future')."""
        if k > self.n:
            raise MessageError("future", f"stamp of step {k} is past the last step {self.n}")

    def _on_reference(self, raw) -> None:
        k, a = self._joint_state(REFERENCE_TOPIC, raw, JOINT_NAMES, ("position", "velocity"))
        if k is not None and k >= self.next_row:
            self.ref.setdefault(k, (a[0], a[1]))

    def _on_command(self, j: int, raw) -> None:
        k, arrays = self._joint_state(
            command_topic(JOINT_NAMES[j]), raw, [JOINT_NAMES[j]], ("effort",)
        )
        if k is not None and k >= self.next_row:
            self.cmd[j].setdefault(k, arrays[0][0])

    def _labelled(self, topic, raw, fields, allow_inf=(), allow_nan=()):
        try:
            lab, data = parse_labelled_raw(raw)
            v = check_labelled(lab, data, fields, allow_inf, allow_nan)
            k = int(round(v[0] / self.dt))
            if k < 0 or abs(v[0] - step_time(k, self.dt)) > 1e-9:
                raise MessageError("stamp", f"stamp_s = {v[0]!r} is not on the control grid")
            self._in_run(k)
        except MessageError as exc:
            self._reject(topic, exc)
            return None, None
        return k, v

    def _on_terms(self, j: int, raw) -> None:
        k, v = self._labelled(terms_topic(JOINT_NAMES[j]), raw, TERMS_FIELDS)
        if k is not None and k >= self.next_row:
            self.terms[j].setdefault(k, v)

    def _on_disturbance(self, raw) -> None:
        k, v = self._labelled(DISTURBANCE_COMPONENTS_TOPIC, raw, DISTURBANCE_FIELDS)
        if k is not None and k >= self.next_row:
            self.dist.setdefault(k, v)

    def _on_interaction(self, raw) -> None:
        k, v = self._labelled(
            INTERACTION_TOPIC, raw, INTERACTION_FIELDS, allow_inf=("friction_margin_N",)
        )
        if k is not None and k >= self.next_row:
            self.inter.setdefault(k, v)

    def _on_grip_torques(self, raw) -> None:
        k, a = self._joint_state(GRIP_TORQUES_TOPIC, raw, JOINT_NAMES, ("effort",))
        if k is not None and k >= self.next_row:
            self.grip_tau.setdefault(k, np.asarray(a[0], dtype=float))

    def _on_grip_terms(self, raw) -> None:
        # the sensed squeeze and shear are NaN before the grasp (nothing touches the tips)
        k, v = self._labelled(
            GRIP_TERMS_TOPIC,
            raw,
            GRIP_TERMS_FIELDS,
            allow_nan=("squeeze_sensed_N", "shear_sensed_N"),
        )
        if k is not None and k >= self.next_row:
            self.grip_terms.setdefault(k, v)

    def _on_event(self, msg: String) -> None:
        try:
            ev = parse_event(msg)
        except MessageError as exc:
            return self._reject(EVENTS_TOPIC, exc)
        if ev["kind"] == "run_complete":
            self.plant_report = ev["detail"]
        elif ev["kind"] in NODE_REPORT_KINDS:
            self.node_events.append(ev)
        else:
            self.events.append(ev)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            d = parse_diagnostic(st)
            if not self.diagnostics.get(st.name, {}).get("final") or d.get(
                "final"
            ):  # the final one stays
                self.diagnostics[st.name] = d
            self.diag_t[st.name] = time.monotonic()

    # -- rows
    # --------------------------------------------------------------------------------------
    def _complete(self, k: int) -> bool:
        return (
            k in self.js
            and k in self.ref
            and k in self.dist
            and k in self.inter
            and all(k in c for c in self.cmd)
            and all(k in t for t in self.terms)
            and (k == self.n or k in self.applied)
            and (not self.grip or (k in self.grip_tau and k in self.grip_terms))
        )

    def missing_parts(self, k: int) -> list[str]:
        """The topics whose message for step ``k`` has not arrived."""
        parts = [
            (JOINT_STATES_TOPIC, self.js),
            (REFERENCE_TOPIC, self.ref),
            (DISTURBANCE_COMPONENTS_TOPIC, self.dist),
            (INTERACTION_TOPIC, self.inter),
        ]
        parts += [(command_topic(j), c) for j, c in zip(JOINT_NAMES, self.cmd)]
        parts += [(terms_topic(j), t) for j, t in zip(JOINT_NAMES, self.terms)]
        if self.grip:
            parts += [(GRIP_TORQUES_TOPIC, self.grip_tau), (GRIP_TERMS_TOPIC, self.grip_terms)]
        ns = self.cfg.get("namespace", "/")
        out = [resolve(topic, ns) for topic, got in parts if k not in got]
        if k < self.n and k not in self.applied:
            out.append(f"{resolve(JOINT_STATES_TOPIC, ns)} of step {k + 1} (the torques applied)")
        return out

    def _rows(self, fill: bool = False) -> None:
        """Assemble rows in order while complete; ``fill`` (realtime, at the end): also the rest,
        with NaN for what never arrived."""
        last = self.next_row
        nan4 = np.full(4, np.nan)
        while self.next_row <= self.n and (fill or self._complete(self.next_row)):
            k = self.next_row
            if not self._complete(k):
                self.filled_rows += 1
            q, dq = self.js.pop(k, (nan4, nan4))
            q_ref, dq_ref = self.ref.pop(k, (nan4, nan4))
            cmd = np.array([c.pop(k, np.nan) for c in self.cmd])
            grip_row = None
            sent = cmd
            if self.grip:
                g_tau = self.grip_tau.pop(k, np.full(4, np.nan))
                g_terms = self.grip_terms.pop(k, np.full(len(GRIP_TERMS_FIELDS), np.nan))
                grip_row = [*g_tau, *g_terms[1:5]]  # GRIP_COLUMNS
                sent = cmd + g_tau  # what the plant adds up (plant_node._try_step)
            # The row records what the plant applied (the effort of s_k+1), not what anyone sent.
            # In lockstep the plant applies exactly the commands answering s_k, so a difference
            # means a command from elsewhere got in: the run fails rather than record it.
            u = self.applied.pop(k, sent)
            if not self.realtime and k < self.n and not np.array_equal(u, sent):
                got, used = ", ".join(map(repr, sent.tolist())), ", ".join(map(repr, u.tolist()))
                msg = (
                    f"row {k}: the commands received ({got} N m) differ from the torques the "
                    f"plant applied ({used} N m): a publisher from outside the graph?"
                )
                emit(failed_line("collector", msg))
                self.node.get_logger().error(msg)
                self.exit_request = (EXIT_RUN_FAILED, msg)
                return
            if self.grip:  # u is the joint controllers' part, u_grip the grip controller's
                u = cmd
            nan_terms = np.full(len(TERMS_FIELDS), np.nan)
            terms = [t.pop(k, nan_terms) for t in self.terms]
            d = self.dist.pop(k, np.full(len(DISTURBANCE_FIELDS), np.nan))
            i = self.inter.pop(k, np.full(len(INTERACTION_FIELDS), np.nan))
            self.builder.add_row(
                k,
                q=q,
                dq=dq,
                q_ref=q_ref,
                dq_ref=dq_ref,
                u=u,
                u_pd=[t[1] for t in terms],
                u_pi=[t[2] for t in terms],
                u_ff=[t[3] for t in terms],
                noise=d[1:5],
                elastic=d[5:9],
                F1=i[1],
                F2=i[2],
                Fs1y=i[3],
                Fs2y=i[4],
                friction_margin=i[5],
                mismatch=(i[6], i[7]),
                grasped=bool(i[8] > 0.5),
                load_pos=(i[9], i[10]),
                Fs1z=i[11],
                Fs2z=i[12],
                load_z=i[13],
                grip=grip_row,
            )
            self.next_row = k + 1
        if self.next_row != last:
            self._t_last_row = time.monotonic()
        if self.next_row > self.n and self.t_rows_done is None:
            self.t_rows_done = time.monotonic()

    # -- end
    # ---------------------------------------------------------------------------------------
    def _end_check(self) -> None:
        # Give the responders a moment for their final diagnostics (their counters), then finish.
        if self._end_t0 is None:
            self._end_t0 = time.monotonic()
        want = set(self.cfg.get("diagnostics_from", ()))
        final = {n for n, d in self.diagnostics.items() if d.get("final")}
        waited = time.monotonic() - self._end_t0 >= self.cfg.get("final_wait_s", 2.0)
        if self.t_rows_done is None and not self.realtime:
            # Lockstep: the plant only finishes once every step was answered, so a row that stays
            # incomplete while no row advances lost a message on the way here; say which, never
            # wait on.
            since = time.monotonic() - max(self._end_t0, self._t_last_row)
            if since >= self.cfg.get("lost_wait_s", LOST_WAIT_S):
                msg = (
                    f"the plant finished but row {self.next_row} of {self.n} never completed: "
                    f"missing " + ", ".join(self.missing_parts(self.next_row))
                )
                emit(failed_line("collector", msg))
                self.node.get_logger().error(msg)
                self.exit_request = (EXIT_RUN_FAILED, msg)
            return
        if self.t_rows_done is None:  # realtime: rows some node never answered
            if not waited:
                return
            self._rows(fill=True)
        elif not want <= final and not waited:
            return
        if not self._check_guard():
            return
        self.write_result()
        self.done = True
        self.exit_request = (EXIT_OK, "")

    def result(self) -> dict:
        loop = (self.t_rows_done - self.t_start) if self.t_start is not None else None
        if self.realtime and self.plant_report:
            loop = self.plant_report.get("loop_wall_s", loop)
        diag_rejected = {n: d.get("rejected", {}) for n, d in self.diagnostics.items()}
        info = {
            "startup_wall_s": (self.t_start - self.t0) if self.t_start is not None else None,
            "loop_wall_s": loop,
            "plant_report": self.plant_report,
            "node_events": self.node_events,
            "diagnostics": self.diagnostics,
            "rejected_messages": {"collector": dict(self.rejected), **diag_rejected},
            "incomplete_rows": self.filled_rows,
            "collector_max_lag_steps": self.max_lag,
        }
        series = self.builder.finish()
        if self.sink is not None:
            self.sink.close(complete=True)
            return {
                "series": None,
                "series_csv": str(self.sink.path),
                "events": self.events,
                "info": info,
            }
        return {"series": series, "events": self.events, "info": info}

    def write_result(self) -> None:
        path = Path(self.cfg["result"])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as fh:
            pickle.dump(self.result(), fh)
        tmp.replace(path)
        emit(done_line(path))

    def destroy(self) -> None:
        if self.sink is not None:
            self.sink.close(complete=False)  # a run that did not finish leaves only <csv>.part
        if self.live is not None:
            self.live.close()
            self.live_view.close()
            self.live_view.node.destroy_node()
            print(f"{COLLECTOR_NODE}: live view: {self.live.summary()}", flush=True)
        self.node.destroy_node()


def main(argv=None) -> int:
    from dualarm_msgs_util.runtime import StopFlag
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2:
        print(
            "usage: python -m dualarm_bringup.collector CONFIG.json [--ros-args ...]",
            file=sys.stderr,
        )
        return 2
    cfg = json.loads(Path(argv[1]).read_text())
    stop = StopFlag()
    stop.install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    col = Collector(cfg)
    try:
        code = col.run(stop)
    except KeyboardInterrupt:
        code = EXIT_OK
    finally:
        col.destroy()
        rclpy.try_shutdown()
    exit_now(code)  # as the nodes do: no interpreter teardown (seconds on a loaded machine)


if __name__ == "__main__":
    sys.exit(main())
