"""``plant_node``: both arms and the load (``dualarm_sim.plant``) as a ROS 2 node.

    plant_node --ros-args --params-file params/robot.yaml --params-file params/plant.yaml \
               --params-file params/scenarios/paper.yaml [-p timing_mode:=realtime]

Publishes ``/clock`` and ``/joint_states`` (s_k, stamp t_k), ``/plant/interaction`` (row k's
contact forces), the tip force/torque sensors ``arm1/tip_wrench`` and ``arm2/tip_wrench`` (with
s_k, stamp t_k: the load's force on each tip over the period that ended at t_k,
``dualarm_sim.sensing``), ``/plant/events`` and ``visualization/markers`` (the scene of
``dualarm_model.scene`` every ``marker_period_s`` of sim time); subscribes to the four
``/fuzzy/<joint>/command`` and ``/disturbance/torques`` and, with ``grip_torques_enabled``,
``grip/torques`` (the grip-force controller's torques, added to the commands). All numerics are
the core :class:`~dualarm_sim.plant.Plant`'s.

Timing (parameter ``timing_mode``, docs/interfaces.md):

* ``lockstep``: the plant owns sim time. For k = 0..N it publishes s_k, waits for the four commands
  and the disturbance (and the grip torques) *stamped t_k*, computes the interaction, and (k < N)
  integrates one period with u_k + g_k.
  Exactly "One control step" of docs/architecture.md, so the result equals the in-process engine
  bit for bit. Missing answers: the state is published again after ``resend_after_s`` (answers are
  idempotent by stamp), and after ``lockstep_timeout_s`` the run ends with an error naming them.
* ``realtime``: a wall-clock timer at dt integrates the last period with the latest command of each
  joint (zero-order hold), then publishes the new state. A command (or disturbance) answering a
  state
  more than ``watchdog_periods`` old is replaced by zero torque, with an event. The achieved period
  (mean/max), missed deadlines and late commands are reported in the ``run_complete`` event.

``/joint_states`` effort is the control torque applied over the period that ended at t_k (zero at
k = 0), what a ``joint_state_broadcaster`` reports as measured effort.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray, String, UInt64
from visualization_msgs.msg import MarkerArray

from dualarm_msgs_util.conversions import (
    JointStateCodec,
    LabelledCodec,
    MessageError,
    clock_msg,
    event_msg,
    marker_array_msg,
    step_of_ns,
    wrench_msg,
)
from dualarm_msgs_util.layouts import INTERACTION_FIELDS
from dualarm_msgs_util.names import (
    ARM1_TIP_WRENCH_TOPIC,
    ARM2_TIP_WRENCH_TOPIC,
    CLOCK_TOPIC,
    COLLECTOR_NODE,
    COLLECTOR_PROGRESS_TOPIC,
    DISTURBANCE_TORQUES_TOPIC,
    EVENTS_TOPIC,
    GRIP_NODE,
    GRIP_TORQUES_TOPIC,
    INTERACTION_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    MARKERS_TOPIC,
    PLANT_NODE,
    START_TOPIC,
    command_topic,
)
from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS, EVENTS_QOS, LATEST_QOS, START_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import EXIT_RUN_FAILED, GraphNode, main_for
from dualarm_msgs_util.timing import stamp_ns, step_time
from dualarm_model.scene import FRAME_ID, SceneBuilder, marker_every

from .params import PLANT_NODE_SCHEMA, PlantParams
from .plants import make_plant
from .sensing import TIP_FRAMES, TipWrenchSensor

#: Names of the sources the plant waits for in lockstep: the four joints and the disturbance.
SOURCES = tuple(JOINT_NAMES) + ("disturbance",)


class PlantNode(GraphNode):
    SCHEMA = PLANT_NODE_SCHEMA
    ROLE = "plant"
    DEFAULT_NAME = PLANT_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        plant_params = self._configure(v)
        self._create_publishers(v, plant_params)
        self._create_subscriptions(v)
        self._reset_run_state()
        self._announce_and_start(v)

    def _configure(self, v: dict) -> PlantParams:
        """The robot, task, plant and sensor of the parameters ``v`` and the run's timing."""
        self.robot = RobotParams.from_values(v)
        self.task = TaskParams.from_values(v)
        plant_params = PlantParams.from_values(v)
        self.plant = make_plant(self.robot, self.task, plant_params)
        self.sensor = TipWrenchSensor.from_params(plant_params)
        self.dt = self.task.dt
        self.n = self.task.n_steps
        self.mode = v["timing_mode"]
        self.timeout_s = v["lockstep_timeout_s"]
        self.resend_s = v["resend_after_s"]
        self.watchdog_periods = v["watchdog_periods"]
        self.period_s = self.dt / v["real_time_factor"]  # realtime: wall period of a step
        self.match_timeout_s = v["match_timeout_s"]
        self.clock_every = max(1, int(round(v["clock_period_s"] / self.dt)))
        self.grip = bool(v["grip_torques_enabled"])
        if self.grip and self.mode != "lockstep":
            raise ParamError(
                f"{self.get_name()}.grip_torques_enabled = true: needs timing_mode lockstep "
                f"(timing_mode = {self.mode!r})"
            )
        return plant_params

    def _create_publishers(self, v: dict, plant_params: PlantParams) -> None:
        """Clock, joint states, interaction, events, markers (and their scene), tip wrenches."""
        self._js = JointStateCodec(JOINT_NAMES)
        self._cmd_codecs = [JointStateCodec([j]) for j in JOINT_NAMES]
        self.pub_clock = self.create_publisher(ClockMsg, CLOCK_TOPIC, CLOCK_QOS)
        self.pub_js = self.create_publisher(JointState, JOINT_STATES_TOPIC, DATA_QOS)
        self.pub_inter = self.create_publisher(Float64MultiArray, INTERACTION_TOPIC, DATA_QOS)
        self.pub_events = self.create_publisher(String, EVENTS_TOPIC, EVENTS_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, MARKERS_TOPIC, DATA_QOS)
        self.marker_every = marker_every(v["marker_period_s"], self.dt)
        self.scene = SceneBuilder.for_robot(
            self.robot, self.task, slip_tolerance_N=plant_params.slip_tolerance_N
        )
        self.pub_wrench = (
            self.create_publisher(WrenchStamped, ARM1_TIP_WRENCH_TOPIC, DATA_QOS),
            self.create_publisher(WrenchStamped, ARM2_TIP_WRENCH_TOPIC, DATA_QOS),
        )
        self._wrench_msgs = [None, None]
        self._inter = LabelledCodec(INTERACTION_FIELDS)

    def _create_subscriptions(self, v: dict) -> None:
        """Commands of every joint, disturbance (and grip) torques, the start trigger and, in
        lockstep with a collector window, the collector's progress."""
        self.subs = []
        for j, joint in enumerate(JOINT_NAMES):
            self.subs.append(
                self.create_subscription(
                    JointState,
                    command_topic(joint),
                    lambda m, j=j: self._on_command(j, m),
                    DATA_QOS,
                    raw=True,
                )
            )
        self.subs.append(
            self.create_subscription(
                JointState, DISTURBANCE_TORQUES_TOPIC, self._on_disturbance, DATA_QOS, raw=True
            )
        )
        if self.grip:
            self.subs.append(
                self.create_subscription(
                    JointState, GRIP_TORQUES_TOPIC, self._on_grip, DATA_QOS, raw=True
                )
            )
        self.create_subscription(Empty, START_TOPIC, self._on_start, START_QOS)
        # Lockstep: stay within collector_window_steps of the collector (0: none to wait for).
        self.window = int(v["collector_window_steps"]) if self.mode == "lockstep" else 0
        self._progress = 0  # the collector's next row to assemble
        self._state_held = False  # s_k held back until the collector catches up
        self._held_t0 = 0.0
        if self.window:
            self.subs.append(
                self.create_subscription(
                    UInt64, COLLECTOR_PROGRESS_TOPIC, self._on_progress, LATEST_QOS
                )
            )

    def _reset_run_state(self) -> None:
        """The state of a run not yet started: lockstep and realtime bookkeeping."""
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.k: int | None = None  # step whose state is published and being answered
        self.finished = False
        self.applied = np.zeros(4)  # control torque over the period that ended at t_k
        self.stats = {"resends": 0, "stale": 0, "duplicates": 0, "events": 0, "held": 0}
        self._match_timer = None
        self._match_t0 = 0.0
        # lockstep
        self._u = [None] * 4
        self._d = None
        self._g = None  # grip torques of step k (grip_torques_enabled)
        self._step_t0 = 0.0
        self._last_send = 0.0
        self._loop_t0 = 0.0
        self._loop_wall = None
        # realtime
        self._latest_u = [(-1, 0.0)] * 4  # (k answered, torque)
        self._latest_d = (-1, np.zeros(4))
        self._tripped = [False] * 5
        self._late = [0] * 5
        self._trips = [0] * 5
        # achieved periods: count, sum, max, missed deadlines (running: flat memory)
        self._periods = [0, 0.0, 0.0, 0]
        self._last_tick = None
        self._rt_timer = None
        self._rt_wait_timer = None

    def _announce_and_start(self, v: dict) -> None:
        """Log what runs; start now or on the trigger; the lockstep watchdog timer."""
        self.get_logger().info(
            f"plant model {self.plant.model}, {self.mode}, dt {self.dt:g} s, {self.n} steps; "
            + (
                "waiting for the start trigger on " + START_TOPIC
                if v["start_on_trigger"]
                else "starting"
            )
        )
        if v["start_on_trigger"]:
            self._started = False
        else:
            self._started = True
            self._begin()
        if self.mode == "lockstep":
            self.create_timer(
                min(0.05, self.resend_s / 4, self.timeout_s / 4),
                self._lockstep_watch,
                clock=self.steady,
            )

    # -- start
    # ---------------------------------------------------------------------------------------
    def _on_start(self, _msg) -> None:
        if self._started:
            return
        self._started = True
        self._match_t0 = time.monotonic()
        self._match_timer = self.create_timer(0.005, self._wait_matched, clock=self.steady)

    def _unmatched(self) -> list[str]:
        """Endpoints this node sees in the graph that its own publishers/subscriptions have not
        matched."""
        out = []
        for pub in (self.pub_js, self.pub_inter, self.pub_events, *self.pub_wrench):
            seen = self.count_subscribers(pub.topic_name)
            if pub.get_subscription_count() < seen:
                out.append(
                    f"{pub.topic_name}: {pub.get_subscription_count()}/{seen} subscribers matched"
                )
        for sub in self.subs:
            seen = self.count_publishers(sub.topic_name)
            if sub.get_publisher_count() < seen:
                out.append(
                    f"{sub.topic_name}: {sub.get_publisher_count()}/{seen} publishers matched"
                )
        return out

    def _wait_matched(self) -> None:
        missing = self._unmatched()
        if missing and time.monotonic() - self._match_t0 < self.match_timeout_s:
            return
        if missing:
            self.get_logger().warning("starting with unmatched endpoints: " + "; ".join(missing))
        self._match_timer.cancel()
        self.destroy_timer(self._match_timer)
        self._begin()

    def _begin(self) -> None:
        self.plant.reset()
        self.k = 0
        self._loop_t0 = time.monotonic()
        self._publish_state()
        if self.mode == "realtime":
            # The wall clock starts once every source has answered s_0 (as a robot is enabled once
            # its controllers are up): start-up latency is not a missed deadline or a watchdog
            # trip.
            self._rt_wait_timer = self.create_timer(
                min(0.05, self.resend_s / 4), self._rt_first_watch, clock=self.steady
            )

    # -- publishing
    # ----------------------------------------------------------------------------------
    def _publish_state(self) -> None:
        s = self.plant.state
        ns = stamp_ns(self.k, self.dt)
        if self.k % self.clock_every == 0 or self.k == self.n:
            self.pub_clock.publish(clock_msg(ns))
        self.pub_js.publish(self._js.encode(ns, s.q, s.dq, self.applied))
        w = self.sensor.measure(self.k, self.plant.tip_wrench())
        for i in (0, 1):
            self._wrench_msgs[i] = wrench_msg(ns, TIP_FRAMES[i], w[i], self._wrench_msgs[i])
            self.pub_wrench[i].publish(self._wrench_msgs[i])
        self._step_t0 = self._last_send = time.monotonic()

    def _publish_interaction(self, k: int, inter, s) -> None:
        vals = [
            step_time(k, self.dt),
            inter.F1,
            inter.F2,
            inter.Fs1y,
            inter.Fs2y,
            inter.friction_margin,
            inter.mismatch[0],
            inter.mismatch[1],
            1.0 if s.grasped else 0.0,
            s.load_pos[0],
            s.load_pos[1],
            inter.Fs1z,
            inter.Fs2z,
            s.load_z,
        ]
        self.pub_inter.publish(self._inter.encode(vals))

    def _publish_markers(self, k: int, inter, s) -> None:
        """The scene of step k (state s_k, row k's forces) on visualization/markers."""
        if k == 0:
            self.scene.reset()
        markers = self.scene.frame(
            step_time(k, self.dt),
            s.q,
            s.load_pos,
            s.grasped,
            s.released,
            inter.F1,
            inter.F2,
            inter.Fs1y,
            inter.Fs2y,
            inter.friction_margin,
            s.load_z,
        )
        self.pub_markers.publish(marker_array_msg(markers, stamp_ns(k, self.dt), FRAME_ID))

    def _event(self, t: float, kind: str, detail: dict) -> None:
        self.stats["events"] += 1
        self.pub_events.publish(event_msg(t, kind, detail))

    def _publish_step_events(self, events) -> None:
        for ev in events:
            self._event(ev.t, ev.kind, ev.detail)

    # -- receiving
    # -----------------------------------------------------------------------------------
    def _check(
        self, topic: str, buf: bytes, codec: JointStateCodec
    ) -> tuple[int, np.ndarray] | None:
        try:
            ns, _, _, effort = codec.decode(buf, ("effort",))
            k = step_of_ns(ns, self.dt)
        except MessageError as exc:
            self.reject(topic, exc)
            return None
        return k, np.array(effort)

    def _on_command(self, j: int, msg: JointState) -> None:
        got = self._check(command_topic(JOINT_NAMES[j]), msg, self._cmd_codecs[j])
        if got is None:
            return
        k, effort = got
        if self.mode == "realtime":
            if k > self._latest_u[j][0] and (self.k is None or k <= self.k):
                self._latest_u[j] = (k, float(effort[0]))
                self._rt_maybe_start()
            elif self.k is not None and k > self.k:
                self.reject(
                    command_topic(JOINT_NAMES[j]),
                    MessageError("future", f"stamp of step {k} > {self.k}"),
                )
            return
        if not self._accept(command_topic(JOINT_NAMES[j]), k, self._u[j]):
            return
        self._u[j] = float(effort[0])
        self._try_step()

    def _on_disturbance(self, msg: JointState) -> None:
        got = self._check(DISTURBANCE_TORQUES_TOPIC, msg, self._js)
        if got is None:
            return
        k, effort = got
        if self.mode == "realtime":
            if k > self._latest_d[0] and (self.k is None or k <= self.k):
                self._latest_d = (k, effort)
                self._rt_maybe_start()
            elif self.k is not None and k > self.k:
                self.reject(
                    DISTURBANCE_TORQUES_TOPIC,
                    MessageError("future", f"stamp of step {k} > {self.k}"),
                )
            return
        if not self._accept(DISTURBANCE_TORQUES_TOPIC, k, self._d):
            return
        self._d = effort
        self._try_step()

    def _on_grip(self, msg: JointState) -> None:
        got = self._check(GRIP_TORQUES_TOPIC, msg, self._js)
        if got is None:
            return
        k, effort = got
        if not self._accept(GRIP_TORQUES_TOPIC, k, self._g):
            return
        self._g = effort
        self._try_step()

    def _accept(self, topic: str, k: int, current) -> bool:
        """Lockstep: is an answer stamped step k the one the plant waits for?"""
        if self.k is None or self.finished or k < self.k:
            self.stats["stale"] += 1  # an answer to an old state (e.g. after a resend)
            return False
        if k > self.k:
            self.reject(
                topic,
                MessageError("future", f"answer for step {k} while the plant is at step {self.k}"),
            )
            return False
        if current is not None:
            self.stats["duplicates"] += 1  # the same answer twice (a resend crossed it)
            return False
        return True

    # -- lockstep
    # ------------------------------------------------------------------------------------
    def _try_step(self) -> None:
        if self._d is None or any(u is None for u in self._u):
            return
        if self.grip and self._g is None:
            return
        u = np.array(self._u)
        if self.grip:
            u = u + self._g  # the in-process engine's tau_c = u + g.tau, the same bits
        d = self._d
        self._u = [None] * 4
        self._d = None
        self._g = None
        self._advance(u, d)

    def _advance(self, u: np.ndarray, d: np.ndarray) -> None:
        """Row k: interaction at s_k with (u, d); then integrate unless k = N."""
        k = self.k
        s = self.plant.state
        inter = self.plant.interaction(u, d)
        self._publish_interaction(k, inter, s)
        if self.marker_every and (k % self.marker_every == 0 or k == self.n):
            self._publish_markers(k, inter, s)
        if k < self.n:
            self._publish_step_events(self.plant.step(u, d))
            self.applied = u
            self.k = k + 1
            self._publish_next()
        else:
            self._finish()

    def _publish_next(self) -> None:
        """Publish s_k unless the collector is more than ``collector_window_steps`` behind: then
        hold it until its progress says it caught up (its data topics keep DATA_DEPTH samples, so
        it never loses one)."""
        if self.window and self.k - self._progress > self.window:
            if not self._state_held:
                self._state_held = True
                self._held_t0 = time.monotonic()
                self.stats["held"] += 1
            return
        self._state_held = False
        self._publish_state()

    def _on_progress(self, msg: UInt64) -> None:
        self._progress = max(self._progress, int(msg.data))
        if self._state_held and not self.finished and self.exit_request is None:
            self._publish_next()

    def _missing(self) -> list[str]:
        out = [
            f"{command_topic(j)} ({j}_controller)"
            for j, u in zip(JOINT_NAMES, self._u)
            if u is None
        ]
        if self._d is None:
            out.append(f"{DISTURBANCE_TORQUES_TOPIC} (disturbance)")
        if self.grip and self._g is None:
            out.append(f"{GRIP_TORQUES_TOPIC} ({GRIP_NODE})")
        return out

    def _lockstep_watch(self) -> None:
        if self.k is None or self.finished or self.exit_request is not None:
            return
        if self._state_held:  # waiting for the collector, not for answers: no resend
            waited = time.monotonic() - self._held_t0
            if waited > self.timeout_s:
                behind = self.k - self._progress
                missing = [f"{COLLECTOR_PROGRESS_TOPIC} ({COLLECTOR_NODE}, {behind} steps behind)"]
                self._time_out(
                    missing,
                    f"lockstep timeout: step {self.k} (t = {step_time(self.k, self.dt):.6g} s) "
                    f"held {waited:.1f} s for the collector, still at row {self._progress}",
                )
            return
        waited = time.monotonic() - self._step_t0
        if waited > self.timeout_s:
            missing = self._missing()
            self._time_out(
                missing,
                f"lockstep timeout: step {self.k} (t = {step_time(self.k, self.dt):.6g} s) "
                f"waited {waited:.1f} s for {', '.join(missing)}",
            )
        elif time.monotonic() - self._last_send > self.resend_s:
            self.get_logger().warning(
                f"step {self.k}: no answer yet from {', '.join(self._missing())}; "
                "publishing the state again"
            )
            self._resend_state()

    def _time_out(self, missing: list[str], msg: str) -> None:
        """End the run: a ``lockstep_timeout`` event naming what is missing, final diagnostics,
        exit 3."""
        self._event(
            step_time(self.k, self.dt), "lockstep_timeout", {"step": self.k, "missing": missing}
        )
        self.publish_diagnostics(stamp_ns(self.k, self.dt), message=msg, final=True)
        self.request_exit(EXIT_RUN_FAILED, msg)

    def _resend_state(self) -> None:
        # Publish s_k again (every resend_after_s until the timeout): answers are idempotent by
        # stamp, so this only recovers a lost message.
        self.stats["resends"] += 1
        s = self.plant.state
        self.pub_js.publish(self._js.encode(stamp_ns(self.k, self.dt), s.q, s.dq, self.applied))
        if self.grip:  # the grip controller answers s_k only with its wrenches
            for i in (0, 1):
                self.pub_wrench[i].publish(self._wrench_msgs[i])
        self._last_send = time.monotonic()

    # -- realtime
    # ------------------------------------------------------------------------------------
    def _held(self, idx: int, k_ans: int, value):
        """Zero-order hold with the watchdog: value, or zero when it answers a state too old."""
        age = self.k - k_ans
        if age >= 1:
            self._late[idx] += 1  # the answer to s_k was not there at the deadline
        name = JOINT_NAMES[idx] if idx < 4 else "disturbance"
        if age > self.watchdog_periods:
            if not self._tripped[idx]:
                self._tripped[idx] = True
                self._trips[idx] += 1
                self._event(
                    step_time(self.k, self.dt),
                    "watchdog",
                    {
                        "source": name,
                        "age_periods": age if k_ans >= 0 else None,
                        "limit_periods": self.watchdog_periods,
                    },
                )
            return 0.0 if idx < 4 else np.zeros(4)
        if self._tripped[idx]:
            self._tripped[idx] = False
            self._event(
                step_time(self.k, self.dt),
                "watchdog_recovered",
                {"source": name, "age_periods": age},
            )
        return value

    def _rt_missing(self) -> list[str]:
        out = [
            f"{command_topic(j)} ({j}_controller)"
            for j, (k, _u) in zip(JOINT_NAMES, self._latest_u)
            if k < 0
        ]
        if self._latest_d[0] < 0:
            out.append(f"{DISTURBANCE_TORQUES_TOPIC} (disturbance)")
        return out

    def _rt_maybe_start(self) -> None:
        if self._rt_timer is not None or self.finished or self._rt_missing():
            return
        self._rt_wait_timer.cancel()
        self.destroy_timer(self._rt_wait_timer)
        self._loop_t0 = self._last_tick = time.monotonic()
        self._rt_timer = self.create_timer(self.period_s, self._tick, clock=self.steady)

    def _rt_first_watch(self) -> None:
        """Realtime, before the timer runs: resend s_0, and time out like lockstep."""
        if self._rt_timer is not None or self.exit_request is not None:
            return
        waited = time.monotonic() - self._step_t0
        if waited > self.timeout_s:
            missing = self._rt_missing()
            self._time_out(
                missing,
                f"realtime start: no answer to the state at t = 0 within {waited:.1f} s "
                f"from {', '.join(missing)}",
            )
        elif time.monotonic() - self._last_send > self.resend_s:
            self._resend_state()

    def _tick(self) -> None:
        now = time.monotonic()
        period = now - self._last_tick
        ps = self._periods
        ps[0] += 1
        ps[1] += period
        ps[2] = max(ps[2], period)
        ps[3] += period > 1.5 * self.period_s  # more than half a period late: a deadline missed
        self._last_tick = now
        u = np.array([self._held(j, *self._latest_u[j]) for j in range(4)])
        d = np.asarray(self._held(4, *self._latest_d), dtype=float)
        self._advance(u, d)

    # -- end
    # -----------------------------------------------------------------------------------------
    def _finish(self) -> None:
        self.finished = True
        self._loop_wall = time.monotonic() - self._loop_t0
        if self._rt_timer is not None:
            self._rt_timer.cancel()
        detail = {
            "steps": self.n,
            "timing_mode": self.mode,
            "loop_wall_s": self._loop_wall,
            **self.stats,
            "rejected": dict(self.rejected),
        }
        if self.mode == "realtime":
            n_p, sum_p, max_p, missed = self._periods
            detail.update(
                {
                    "period_target_s": self.period_s,
                    "period_mean_s": float(sum_p / n_p) if n_p else 0.0,
                    "period_max_s": float(max_p),
                    # a tick that came more than half a period late lost (at least) one deadline
                    "missed_deadlines": int(missed),
                    "late_answers": dict(zip(SOURCES, self._late)),
                    "watchdog_trips": dict(zip(SOURCES, self._trips)),
                    "sim_over_wall": float(self.n * self.dt / self._loop_wall)
                    if self._loop_wall
                    else None,
                }
            )
        self._event(step_time(self.n, self.dt), "run_complete", detail)
        self.publish_diagnostics(stamp_ns(self.n, self.dt), message="run complete", final=True)
        self.get_logger().info(
            f"run complete: {self.n} steps in {self._loop_wall:.3f} s wall"
            + (
                f", period mean {detail['period_mean_s'] * 1e3:.3f} ms max "
                f"{detail['period_max_s'] * 1e3:.3f} ms, {detail['missed_deadlines']} missed "
                f"deadlines"
                if self.mode == "realtime"
                else ""
            )
        )

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d.update({"step": self.k, **self.stats, "timing_mode": self.mode})
        return d


def main(argv=None) -> int:
    return main_for(PlantNode, argv)


if __name__ == "__main__":
    sys.exit(main())
