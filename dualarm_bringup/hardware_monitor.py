"""The hardware run's monitor: the orchestrator's node in the controller-side graph.

It reads only ``/diagnostics`` (once a second per node, and the final ones), so it costs the 1 kHz
graph nothing: the time series of a hardware run comes from the bag, not from this node.

* ``@@started`` once the stamp relay has accepted its first robot state (step 0);
* ``@@progress <step time s>`` from the relay's counters;
* ``@@done <path>`` ``final_wait_s`` after the relay reported t_end (the bridge sends its safe
  command one period after the last vector), with the last diagnostics of every node written to
  ``path`` (JSON);
* ``@@failed <node>: <message>`` when no robot state arrived within ``robot_timeout_s`` of the
  relay being ready, or when a managed node's lifecycle transition failed.

With ``manage`` (the controller manager's node names) it is also the run's lifecycle manager, as
nav2's ``lifecycle_manager`` is: it waits for each node's ``change_state`` service, configures
it (a failure, e.g. a bad parameter, is reported with the node's own message from its
``/diagnostics``), then activates it; an activation refused because no robot state came yet is
tried again until ``robot_timeout_s``, any other refusal (a second publisher on the commands
topic, the robot's rate) ends the run.

    python -m dualarm_bringup.hardware_monitor CONFIG.json
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType

from dualarm_msgs_util.conversions import parse_diagnostic
from dualarm_msgs_util.names import DIAGNOSTICS_TOPIC, HARDWARE_JOINT_STATES_TOPIC
from dualarm_msgs_util.qos import DIAGNOSTICS_QOS
from dualarm_msgs_util.runtime import EXIT_OK, EXIT_RUN_FAILED

from dualarm_msgs_util.progress import done_line, emit, failed_line, progress_line, started_line

MONITOR_NODE = "hardware_monitor"


class HardwareMonitor:
    """Watches the relay's and every node's diagnostics (see module doc). ``node`` is its rclpy
    node."""

    def __init__(self, cfg: Mapping[str, Any], *, context=None):
        import rclpy

        self.cfg = cfg
        self.node = rclpy.create_node(MONITOR_NODE, context=context)
        self.diagnostics: dict[str, dict] = {}
        self.exit_request: tuple[int, str] | None = None
        self.started = False
        self.t_ready: float | None = None
        self.t_final: float | None = None
        self.done = False
        self._last_progress = -1.0
        self.node.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, DIAGNOSTICS_QOS
        )
        self.node.create_timer(0.05, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.lifecycle = [_Lifecycle(self.node, n) for n in cfg.get("manage", ())]
        self.t_start = time.monotonic()

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            d = parse_diagnostic(st)
            if not self.diagnostics.get(st.name, {}).get("final") or d.get("final"):
                self.diagnostics[st.name] = d
            if st.name != self.cfg.get("relay", "stamp_relay"):
                continue
            if d.get("ready") and self.t_ready is None:
                self.t_ready = time.monotonic()
            if (d.get("accepted") or 0) > 0 and not self.started:
                self.started = True
                emit(started_line())
            t = (d.get("next_step") or 0) * float(self.cfg["dt_s"])
            if t > self._last_progress:
                self._last_progress = t
                emit(progress_line(t))
            if d.get("done") and self.t_final is None:
                self.t_final = time.monotonic()

    def poll(self) -> None:
        if self.done or self.exit_request is not None:
            return
        now = time.monotonic()
        for lc in self.lifecycle:
            failure = lc.poll(self.diagnostics, now - self.t_start, self.cfg["robot_timeout_s"])
            if failure is not None:
                emit(failed_line(lc.name, failure))
                self.exit_request = (EXIT_RUN_FAILED, failure)
                return
        if (
            not self.started
            and self.t_ready is not None
            and now - self.t_ready > self.cfg["robot_timeout_s"]
        ):
            msg = (
                f"no robot state on {HARDWARE_JOINT_STATES_TOPIC} within "
                f"{self.cfg['robot_timeout_s']:g} s of the "
                "relay being ready: is the robot's joint_state_broadcaster running, remapped "
                "there, on this "
                "ROS_DOMAIN_ID?"
            )
            emit(failed_line("stamp_relay", msg))
            self.exit_request = (EXIT_RUN_FAILED, msg)
            return
        # Done when the relay and the bridge (its safe command sent) have both reported their end,
        # or final_wait_s after the relay's end at the latest.
        bridge_final = self.diagnostics.get(self.cfg.get("bridge", "effort_bridge"), {}).get(
            "final"
        )
        if self.t_final is not None and (
            bridge_final or now - self.t_final >= self.cfg.get("final_wait_s", 2.0)
        ):
            path = Path(self.cfg["result"])
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"diagnostics": self.diagnostics}, default=str) + "\n")
            self.done = True
            self.exit_request = (EXIT_OK, "")
            emit(done_line(path))

    def destroy(self) -> None:
        self.node.destroy_node()


#: The least wall time (s) a managed node's lifecycle services may take to appear: that is our own
#: node starting (seen: over 2 s on a loaded machine), not the robot, so a short --robot-timeout
#: does not shorten it.
SERVICES_WAIT_S = 30.0


class _Lifecycle:
    """Drives one managed node through configure and activate (lifecycle_msgs services)."""

    CONFIGURE, ACTIVATE = 1, 3

    def __init__(self, node, name: str):
        from lifecycle_msgs.srv import ChangeState

        self.name = name
        self.client = node.create_client(ChangeState, f"{name}/change_state")
        self.step = "wait"  # wait -> configuring -> configured -> activating -> active
        self.future = None
        self.t_retry = 0.0

    def _call(self, transition: int):
        from lifecycle_msgs.srv import ChangeState

        req = ChangeState.Request()
        req.transition.id = transition
        return self.client.call_async(req)

    def poll(self, diagnostics: Mapping[str, dict], elapsed_s: float, timeout_s: float):
        """None, or why the run cannot go on."""
        if self.step == "wait":
            if self.client.service_is_ready():
                self.future, self.step = self._call(self.CONFIGURE), "configuring"
            elif elapsed_s > (wait_s := max(timeout_s, SERVICES_WAIT_S)):
                return f"its lifecycle services did not appear within {wait_s:g} s"
            return None
        if self.step in ("configuring", "activating"):
            if not self.future.done():
                return None
            ok = self.future.result() is not None and self.future.result().success
            what = self.step[:-3] + "e"  # configure | activate
            if ok:
                self.step = "configured" if what == "configure" else "active"
                if what == "configure":
                    self.future, self.step = self._call(self.ACTIVATE), "activating"
                return None
            why = diagnostics.get(self.name, {}).get("error")
            if not why:  # its /diagnostics say why; they may come after the service's answer
                if self.t_retry == 0.0:
                    self.t_retry = time.monotonic()
                if time.monotonic() - self.t_retry < 2.0:
                    return None
                why = "(no reason on /diagnostics)"
            self.t_retry = 0.0
            if what == "activate" and why.startswith("no robot state") and elapsed_s < timeout_s:
                self.future = self._call(self.ACTIVATE)  # the robot may start later
                return None
            return f"{what} failed: {why}"
        return None


def main(argv=None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from dualarm_msgs_util.runtime import StopFlag, make_executor

    argv = list(sys.argv if argv is None else argv)
    cfg = json.loads(Path(argv[1]).read_text())
    stop = StopFlag()
    stop.install()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    mon = HardwareMonitor(cfg)
    ex = make_executor()
    ex.add_node(mon.node)
    try:
        while rclpy.ok() and stop.signal is None and mon.exit_request is None:
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.remove_node(mon.node)
        mon.destroy()
        rclpy.try_shutdown()
    return mon.exit_request[0] if mon.exit_request else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
