"""``controller_manager_node``: the whole controller side in one managed node and one update loop.

    controller_manager_node --ros-args --params-file params/robot.yaml ... \
        --params-file params/scenarios/paper_1khz.yaml --params-file params/hardware.yaml \
        -p autostart:=true [--fifo-priority 50] [--mlockall]

Node ``fuzzy_controller_manager`` (a ros2_control robot runs its own ``controller_manager``). It
hosts the core of :mod:`.controller_manager`: the four PI+PD fuzzy controllers (each from its
``<joint>_controller`` section of the same params files), the reference of the ``trajectory``
section sampled at every t_k, and the stamp relay's rules. Per period the update loop does
exactly this, as a ros2_control ``controller_manager`` does (read, update, write):

1. one wait on a raw wait set holding the robot's state subscription, then a take of every state
   that is there (the newest is answered; older ones still count as steps, ``not_answered``);
2. the four controllers inline;
3. one publish of ``std_msgs/Float64MultiArray`` on ``effort_controller/commands`` (data in
   ``command_joints`` order, dim[0].label the same names; with ``state_stamps: grid`` the
   simulator's inputs, the four ``fuzzy/<joint>/command``, go out first);
4. after the command is out, while someone subscribes, the recorders' topics under their usual
   names and layouts: ``joint_states`` (on the grid), ``reference/joint_states``,
   ``fuzzy/<joint>/command`` and ``fuzzy/<joint>/terms``, and ``/clock`` every
   ``clock_period_s`` of step time (robot stamps only).

Nothing else runs in the loop: no executor, no callbacks. The lifecycle services, parameter
services and ``/diagnostics`` are served between periods every 50 ms (wall time) by an executor
that holds only the managed node; the hot-path endpoints live on a lean node of their own
(``<name>_io``: no parameter services, no rosout) that no executor ever spins.

Lifecycle (``rclpy.lifecycle``, the ros2_control and nav2 convention):

* ``configure`` reads and checks every parameter (a bad one fails the transition, its message
  naming the file, the key and the value, on the log and on ``/diagnostics``) and samples the
  reference;
* ``activate`` refuses a second publisher on the commands topic, measures the robot's rate
  (``rate_check_periods`` states; refused when it is not 1 / dt_s, naming both rates) and starts
  commanding: the first state after it is k = 0;
* ``deactivate`` (and shutdown, t_end, a fault) sends the safe command.

Faults while active (each: the safe command, the node deactivates, ``fault`` on
``/diagnostics``, the process exits with code 3 naming it): no robot state for
``state_timeout_periods`` periods; ``max_rejected_states`` rejected states in a row; a second
publisher on the commands topic. Overruns (an update that took longer than dt) are counted as
ros2_control counts them.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from typing import Sequence

import numpy as np

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import (
    JointStateCodec,
    LabelledCodec,
    MessageError,
    clock_msg,
    diagnostic_msg,
    parse_joint_state_raw,
)
from dualarm_msgs_util.guard import (
    NAME_WAIT_S,
    UNKNOWN_NAME,
    PublisherGuard,
    load_graph_publishers,
)
from dualarm_msgs_util.layouts import TERMS_FIELDS
from dualarm_msgs_util.names import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    EFFORT_COMMANDS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    command_topic,
    terms_topic,
)
from dualarm_msgs_util.params import (
    ParamError,
    overrides_from_args,
    params_files_from_args,
)
from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS, DIAGNOSTICS_QOS, LATEST_QOS
from dualarm_msgs_util.ros_params import EXIT_BAD_PARAMS, fail, ros_args_of
from dualarm_msgs_util.runtime import EXIT_OK, EXIT_RUN_FAILED, StopFlag, node_name_from_args
from dualarm_msgs_util.timing import stamp_ns, step_time

from .controller_manager import (
    CONTROLLER_MANAGER_NODE_SCHEMA,
    MANAGER_NODE,
    Command,
    ControllerManager,
    ManagerSetup,
    check_robot_rate_tries,
)
from .stamp_relay import Dropped

#: The housekeeping tasks, one per visit, in turn.
_HOUSEKEEPING_TASKS = (
    "_hk_wanted",
    "_hk_foreign",
    "_hk_guard",
    "_hk_diagnostics",
    "_hk_matched",
)
#: Wall time between two visits of the management executor (lifecycle, parameters, diagnostics).
HOUSEKEEPING_S = 0.05
#: Depth of the robot state reader: states that queued while the process was descheduled are
#: all counted as steps, only the newest is answered.
STATE_DEPTH = 100


class ControllerManagerNode(LifecycleNode):
    """The managed node (services, diagnostics); the hot path is :meth:`spin_period`."""

    def __init__(self, ros_args: Sequence[str] = (), *, context=None, callback_mode: bool = False):
        ros_args = list(ros_args)
        if ros_args and ros_args[0] != "--ros-args":
            ros_args = ["--ros-args"] + ros_args
        name = node_name_from_args(ros_args, MANAGER_NODE)
        super().__init__(
            name, context=context, cli_args=ros_args or None, use_global_arguments=False
        )
        self.ros_args = ros_args
        self.files = params_files_from_args(ros_args)
        known = {s.name for s in CONTROLLER_MANAGER_NODE_SCHEMA}
        self.own_overrides = {k: v for k, v in overrides_from_args(ros_args).items() if k in known}
        # Started by dualarm-run's simulation graph: states only from the plant (guard.py).
        pubs = load_graph_publishers()
        self.guard: PublisherGuard | None = (
            PublisherGuard(self, pubs) if pubs is not None else None
        )
        #: composed (one executor for the whole graph): the state subscription's callback runs
        #: the update instead of the loop's wait set
        self.callback_mode = callback_mode
        self._matched_sent: dict | None = None
        self._foreign_since: float | None = None
        self._t_created = time.monotonic()
        self._task_i = 0
        self._foreign_seen: list[str] = []
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self.mgr: ControllerManager | None = None
        self.active = False
        self.error = ""  # why the last transition failed (also on /diagnostics)
        self.fault = ""  # why commanding stopped while active
        self.exit_request: tuple[int, str] | None = None
        self.final_sent = False
        self.safe_sent: dict[str, int] = {}  # why -> how many
        self.counts = {
            "states_taken": 0,
            "not_answered": 0,
            "overruns": 0,
            "late_periods": 0,
            "vectors_sent": 0,
            "record_skipped": 0,
            "foreign_publishers": 0,
        }
        self.t_last_state: float | None = None
        self.update_s_max = 0.0
        self.update_s_sum = 0.0
        self._win = [0, 0]  # states, answered within the period (per diagnostics window)
        self._t_diag = 0.0
        self._t_house = 0.0
        self.rate_message = ""
        self._sub = None
        self._codec: JointStateCodec | None = None

    # -- lifecycle ------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            setup = ManagerSetup.from_files(
                self.files, node=self.get_name(), overrides={self.get_name(): self.own_overrides}
            )
            self.mgr = ControllerManager(setup)
        except (ParamError, ValueError, RuntimeError) as exc:
            self.error = " ".join(str(exc).split())
            self.get_logger().error(f"configure failed: {self.error}")
            self.publish_diagnostics(message=f"configure failed: {self.error}")
            return TransitionCallbackReturn.FAILURE
        self._make_endpoints()
        self.error = ""
        c = self.mgr.config
        self.get_logger().info(
            f"configured: {', '.join(p.controller_type for p in setup.controllers)} on "
            f"{', '.join(JOINT_NAMES)}, dt {self.mgr.dt:g} s, {self.mgr.n} steps, states "
            f"{self._sub.topic_name} ({c.state_stamps} stamps), commands "
            f"{self.pub_cmd.topic_name} [{', '.join(c.command_joints)}]"
        )
        self.publish_diagnostics(message="configured")
        return TransitionCallbackReturn.SUCCESS

    def _make_endpoints(self) -> None:
        io, mgr = self, self.mgr
        c = mgr.config
        if self._sub is not None:
            return
        from rclpy.qos import QoSProfile

        depth = 1 if c.state_stamps == "grid" else STATE_DEPTH
        qos = QoSProfile(
            history=LATEST_QOS.history,
            depth=depth,
            reliability=LATEST_QOS.reliability,
            durability=LATEST_QOS.durability,
        )
        if self.callback_mode:
            self._sub = io.create_subscription(
                JointState, c.state_topic, self._on_state, qos, raw=True
            )
            self.create_timer(
                HOUSEKEEPING_S / len(_HOUSEKEEPING_TASKS),
                self._on_timer,
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            )
        else:  # taken by the update loop only: an executor never looks at it
            self._sub = io.create_subscription(
                JointState,
                c.state_topic,
                lambda _m: None,
                qos,
                raw=True,
                callback_group=_LoopOnly(),
            )
        if self.guard is not None and self.guard.guards(c.state_topic):
            self.guard.watch(c.state_topic, self._sub)
        self._vec = LabelledCodec(c.command_joints)
        self.pub_cmd = io.create_publisher(Float64MultiArray, EFFORT_COMMANDS_TOPIC, DATA_QOS)
        # on the grid the robot (the plant) publishes joint_states itself
        self.pub_js = (
            io.create_publisher(JointState, JOINT_STATES_TOPIC, DATA_QOS)
            if c.state_stamps == "robot"
            else None
        )
        self.pub_ref = io.create_publisher(JointState, REFERENCE_TOPIC, DATA_QOS)
        self.pub_joint = [
            io.create_publisher(JointState, command_topic(j), DATA_QOS) for j in JOINT_NAMES
        ]
        self.pub_terms = [
            io.create_publisher(Float64MultiArray, terms_topic(j), DATA_QOS) for j in JOINT_NAMES
        ]
        self.pub_clock = (
            io.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
            if c.state_stamps == "robot"
            else None
        )
        self._js = JointStateCodec(JOINT_NAMES)
        self._jc = [JointStateCodec([j]) for j in JOINT_NAMES]
        self._terms = LabelledCodec(TERMS_FIELDS)
        dt = mgr.dt
        self._ref_bytes = [
            self._js.encode(stamp_ns(k, dt), *mgr.reference(k)) for k in range(mgr.n + 1)
        ]
        self.clock_every = max(1, int(round(c.clock_period_s / dt)))
        self.record_every = max(1, int(round(c.record_period_s / dt)))
        self.cmd_topic = self.pub_cmd.topic_name
        self._lat = np.zeros(mgr.n + 1)  # per update: state taken -> command written (s)
        self._n_lat = 0
        # per vector written: the robot stamp of the state it answers (ns), for a harness that
        # measures the applied command's age (the final diagnostics carry it)
        self._answers = np.zeros(mgr.n + 1, dtype=np.int64)
        # who reads the recorders' topics: asked between periods, not per publish
        self._wanted = dict.fromkeys(self._record_pubs(), False)
        # the state, and the node's services: a lifecycle or parameter request wakes the loop,
        # which then lets the executor serve it (no executor call in a period without one)
        self._services = list(self.services)
        self._ws = _rclpy.WaitSet(1, 0, 0, 0, len(self._services), 0, self.context.handle)
        self.service_ready = False

    def _record_pubs(self) -> list:
        pubs = [self.pub_ref, *self.pub_joint, *self.pub_terms]
        return pubs if self.pub_js is None else [self.pub_js, *pubs]

    def refresh_wanted(self) -> None:
        for pub in self._wanted:
            self._wanted[pub] = pub.get_subscription_count() > 0

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        c = self.mgr.config
        self._drain()
        if c.state_stamps == "robot" and c.rate_check_periods > 0:
            taken: list = []

            def measure():
                stamps = self._measure_rate(c.rate_check_periods)
                taken[:] = stamps or []
                return stamps

            rate = check_robot_rate_tries(measure, self.mgr.dt, c.rate_tolerance)
            if rate.no_state:
                return self._refuse(
                    f"no robot state on {self._sub.topic_name} within {ACTIVATE_WAIT_S:g} s: is "
                    "the robot's joint_state_broadcaster running, remapped there, on this "
                    "ROS_DOMAIN_ID?"
                )
            if rate.why is not None:
                return self._refuse(f"{rate.why}; refusing to activate")
            self.rate_message = f"robot rate checked over {len(taken) - 1} periods" + (
                f" (measurement {rate.measurements})" if rate.measurements > 1 else ""
            )
        # after the rate check, and not before discovery had DISCOVERY_SETTLE_S since the start:
        # another controller side already running must be seen now, not a period into the run
        settle = DISCOVERY_SETTLE_S - (time.monotonic() - self._t_created)
        if settle > 0:
            time.sleep(settle)
        foreign = self._named_foreign(NAME_WAIT_S)
        if foreign:
            return self._refuse(
                f"another publisher on {self.cmd_topic}: {', '.join(foreign)} (a second "
                "controller side on this robot?); refusing to activate"
            )
        if not self._wait_for_subscribers(c.min_subscribers, 10.0):
            pub = self.pub_js if self.pub_js is not None else self.pub_ref
            return self._refuse(
                f"{pub.topic_name}: {pub.get_subscription_count()} of min_subscribers "
                f"{c.min_subscribers} matched within 10 s; refusing to activate"
            )
        self.error = ""
        gc.collect()
        gc.freeze()  # no collector pauses of the start-up garbage in the loop
        self.publish_diagnostics(message="activating")
        # k = 0 is the first state that arrives from now on: what queued before is not the task's
        self.mgr.reset()
        self._n_lat = 0
        self.refresh_wanted()
        self._drain()
        self.active = True
        self.t_last_state = None
        self.get_logger().info(
            f"active: commanding {self.cmd_topic}; the next robot state is k = 0"
            + (f" ({self.rate_message})" if self.rate_message else "")
        )
        return TransitionCallbackReturn.SUCCESS

    def _wait_for_subscribers(self, n: int, timeout_s: float) -> bool:
        t0 = time.monotonic()
        pub = self.pub_js if self.pub_js is not None else self.pub_ref
        while pub.get_subscription_count() < n:
            if time.monotonic() - t0 > timeout_s:
                return False
            time.sleep(0.02)
        return True

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_commanding("t_end" if self.final_sent else "deactivated")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_commanding("shutdown")
        return TransitionCallbackReturn.SUCCESS

    def _refuse(self, why: str) -> TransitionCallbackReturn:
        self.error = why
        self.get_logger().error(why)
        self.publish_diagnostics(message=why)
        return TransitionCallbackReturn.FAILURE

    def _stop_commanding(self, why: str) -> None:
        was = self.active
        self.active = False
        if was or why == "shutdown":
            self.send_safe(why)

    def send_safe(self, why: str) -> None:
        mgr = self.mgr
        if mgr is None or mgr.safe is None or self._sub is None:
            return
        self.pub_cmd.publish(self._vec.encode(mgr.safe))
        self.safe_sent[why] = self.safe_sent.get(why, 0) + 1
        self.get_logger().info(f"safe command sent ({why}): 0 N m on every joint")

    # -- the update loop ------------------------------------------------------------------------
    def _drain(self) -> list:
        """Every state waiting in the reader, raw, oldest first."""
        out = []
        h = self._sub.handle
        with h:
            while True:
                r = h.take_message(JointState, True)
                if r is None:
                    return out
                out.append(r[0])

    def _wait(self, timeout_s: float, services: bool = False) -> bool:
        """Wait for a state (and, with ``services``, a service request: ``service_ready``)."""
        ws = self._ws
        ws.clear_entities()
        with self._sub.handle:
            ws.add_subscription(self._sub.handle)
        if services:
            for srv in self._services:
                with srv.handle:
                    ws.add_service(srv.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))
        if services and ws.get_ready_entities("service"):
            self.service_ready = True
        return bool(ws.get_ready_entities("subscription"))

    def _measure_rate(self, periods: int) -> list[int] | None:
        """Robot stamps (ns) of ``periods`` + 1 states that arrived live: the first batch (states
        a reliable writer still held when the reader matched) is dropped."""
        t0 = time.monotonic()
        first = False
        while time.monotonic() - t0 < ACTIVATE_WAIT_S:
            if self._wait(0.05) and self._drain():
                first = True
                break
        if not first:
            return None
        time.sleep(0.05)
        self._drain()
        stamps: list[int] = []
        t1 = time.monotonic()
        while len(stamps) <= periods and time.monotonic() - t1 < 1.0 + 3.0 * periods * self.mgr.dt:
            self._wait(0.05)
            for b in self._drain():
                try:
                    stamps.append(parse_joint_state_raw(b)[0])
                except MessageError:
                    continue
        return stamps if len(stamps) > 1 else None

    def _decode(self, buf):
        """(stamp ns, names, position, velocity, effort) of a serialized JointState: through a
        codec of the names the robot sends (fixed offsets, no message object), built at the
        first state and again whenever the names change."""
        codec = self._codec
        if codec is not None:
            try:
                ns, pos, vel, eff = codec.decode(buf, finite=False)
                return ns, codec.names, pos, vel, eff
            except MessageError as exc:
                if exc.reason == "length":
                    raise
        ns, names, pos, vel, eff = parse_joint_state_raw(buf)
        self._codec = JointStateCodec(names)
        return ns, self._codec.names, pos, vel, eff

    def spin_period(self, timeout_s: float) -> None:
        """One period of the loop: wait for the robot's state, answer the newest, write."""
        if not self._wait(timeout_s, services=True):
            return
        t0 = time.perf_counter()
        bufs = self._drain()
        if bufs:
            self.process(bufs, t0)

    def _on_state(self, buf) -> None:
        """Composed: the executor hands over a state; the rest that queued is taken with it."""
        if self.active:
            self.process([buf, *self._drain()], time.perf_counter())

    def _on_timer(self) -> None:
        self.check_gap()
        self.housekeeping(None)

    def process(self, bufs: list, t0: float) -> None:
        """Answer the newest of ``bufs`` (raw states, oldest first), write, record."""
        self.t_last_state = time.monotonic()
        self.counts["states_taken"] += len(bufs)
        mgr = self.mgr
        newest = None
        guard = self.guard
        for b in bufs:
            if guard is not None and not guard.admit(self._sub.topic_name, self._sub):
                mgr._reject("foreign", "not from a publisher of this run's graph")
                continue
            try:
                ns, names, pos, vel, eff = self._decode(b)
            except MessageError as exc:
                r = mgr._reject(exc.reason, str(exc))
            else:
                r = mgr.accept(ns, names, pos, vel, eff)
            if isinstance(r, Dropped):
                if r.reason not in ("after_end", "stale", "repeat"):
                    self._log_reject(r)
                continue
            if newest is not None:
                self.counts["not_answered"] += 1  # overtaken: a step, not answered
            newest = r
        if newest is None:
            if mgr.stats.rejected_in_a_row >= mgr.config.max_rejected_states:
                self.fail_run(
                    f"{mgr.stats.rejected_in_a_row} rejected robot states in a row on "
                    f"{self._sub.topic_name} ({mgr.stats.rejected}): stopped commanding"
                )
            return
        cmd = newest if isinstance(newest, Command) else mgr.answer(newest)
        # A repeat goes out again on the grid (stamped commands: a second copy is a duplicate),
        # never to the robot's effort controller, whose vectors carry no stamp: there a second
        # copy could be taken as the next step's.
        if not cmd.repeat or mgr.grid:
            self.write(cmd)
        dt_update = time.perf_counter() - t0
        if self._n_lat < len(self._lat):
            self._lat[self._n_lat] = dt_update
            self._n_lat += 1
        self.update_s_sum += dt_update
        self.update_s_max = max(self.update_s_max, dt_update)
        if dt_update > mgr.dt:
            self.counts["overruns"] += 1
        self._win[0] += len(bufs)
        self._win[1] += 1
        if not cmd.repeat:
            self.record(cmd)
        if mgr.done and not self.final_sent:
            self.finish()

    def write(self, cmd: Command) -> None:
        if self.mgr.grid:
            # the simulator's inputs: one command per joint, stamped with the state it answers
            for j, pub in enumerate(self.pub_joint):
                pub.publish(self._jc[j].encode(cmd.stamp_ns, effort=(cmd.u[j],)))
            if self.pub_cmd.get_subscription_count() > 0:
                self.pub_cmd.publish(self._vec.encode(cmd.data))
        else:
            self.pub_cmd.publish(self._vec.encode(cmd.data))
        n = self.counts["vectors_sent"]
        if n < len(self._answers):
            self._answers[n] = cmd.in_stamp_ns
        self.counts["vectors_sent"] = n + 1

    def record(self, cmd: Command) -> None:
        """The recorders' topics, after the command is out."""
        k = cmd.k
        if k % self.record_every and k != self.mgr.n:
            self.counts["record_skipped"] += 1
            return
        if self.pub_clock is not None and (k % self.clock_every == 0 or k == self.mgr.n):
            self.pub_clock.publish(clock_msg(cmd.stamp_ns))
        w = self._wanted
        if self.pub_js is not None and w[self.pub_js]:
            self.pub_js.publish(
                self._js.encode(
                    cmd.stamp_ns, cmd.q, cmd.dq, cmd.effort if len(cmd.effort) else None
                )
            )
        if w[self.pub_ref]:
            self.pub_ref.publish(self._ref_bytes[k])
        grid = self.mgr.grid
        t = step_time(k, self.mgr.dt)
        for j in range(len(JOINT_NAMES)):
            pub = self.pub_joint[j]
            if not grid and w[pub]:
                pub.publish(self._jc[j].encode(cmd.stamp_ns, effort=(cmd.u[j],)))
            pub = self.pub_terms[j]
            if w[pub]:
                pub.publish(self._terms.encode((t, *cmd.terms[j])))

    def finish(self) -> None:
        """t_end answered: the safe command one period later, the final diagnostics."""
        self.final_sent = True
        if self.mgr.grid:
            # the simulator: stay up to answer a resend of state N; nothing to make safe
            self.get_logger().info(f"t_end reached: {self.summary()}")
            self.publish_diagnostics(message="t_end reached", final=True)
            return
        time.sleep(self.mgr.dt)
        self.trigger_deactivate()  # the safe command (on_deactivate)
        self.get_logger().info(f"t_end reached: {self.summary()}")
        self.publish_diagnostics(message="t_end reached", final=True)

    def fail_run(self, why: str) -> None:
        """A fault while active: safe command, inactive, final diagnostics, exit code 3."""
        if self.fault:
            return
        self.fault = why
        self.active = False
        self.send_safe("fault")
        self.get_logger().error(why)
        try:
            self.trigger_deactivate()
        except Exception:  # noqa: BLE001 - already inactive
            pass
        self.publish_diagnostics(message=why, final=True)
        self.exit_request = (EXIT_RUN_FAILED, why)

    def _log_reject(self, r: Dropped) -> None:
        n = self.mgr.stats.rejected.get(r.reason, 0)
        if n == 1 or n % 1000 == 0:
            self.get_logger().warning(
                f"rejected a state on {self._sub.topic_name} ({r.reason}, {n} so far): {r.detail}"
            )

    # -- between periods ------------------------------------------------------------------------
    def check_gap(self) -> None:
        if not self.active or self.t_last_state is None or self.mgr.done:
            return
        gap = time.monotonic() - self.t_last_state
        lim = self.mgr.config.state_timeout_periods * self.mgr.dt
        if gap > lim:
            last = self.mgr.last.k if self.mgr.last is not None else None
            self.fail_run(
                f"no robot state on {self._sub.topic_name} for {gap * 1e3:.1f} ms "
                f"(state_timeout_periods {self.mgr.config.state_timeout_periods} = "
                f"{lim * 1e3:g} ms) after step {last}: the robot stopped publishing or stalled; "
                "not resuming with a reference that has moved on"
            )

    def matched_counts(self) -> dict[str, int]:
        """{topic: subscriptions matched} of the publishers (the collector waits on these)."""
        return {
            p.topic_name: p.get_subscription_count()
            for p in self.publishers
            if p.topic_name not in ("/rosout", "/parameter_events")
        }

    def _named_foreign(self, wait_s: float) -> list[str]:
        """Foreign publishers of the commands topic, waiting up to ``wait_s`` for rmw to name
        a writer it has just discovered (it reports the node as unknown until then)."""
        t0 = time.monotonic()
        while True:
            foreign = self.foreign_publishers()
            if not any(UNKNOWN_NAME in f for f in foreign) or time.monotonic() - t0 > wait_s:
                return foreign
            time.sleep(0.05)

    def _watch_foreign(self, now: float) -> None:
        """Another publisher on the commands topic during the run: the safe command at once, then
        (once rmw names it, at most NAME_WAIT_S later) the fault naming it."""
        foreign = self.foreign_publishers()
        if not foreign and self._foreign_since is None:
            return
        self.counts["foreign_publishers"] = max(self.counts["foreign_publishers"], len(foreign))
        if self._foreign_since is None:
            self._foreign_since = now
            self._foreign_seen = foreign
            self._stop_commanding("foreign publisher")
        if foreign:
            self._foreign_seen = foreign
        named = not any(UNKNOWN_NAME in f for f in self._foreign_seen)
        if named or now - self._foreign_since > NAME_WAIT_S:
            self.fail_run(
                f"another publisher on {self.cmd_topic} during the run: "
                f"{', '.join(self._foreign_seen)}; stopped with the safe command"
            )

    def foreign_publishers(self) -> list[str]:
        if self._sub is None:
            return []
        out = []
        own = (self.get_name(), self.get_namespace())
        for info in self.get_publishers_info_by_topic(self.cmd_topic):
            if (info.node_name, info.node_namespace) != own:
                ns = info.node_namespace.rstrip("/")
                out.append(f"{ns}/{info.node_name}")
        return out

    def housekeeping(self, executor) -> None:
        """Between periods, one small task at a time (each well under a period): a service
        request the loop's wait set saw (the executor serves it), then in turn every
        HOUSEKEEPING_S / 5: who reads the recorders' topics, the publisher guard, the matched
        counts, another commands publisher, the diagnostics when due."""
        if executor is not None and self.service_ready:
            self.service_ready = False
            executor.spin_once(timeout_sec=0)
            return
        now = time.monotonic()
        if now - self._t_house < HOUSEKEEPING_S / len(_HOUSEKEEPING_TASKS):
            return
        self._t_house = now
        task = _HOUSEKEEPING_TASKS[self._task_i % len(_HOUSEKEEPING_TASKS)]
        self._task_i += 1
        getattr(self, task)(now)

    def _hk_wanted(self, now: float) -> None:
        if self._sub is not None:
            self.refresh_wanted()

    def _hk_guard(self, now: float) -> None:
        if self.guard is None:
            return
        was = self.guard.sealed
        failure = self.guard.check()
        if failure is None and self.guard.sealed and not was:
            self.publish_diagnostics(message="sealed")  # the collector starts on it (as a node)
        if failure is not None and not self.fault:
            if self.active:
                self.fail_run(failure)
            else:
                self.fault = failure
                self.publish_diagnostics(message=failure, final=True)
                self.exit_request = (EXIT_RUN_FAILED, failure)

    def _hk_matched(self, now: float) -> None:
        # the collector of a simulated run starts once the writers matched its readers; on a
        # robot nobody waits for it once the manager is active
        if self._sub is None or (self.active and not self.mgr.grid):
            return
        if self._matched_sent != self.matched_counts():
            self.publish_diagnostics(message="matched")

    def _hk_foreign(self, now: float) -> None:
        if self.active or self._foreign_since is not None:
            self._watch_foreign(now)

    def _hk_diagnostics(self, now: float) -> None:
        if self.mgr is not None and now - self._t_diag >= self.mgr.config.diagnostics_period_s:
            self._t_diag = now
            self._check_fresh()
            self.publish_diagnostics()

    def _check_fresh(self) -> None:
        states, answered = self._win
        self._win = [0, 0]
        frac = self.mgr.config.fresh_warn_fraction
        if self.active and states >= 10 and answered < frac * states:
            self.get_logger().warning(
                f"commands are not fresh: {answered} answered of {states} robot states in the "
                f"last {self.mgr.config.diagnostics_period_s:g} s",
                throttle_duration_sec=5.0,
            )

    def summary(self) -> str:
        c = self.counts
        n = max(self.mgr.stats.updates, 1)
        return (
            f"{self.mgr.stats.updates} updates, {c['states_taken']} states taken "
            f"({c['not_answered']} overtaken), {c['vectors_sent']} vectors, {c['overruns']} "
            f"overruns, update mean {self.update_s_sum / n * 1e6:.1f} us max "
            f"{self.update_s_max * 1e6:.1f} us, rejected {self.mgr.stats.rejected}"
        )

    def diagnostics(self) -> dict:
        d = {
            "state": self._state_machine.current_state[1] if self._state_machine else "",
            "active": self.active,
            "ready": self.active,
            "error": self.error,
            "fault": self.fault,
            "safe_sent": dict(self.safe_sent),
            **self.counts,
            "update_mean_s": (
                self.update_s_sum / self.mgr.stats.updates
                if self.mgr is not None and self.mgr.stats.updates
                else None
            ),
            "update_max_s": self.update_s_max,
        }
        if self.mgr is not None and self._sub is not None and self._n_lat:
            lat = self._lat[: self._n_lat]
            edges = np.linspace(0.0, 4.0 * self.mgr.dt, 41)
            counts, _ = np.histogram(np.minimum(lat, edges[-1]), bins=edges)
            d.update(
                {
                    "latency_p50_s": float(np.percentile(lat, 50)),
                    "latency_p99_s": float(np.percentile(lat, 99)),
                    "latency_max_s": float(lat.max()),
                    "latency_histogram": {
                        "edges_s": edges.tolist(),
                        "counts": counts.tolist(),
                    },
                }
            )
        if self.mgr is not None:
            d.update(self.mgr.diagnostics())
            d["answered"] = self.mgr.stats.updates
            d["fresh_fraction"] = (
                self.mgr.stats.updates / self.counts["states_taken"]
                if self.counts["states_taken"]
                else None
            )
        return d

    def publish_diagnostics(self, ns: int = 0, message: str = "", final: bool = False) -> None:
        values = self.diagnostics()
        values["final"] = bool(final)
        values["matched"] = self._matched_sent = self.matched_counts()
        if self.guard is not None:
            values.update(self.guard.status())
        n = self.counts["vectors_sent"]
        if final and self._sub is not None and n <= ANSWERS_IN_FINAL:
            values["answered_in_stamps_ns"] = self._answers[:n].tolist()
        if not ns and self.mgr is not None and self.mgr.last is not None:
            ns = self.mgr.last.stamp_ns
        level = 2 if (self.fault or self.error) else 0
        self._diag_pub.publish(
            diagnostic_msg(self.get_name(), values, ns=ns, level=level, message=message)
        )

    def destroy(self) -> None:
        self.destroy_node()

    def before_shutdown(self) -> None:
        """Composed: the safe command before the publishers drain (runtime.shutdown_nodes)."""
        self._stop_commanding("shutdown")


class _LoopOnly(CallbackGroup):
    """A callback group no executor runs: the update loop takes the state subscription itself,
    while the executor serves the lifecycle and parameter services of the same node."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


#: Activation looks for another publisher on the commands topic no earlier than this long after
#: the node started (s): rmw discovers the endpoints of other processes within about a second.
DISCOVERY_SETTLE_S = 2.0

#: The final diagnostics list the robot stamp each vector answered, up to this many vectors.
ANSWERS_IN_FINAL = 20000

#: Longest wait for the robot's first states at activation (s).
ACTIVATE_WAIT_S = 5.0


def autostart(node: ControllerManagerNode) -> tuple[int, str] | None:
    """Configure and activate ``node`` (its ``autostart``); (exit code, why) when a transition
    failed."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return EXIT_BAD_PARAMS, f"configure failed: {node.error}"
    if node.trigger_activate() != TransitionCallbackReturn.SUCCESS:
        return EXIT_RUN_FAILED, f"activate failed: {node.error}"
    return None


def composed_manager(ros_args: Sequence[str] = ()) -> ControllerManagerNode:
    """The manager on the composed graph's executor (``dualarm_bringup.composed``): its state
    subscription's callback runs the update, and it is configured and activated at once (a
    failure raises RuntimeError with the reason)."""
    node = ControllerManagerNode(ros_args, callback_mode=True)
    failed = autostart(node)
    if failed is not None:
        node.destroy()
        raise RuntimeError(failed[1])
    return node


def realtime_setup(fifo_priority: int, lock_memory: bool) -> list[str]:
    """SCHED_FIFO for the process (before rclpy starts its threads, which inherit it) and
    mlockall; what was done or why not, as log lines."""
    out = []
    if fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            out.append(f"SCHED_FIFO priority {fifo_priority}")
        except (OSError, AttributeError) as exc:
            out.append(f"warning: SCHED_FIFO {fifo_priority} not permitted ({exc})")
    if lock_memory:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            out.append(f"warning: mlockall failed (errno {ctypes.get_errno()})")
        else:
            out.append("memory locked (mlockall)")
    return out


def run(node: ControllerManagerNode, executor, stop: StopFlag) -> int:
    """The loop: active, one period at a time; otherwise the executor serves the transitions."""
    c = None
    while rclpy.ok() and stop.signal is None and node.exit_request is None:
        if node.active:
            if c is None:
                c = node.mgr.config
            node.spin_period(min(HOUSEKEEPING_S, c.state_timeout_periods * node.mgr.dt))
            node.check_gap()
            node.housekeeping(executor)
        else:
            executor.spin_once(timeout_sec=HOUSEKEEPING_S / len(_HOUSEKEEPING_TASKS))
            node.service_ready = False
            node.housekeeping(executor)
    return node.exit_request[0] if node.exit_request else EXIT_OK


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(
        prog="controller_manager_node", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--fifo-priority", type=int, default=0, help="SCHED_FIFO priority (1-99)")
    ap.add_argument("--mlockall", action="store_true", help="lock the process's memory")
    ros_args = ros_args_of(argv[1:])
    own = [a for a in argv[1 : len(argv) - len(ros_args)] if a != "--ros-args"]
    args = ap.parse_args(own)
    name = node_name_from_args(ros_args, MANAGER_NODE)
    try:  # the manager's own section, before rclpy starts (the rest is checked in configure)
        from dualarm_msgs_util.runtime import precheck

        values = precheck(ros_args, name, CONTROLLER_MANAGER_NODE_SCHEMA)
    except ParamError as exc:
        return fail(name, exc)
    for line in realtime_setup(args.fifo_priority, args.mlockall):
        print(f"{name}: {line}", file=sys.stderr, flush=True)
    stop = StopFlag()
    stop.install()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    from rclpy.executors import SingleThreadedExecutor

    node = ControllerManagerNode(ros_args)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = EXIT_OK
    try:
        failed = autostart(node) if values["autostart"] else None
        if failed is not None:
            code = failed[0]
            print(f"{name}: error: {failed[1]}", file=sys.stderr, flush=True)
            return code
        code = run(node, executor, stop)
    except KeyboardInterrupt:
        code = EXIT_OK
    finally:
        node._stop_commanding("shutdown")
        if node.exit_request and node.exit_request[0] != EXIT_OK:
            print(f"{name}: error: {node.exit_request[1]}", file=sys.stderr, flush=True)
        if node.mgr is not None:
            node.get_logger().info(f"stopped: {node.summary()}")
        try:
            node.pub_cmd.wait_for_all_acked(rclpy.duration.Duration(seconds=0.5))
        except Exception:  # noqa: BLE001 - best effort at shutdown
            pass
        executor.remove_node(node)
        node.destroy()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
