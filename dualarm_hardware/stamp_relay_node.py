"""``stamp_relay_node``: a real robot's joint states -> ``/joint_states`` on the control grid, and
``/clock``.

Subscribes ``/hardware/joint_states`` (sensor_msgs/JointState from the robot's
``joint_state_broadcaster``, remapped there with ``-r /joint_states:=/hardware/joint_states``;
wall-clock stamps, any joint order, extra joints allowed) and publishes each accepted state on
``/joint_states`` with our ``JOINT_NAMES`` in our order, stamped t_k = k dt (k = 0 for the first
state once the graph is matched, + 1 per accepted state), and t_k on ``/clock``. The rules (one
incoming state = one step, rejections, the period statistics, the end at t_end) are in
:mod:`dualarm_hardware.stamp_relay`. The relay itself runs on wall time (``use_sim_time``
must be false: it is the source of ``/clock``); its counters go to ``/diagnostics`` once a second
(wall time), when it becomes ready, and at t_end (``final``).

Run alone::

    stamp_relay_node --ros-args --params-file params/scenarios/paper.yaml --params-file
    params/hardware.yaml
    ros2 run dualarm_hardware stamp_relay_node --ros-args --params-file
    params/scenarios/paper.yaml \\
        --params-file params/hardware.yaml

See docs/hardware.md for the whole hardware swap.
"""

from __future__ import annotations

import sys

from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import (
    JointStateCodec,
    MessageError,
    clock_msg,
    parse_joint_state_raw,
)
from dualarm_msgs_util.names import (
    CLOCK_TOPIC,
    EFFORT_COMMANDS_TOPIC,
    HARDWARE_JOINT_STATES_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
)
from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS
from dualarm_msgs_util.robot import TaskParams
from dualarm_msgs_util.runtime import GraphNode, main_for
from dualarm_msgs_util.timing import stamp_ns

from .stamp_relay import RELAY_NODE, STAMP_RELAY_NODE_SCHEMA, Dropped, StampRelay, hardware_joints

#: Fewest measured periods before a rate mismatch is logged.
_MISMATCH_MIN_PERIODS = 100


class StampRelayNode(GraphNode):
    """Re-stamps the robot's joint states onto the control grid (see module doc).

    Parameters: the task's (``dt_s``, ``t_end_s``, ...) and ``STAMP_RELAY_SCHEMA`` (``joints``,
    ``stop_at_t_end``, ``period_tolerance_s``, ``min_subscribers``).
    """

    SCHEMA = STAMP_RELAY_NODE_SCHEMA
    ROLE = RELAY_NODE
    DEFAULT_NAME = RELAY_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        if self.get_parameter("use_sim_time").value:
            raise ParamError(
                f"parameter {self.get_name()}.use_sim_time = True: the relay publishes /clock "
                "itself and "
                f"runs on wall time; set use_sim_time: false for node {self.get_name()} "
                "(params/hardware.yaml does)"
            )
        v = self.values
        task = TaskParams.from_values(v)
        joints = hardware_joints(v["joints"], where=f"parameter {self.get_name()}.joints")
        self.relay = StampRelay(
            task.dt, joints, task.n_steps, v["stop_at_t_end"], v["period_tolerance_s"]
        )
        self.min_subscribers = int(v["min_subscribers"])
        self.ready = False
        self.waiting = 0  # states dropped before the graph was matched
        self.published = 0
        self._final_sent = False
        self._writer = JointStateCodec(JOINT_NAMES)
        self._last_out: bytes | None = None  # published again for a repeated state
        # latest: states that queued up while the process was busy all count as steps (k follows
        # the
        # robot's updates), but only the newest is forwarded; the others are counted
        # (not_forwarded).
        self.latest = v["state_policy"] == "latest"
        self.not_forwarded = 0
        self.clock_every = max(1, int(round(v["clock_period_s"] / task.dt)))
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, DATA_QOS)
        self.sub = self.create_subscription(
            JointState, HARDWARE_JOINT_STATES_TOPIC, self._on_state, DATA_QOS, raw=True
        )
        # What the robot gets: the bridge's vectors, only counted (raw, never decoded), so that the
        # relay can say when the commands stop keeping up with the states it forwards.
        self.vectors = 0
        self._win = [0, 0]  # states forwarded, vectors seen in the current second
        self.fresh_warn = float(v["fresh_warn_fraction"])
        self.vec_sub = self.create_subscription(
            Float64MultiArray, EFFORT_COMMANDS_TOPIC, self._on_vector, DATA_QOS, raw=True
        )
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.ready_timer = self.create_timer(0.02, self._check_ready, clock=steady)
        self.diag_timer = self.create_timer(1.0, self._on_diag_timer, clock=steady)
        end = (
            f"t_end {task.t_end:g} s (k = {task.n_steps})"
            if self.relay.stop_at_t_end
            else "no end"
        )
        self.get_logger().info(
            f"relaying {HARDWARE_JOINT_STATES_TOPIC} [{', '.join(joints)}] -> "
            f"{JOINT_STATES_TOPIC} "
            f"[{', '.join(JOINT_NAMES)}] stamped k * {task.dt:g} s, and {CLOCK_TOPIC}; {end}; "
            f"starting once {self.min_subscribers} subscribers are matched"
        )

    # -- start
    # ---------------------------------------------------------------------------------------
    def _check_ready(self) -> bool:
        if self.ready:
            return True
        n = self.state_pub.get_subscription_count()
        if self.min_subscribers > 0 and n < max(
            self.min_subscribers, self.count_subscribers(JOINT_STATES_TOPIC)
        ):
            return False
        self.ready = True
        self.ready_timer.cancel()
        self.get_logger().info(
            f"ready: {n} subscribers of {JOINT_STATES_TOPIC} matched; the next state is k = 0 "
            f"({self.waiting} states dropped while waiting)"
        )
        self.publish_diagnostics(message="ready")
        return True

    # -- states
    # --------------------------------------------------------------------------------------
    def _on_vector(self, _buf) -> None:
        self.vectors += 1
        self._win[1] += 1

    def _take_backlog(self) -> list:
        """Raw states already waiting in the reader (latest): taken now, in order."""
        out = []
        with self.sub.handle:
            while True:
                r = self.sub.handle.take_message(JointState, True)
                if r is None:
                    return out
                out.append(r[0])

    def _on_state(self, buf: bytes) -> None:
        if not self.ready and not self._check_ready():
            self.waiting += 1
            return
        bufs = [buf] + self._take_backlog() if self.latest else [buf]
        newest = None
        for b in bufs:
            try:
                ns, names, pos, vel, eff = parse_joint_state_raw(b)
            except MessageError as exc:
                self.reject(HARDWARE_JOINT_STATES_TOPIC, exc)
                continue
            r = self.relay.relay(ns, names, pos, vel, eff)
            if isinstance(r, Dropped):
                if r.reason == "repeat":  # the robot resent its last state: so do we
                    if newest is None and self._last_out is not None:
                        self.state_pub.publish(self._last_out)
                    continue
                if r.reason != "after_end":
                    self.reject(HARDWARE_JOINT_STATES_TOPIC, MessageError(r.reason, r.detail))
                continue
            if newest is not None:
                self.not_forwarded += 1
            newest = r
            if self.relay.done:
                break
        if newest is None:
            return
        r = newest
        if r.k % self.clock_every == 0 or self.relay.done:
            self.clock_pub.publish(clock_msg(r.stamp_ns))
        self._last_out = self._writer.encode(
            r.stamp_ns, r.position, r.velocity, r.effort if r.effort.size else None
        )
        self.state_pub.publish(self._last_out)
        self.published += 1
        self._win[0] += 1
        if self.relay.done and not self._final_sent:
            self._final_sent = True
            self.get_logger().info(
                f"t_end reached: {self.published} states forwarded; {self._summary()}"
            )
            self.publish_diagnostics(ns=r.stamp_ns, message="t_end reached", final=True)

    # -- reporting
    # -----------------------------------------------------------------------------------
    def _summary(self) -> str:
        s = self.relay.stats
        if s.periods == 0:
            return "no period measured yet"
        return (
            f"incoming period mean {s.period_mean_s * 1e3:.4f} ms, jitter (std) "
            f"{s.period_jitter_s * 1e3:.4f} ms, "
            f"min {s.period_min_s * 1e3:.4f} ms, max {s.period_max_s * 1e3:.4f} ms vs dt "
            f"{s.dt_s * 1e3:g} ms; "
            f"max |period - dt| {s.max_period_error_s * 1e3:.4f} ms, "
            f"{s.periods_outside_tolerance} of "
            f"{s.periods} periods outside {s.tolerance_s * 1e3:g} ms; drift {s.drift_s:.6f} s; "
            f"rejected {dict(s.rejected)}, after_end {s.after_end}, waiting {self.waiting}"
        )

    def _on_diag_timer(self) -> None:
        states, vectors = self._win
        self._win = [0, 0]
        if states >= 10 and not self.relay.done and vectors < self.fresh_warn * states:
            self.get_logger().warning(
                f"commands are not fresh: {vectors} command vectors on {EFFORT_COMMANDS_TOPIC} "
                f"for {states} states "
                f"forwarded in the last second ({100.0 * vectors / states:.1f} %; "
                f"{self.not_forwarded} states not "
                "forwarded so far): the robot applies older torques than the graph computes",
                throttle_duration_sec=5.0,
            )
        s = self.relay.stats
        if s.rate_mismatch and s.periods >= _MISMATCH_MIN_PERIODS and not self.relay.done:
            self.get_logger().warning(
                f"rate mismatch: the robot publishes every {s.period_mean_s * 1e3:.4f} ms on "
                "average, dt_s is "
                f"{s.dt_s * 1e3:g} ms; each state is one control step, so step time runs at "
                f"{s.dt_s / s.period_mean_s:.3f} x the robot's time and the PI gains (per sample) "
                "no longer mean "
                "what they were tuned for: set the controller manager's update_rate to 1 / dt_s "
                "or dt_s to its period",
                throttle_duration_sec=10.0,
            )
        ns = stamp_ns(max(self.relay.next_k - 1, 0), self.relay.dt)
        self.publish_diagnostics(ns=ns)

    def diagnostics(self) -> dict:
        return {
            **self.relay.stats.as_dict(),
            **super().diagnostics(),
            "ready": self.ready,
            "waiting": self.waiting,
            "published": self.published,
            "not_forwarded": self.not_forwarded,
            "vectors_seen": self.vectors,
            "vectors_per_state": (self.vectors / self.published) if self.published else None,
            "next_step": self.relay.next_k,
            "done": self.relay.done,
        }

    def destroy_node(self):
        self.get_logger().info(f"stopped: {self.published} states forwarded; {self._summary()}")
        return super().destroy_node()


def main(argv=None) -> int:
    return main_for(StampRelayNode, argv)


if __name__ == "__main__":
    sys.exit(main())
