"""``effort_bridge_node``: the four joint commands -> ros2_control's JointGroupEffortController.

Subscribes ``/fuzzy/<joint>/command`` (sensor_msgs/JointState, name = [joint], effort = [u] N m,
stamped with the ``/joint_states`` it answers) for every joint and publishes one
``std_msgs/Float64MultiArray`` per answered state on ``/effort_controller/commands``, ``data`` in
the order of the ``joints`` parameter (that of the effort_controller), ``layout.dim[0].label`` the
same joint names. The gathering rules (complete set by stamp, the ``missing_command_policy`` on
timeout, non-finite = missing, the per-joint watchdog) are in
:mod:`dualarm_hardware.effort_bridge`.

A free-running robot applies whatever it holds at each update, so the bridge also:

* sends the **safe command** (``safe_command``, default ``zero``: 0 N m on every joint) one period
  after the vector of t_end (step N = round(t_end_s / dt_s)), when it shuts down (SIGINT/SIGTERM,
  before its publishers drain) and when no vector went out for ``watchdog_s`` (a controller died or
  the graph hangs; once, until vectors flow again);
* measures how **fresh** its commands are: it reads the stamps of ``/joint_states`` (raw, only the
  header) and, per vector, the wall time from the state's arrival to the vector (command latency)
  and how many newer states were out already (lag, steps). Once a second it compares vectors sent
  with states seen and warns (at most every 5 s) when fewer than ``fresh_warn_fraction`` of the
  states got a vector or the latency's p99 exceeds dt; it logs (at most once a second) when it
  dropped or filled vectors. Counters and latency percentiles go to ``/diagnostics``.

Run alone::

    effort_bridge_node --ros-args --params-file params/scenarios/paper.yaml --params-file
    params/hardware.yaml

See docs/hardware.md for the whole hardware swap.
"""

from __future__ import annotations

import struct
import sys
import time
from collections import deque

from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import (
    JointStateCodec,
    LabelledCodec,
    MessageError,
    parse_joint_state_raw,
)
from dualarm_msgs_util.names import (
    EFFORT_COMMANDS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    command_topic,
)
from dualarm_msgs_util.qos import DATA_QOS
from dualarm_msgs_util.robot import TaskParams
from dualarm_msgs_util.runtime import GraphNode, main_for
from dualarm_msgs_util.timing import step_index

from .effort_bridge import (
    BRIDGE_NODE,
    EFFORT_BRIDGE_NODE_SCHEMA,
    CommandGatherer,
    EffortVector,
    joint_order,
)

#: Command latencies kept for the percentiles (a sliding window of the newest, s).
LATENCY_WINDOW = 100_000


def _percentile(sorted_vals, p: float):
    if not sorted_vals:
        return None
    i = min(len(sorted_vals) - 1, max(0, int(round(p / 100.0 * (len(sorted_vals) - 1)))))
    return sorted_vals[i]


#: Edges of the latency histogram in the diagnostics (s): 0.1 ms bins to 10 ms, then 1 ms to 50 ms.
HISTOGRAM_EDGES_S = tuple(round(i * 1e-4, 6) for i in range(101)) + tuple(
    round(i * 1e-3, 6) for i in range(11, 51)
)


def latency_histogram(sorted_lat) -> dict:
    """{"edges_s": [...], "counts": [...], "over": n} of the latencies (s) -- for the report's
    figure."""
    import bisect

    edges = HISTOGRAM_EDGES_S
    counts = [0] * (len(edges) - 1)
    over = 0
    for x in sorted_lat:
        i = bisect.bisect_right(edges, x) - 1
        if 0 <= i < len(counts):
            counts[i] += 1
        else:
            over += 1
    return {"edges_s": list(edges), "counts": counts, "over": over}


class EffortBridgeNode(GraphNode):
    """Gathers the joint commands into the effort controller's command vector (see module doc).

    Parameters: ``EFFORT_BRIDGE_SCHEMA`` and the task's ``dt_s``, ``t_end_s``.
    """

    SCHEMA = EFFORT_BRIDGE_NODE_SCHEMA
    ROLE = BRIDGE_NODE
    DEFAULT_NAME = BRIDGE_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        self.task = TaskParams.from_values(v)
        self.dt, self.n = self.task.dt, self.task.n_steps
        joints = tuple(v["joints"])
        joint_order(joints, where=f"parameter {self.get_name()}.joints")
        self.watchdog_s = float(v["watchdog_s"])
        self.gatherer = CommandGatherer(
            joints, v["missing_command_policy"], v["command_timeout_s"], watchdog_s=self.watchdog_s
        )
        self.safe = v["safe_command"]
        self.fresh_warn = float(v["fresh_warn_fraction"])
        self.sent = 0
        self.safe_sent = {"t_end": 0, "shutdown": 0, "watchdog": 0}
        self.watchdog_trips = 0
        self._tripped = False
        self._last_vec_t: float | None = None
        self._end_timer = None
        self._vec = LabelledCodec(joints)  # the vector's bytes: no message object per send
        self.pub = self.create_publisher(Float64MultiArray, EFFORT_COMMANDS_TOPIC, DATA_QOS)
        self._codecs = {j: JointStateCodec([j]) for j in JOINT_NAMES}
        self.subs = [
            self.create_subscription(
                JointState,
                command_topic(j),
                lambda m, j=j: self._on_command(j, m),
                DATA_QOS,
                raw=True,
            )
            for j in JOINT_NAMES
        ]
        # Only the stamps of the states are needed: a raw subscription skips building the message.
        self.state_sub = self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_state_raw, DATA_QOS, raw=True
        )
        self._state_t: dict[int, float] = {}  # step -> arrival (monotonic s) of its state
        self._newest_state = -1
        self.states_seen = 0
        self.latency_s: deque = deque(maxlen=LATENCY_WINDOW)
        self.lag_steps: deque = deque(maxlen=LATENCY_WINDOW)
        self._window = {"states": 0, "sent": 0, "lat": []}
        self._logged = {"dropped": 0, "filled": 0}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Expiry is checked on every command; the timer covers a stream that stopped (steady clock:
        # the timeout is about message latency, not sim time).
        period = min(max(v["command_timeout_s"] / 2.0, 0.002), 0.05, self.watchdog_s / 4.0)
        self.timer = self.create_timer(period, self._on_timer, clock=steady)
        self.diag_timer = self.create_timer(1.0, self._on_diag_timer, clock=steady)
        self.get_logger().info(
            f"gathering /fuzzy/<joint>/command -> {EFFORT_COMMANDS_TOPIC} [{', '.join(joints)}], "
            f"policy {self.gatherer.policy}, timeout {self.gatherer.timeout_s:g} s, watchdog "
            f"{self.watchdog_s:g} s, "
            f"safe command {self.safe}, t_end step {self.n}"
        )

    # -- input
    # ---------------------------------------------------------------------------------------
    def _on_state_raw(self, buf: bytes) -> None:
        try:
            sec, nsec = struct.unpack_from("<iI" if buf[1] == 1 else ">iI", buf, 4)
        except (struct.error, IndexError):
            self.reject(JOINT_STATES_TOPIC, MessageError("cdr", "truncated JointState"))
            return
        k = step_index(sec * 1_000_000_000 + nsec, self.dt)
        if k <= self._newest_state:
            return
        self._newest_state = k
        self.states_seen += 1
        self._window["states"] += 1
        self._state_t[k] = time.monotonic()
        if len(self._state_t) > 200:
            for old in sorted(self._state_t)[:100]:
                del self._state_t[old]

    def _on_command(self, joint: str, buf: bytes) -> None:
        topic = command_topic(joint)
        try:
            try:
                ns, _, _, effort = self._codecs[joint].decode(buf, ("effort",), finite=False)
            except MessageError as exc:
                if exc.reason != "names":
                    raise
                ns, names, _, _, effort = parse_joint_state_raw(buf)  # the name may be left out
                if names:
                    raise
                if len(effort) != 1:
                    raise MessageError(
                        "length", f"expected one effort, got {len(effort)}"
                    ) from None
        except MessageError as exc:
            if exc.reason == "names":
                exc = MessageError("names", f"expected name [{joint}] (or none): {exc}")
            self.reject(topic, exc)
            return
        now = time.monotonic()
        out = self.gatherer.add(joint, ns, effort[0], now)
        if len(self.gatherer._pending) > 1:
            out += self.gatherer.expire(now)
        for vec in out:
            self._send(vec, now)

    def _on_timer(self) -> None:
        now = time.monotonic()
        for vec in self.gatherer.expire(now):
            self._send(vec, now)
        if (
            self._last_vec_t is not None
            and not self._tripped
            and self._end_timer is None
            and now - self._last_vec_t > self.watchdog_s
        ):
            self._tripped = True
            self.watchdog_trips += 1
            self.get_logger().error(
                f"no command vector for {now - self._last_vec_t:.3f} s (watchdog_s "
                f"{self.watchdog_s:g}); "
                f"dead or silent: {', '.join(self.gatherer.dead_joints(now)) or 'none'}; "
                + (
                    "sending the safe command (0 N m)"
                    if self.safe == "zero"
                    else "safe_command none: sending nothing"
                )
            )
            self._send_safe("watchdog")

    # -- output
    # --------------------------------------------------------------------------------------
    def _send(self, vec: EffortVector, now: float) -> None:
        # send(): the first vector waits until the effort controller's subscription is matched
        # (a volatile sample written before the match is lost, and a robot does not resend).
        self.send(self.pub, self._vec.encode(vec.data))
        self.sent += 1
        self._window["sent"] += 1
        self._last_vec_t = now
        if self._tripped:
            self._tripped = False
            self.get_logger().warning("command vectors flow again after the watchdog")
        k = step_index(vec.stamp_ns, self.dt)
        t_state = self._state_t.get(k)
        if t_state is not None:
            self.latency_s.append(now - t_state)
            self._window["lat"].append(now - t_state)
        if self._newest_state >= 0:
            self.lag_steps.append(max(0, self._newest_state - k))
        if k >= self.n and self._end_timer is None:
            # the robot applies the vector of step N for one period, then the safe command
            self._end_timer = self.create_timer(
                self.dt, self._on_end, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def _on_end(self) -> None:
        self._end_timer.cancel()
        self.get_logger().info(
            "t_end: vector of the last step sent"
            + ("; sending the safe command (0 N m)" if self.safe == "zero" else "")
        )
        self._send_safe("t_end")
        self.publish_diagnostics(message="t_end: safe command sent", final=True)

    def _send_safe(self, why: str) -> None:
        if self.safe != "zero":
            return
        self.pub.publish(self._vec.encode([0.0] * len(self.gatherer.joints)))
        self.safe_sent[why] += 1

    def before_shutdown(self) -> None:
        """Called before the publishers drain at shutdown: the robot must not keep the last
        torque."""
        self.get_logger().info(
            "shutting down" + ("; sending the safe command (0 N m)" if self.safe == "zero" else "")
        )
        self._send_safe("shutdown")

    # -- reporting
    # -----------------------------------------------------------------------------------
    def _on_diag_timer(self) -> None:
        w, self._window = self._window, {"states": 0, "sent": 0, "lat": []}
        st = self.gatherer.stats
        dropped = st.expired_dropped + st.superseded
        if dropped > self._logged["dropped"] or st.filled > self._logged["filled"]:
            self.get_logger().warning(
                f"in the last second: {dropped - self._logged['dropped']} incomplete states "
                "dropped, "
                f"{st.filled - self._logged['filled']} vectors filled by policy "
                f"{self.gatherer.policy} "
                f"({st.watchdog_filled} joint values zeroed by the watchdog so far)"
            )
            self._logged = {"dropped": dropped, "filled": st.filled}
        if w["states"] >= 10 and self._end_timer is None:
            frac = w["sent"] / w["states"]
            lat = sorted(w["lat"])
            p99 = _percentile(lat, 99)
            if frac < self.fresh_warn or (p99 is not None and p99 > self.dt):
                self.get_logger().warning(
                    f"commands are not fresh: {w['sent']} vectors for {w['states']} states in the "
                    "last second "
                    f"({100 * frac:.1f} %), command latency p99 "
                    + (f"{p99 * 1e3:.2f} ms" if p99 is not None else "n/a")
                    + f" vs dt {self.dt * 1e3:g} ms",
                    throttle_duration_sec=5.0,
                )
        self.publish_diagnostics()

    def diagnostics(self) -> dict:
        lat = sorted(self.latency_s)
        lag = sorted(self.lag_steps)
        return {
            **super().diagnostics(),
            "sent": self.sent,
            **self.gatherer.stats.as_dict(),
            "states_seen": self.states_seen,
            "watchdog_trips": self.watchdog_trips,
            "safe_sent": dict(self.safe_sent),
            "latency_p50_s": _percentile(lat, 50),
            "latency_p99_s": _percentile(lat, 99),
            "latency_max_s": lat[-1] if lat else None,
            "lag_p50_steps": _percentile(lag, 50),
            "lag_p99_steps": _percentile(lag, 99),
            "lag_max_steps": lag[-1] if lag else None,
            "latency_histogram": latency_histogram(lat),
        }

    def destroy_node(self):
        self.get_logger().info(f"stopped: {self.diagnostics()}")
        return super().destroy_node()


def main(argv=None) -> int:
    return main_for(EffortBridgeNode, argv)


if __name__ == "__main__":
    sys.exit(main())
