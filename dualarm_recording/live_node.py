"""``dualarm-live``: a Foxglove WebSocket server showing a running dualarm graph live.

What it serves and how often is :mod:`dualarm_recording.live` (the rclpy-free core). This node
keeps, per channel a client subscribes to, one rclpy subscription (raw CDR, best effort,
keep-last 1) and, once per display period, takes the newest message of each and logs it on the
channel; ``/clock`` sets the log time and the server's time in a simulation (``use_sim_time``).

    dualarm-live --port 8765 --ros-args -p use_sim_time:=true
    # then Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765

``dualarm-run --live [HOST:]PORT`` starts it beside every graph it launches.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from typing import Sequence

from dualarm_msgs_util import names

from .bag import QOS_CLOCK, QOS_EVENTS, TopicSpec, graph_topics
from .live import (
    DEFAULT_PORT,
    DISPLAY_RATE_HZ,
    NODE_NAME,
    LiveServer,
    announce,
    check_rate,
    parse_address,
)


def _msg_class(msgtype: str):
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos(kind: str):
    from dualarm_msgs_util import qos

    return {QOS_CLOCK: qos.CLOCK_QOS, QOS_EVENTS: qos.EVENTS_QOS}.get(kind, qos.VIEW_QOS)


class LiveView:
    """Subscriptions of ``node`` feeding ``server``: for each of ``topics`` (default: all of the
    server's), one while a client subscribes to it (raw CDR, best effort, keep-last 1), none
    otherwise; and ``/clock`` with ``sim`` (the log time).

    Not on an executor (an executor would run a callback per message): :meth:`step` (called
    from the host's loop) opens and closes the subscriptions, takes what waits in them and ticks
    the server. A message is refused (counted in ``refused``, not shown) while its topic has more
    publishers than the run's graph file names (a foreign writer on the domain).
    """

    def __init__(
        self,
        node,
        server: LiveServer,
        sim: bool,
        topics: Sequence[str] | None = None,
    ):
        from dualarm_msgs_util.guard import load_graph_publishers

        self.node, self.server, self.sim = node, server, sim
        self.topics = tuple(server.channels if topics is None else topics)
        self.subs: dict[str, object] = {}
        self._next_follow_s = -1.0  # who subscribes is checked once per display period
        expected = load_graph_publishers()
        self.expected = {t: len(v) for t, v in (expected or {}).items()}
        self.refused: dict[str, int] = {}
        self.clock_ns = 0  # sim time: 0 until the first /clock, as ROS time is
        self.clock_sub = None
        if sim:
            from dualarm_msgs_util.conversions import MessageError, parse_clock_raw

            self._parse_clock, self._cdr_error = parse_clock_raw, MessageError
            self.clock_sub = self._subscribe(
                TopicSpec(names.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", QOS_CLOCK)
            )

    def _subscribe(self, spec: TopicSpec):
        noop = lambda _m: None  # noqa: E731 - never called: messages are taken in step()
        return self.node.create_subscription(
            _msg_class(spec.msgtype), spec.name, noop, _qos(spec.qos), raw=True
        )

    def _on_clock(self, raw) -> None:
        try:
            self.clock_ns = max(self.clock_ns, self._parse_clock(raw))
        except self._cdr_error:
            pass
        self.server.offer(names.CLOCK_TOPIC, raw, self.clock_ns)

    def _on_message(self, name: str, sub, raw) -> None:
        limit = self.expected.get(name)
        if limit is not None and sub.get_publisher_count() > limit:
            self.refused[name] = self.refused.get(name, 0) + 1
            return
        self.server.offer(name, raw, self.now_ns())

    def _follow_clients(self) -> None:
        for name in self.topics:
            wanted = self.server.wanted(name)
            if wanted and name not in self.subs:
                self.subs[name] = self._subscribe(self.server.specs[name])
            elif not wanted and name in self.subs:
                self.node.destroy_subscription(self.subs.pop(name))

    @staticmethod
    def _take(sub):
        with sub.handle:
            while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
                yield got[0]

    def now_ns(self) -> int:
        return self.clock_ns if self.sim else time.time_ns()

    def step(self, now_s: float) -> int:
        """One loop at wall time ``now_s`` (monotonic s); returns the messages sent."""
        if now_s >= self._next_follow_s:
            self._next_follow_s = now_s + self.server.sampler.period_s
            self._follow_clients()
        if self.clock_sub is not None:
            for raw in self._take(self.clock_sub):
                self._on_clock(raw)
        for name, sub in self.subs.items():
            for raw in self._take(sub):
                self._on_message(name, sub, raw)
        return self.server.tick(now_s, self.clock_ns if self.sim else None)

    def close(self) -> None:
        for sub in self.subs.values():
            self.node.destroy_subscription(sub)
        self.subs = {}
        if self.clock_sub is not None:
            self.node.destroy_subscription(self.clock_sub)
            self.clock_sub = None


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="dualarm-live",
        description=__doc__.split("\n\n")[0],
        epilog="ROS arguments go after --ros-args (e.g. -p use_sim_time:=true). Stop with "
        "Ctrl-C / SIGINT / SIGTERM.",
    )
    p.add_argument(
        "--address",
        default=str(DEFAULT_PORT),
        help=f"[HOST:]PORT to listen on (default {DEFAULT_PORT} on 127.0.0.1, this machine "
        "only; 0 picks a free port)",
    )
    p.add_argument(
        "--rate-hz",
        type=float,
        default=DISPLAY_RATE_HZ,
        help=f"display rate: messages per topic per wall second (default {DISPLAY_RATE_HZ:g})",
    )
    p.add_argument(
        "--namespace",
        default="/",
        help="namespace the graph's relative topic names resolve in (default /)",
    )
    p.add_argument(
        "--address-file",
        type=Path,
        default=None,
        help="write the listening address here as JSON once the server is up",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    args_all = list(sys.argv if argv is None else ["dualarm-live", *argv])
    args = parse_args(remove_ros_args(args_all)[1:])
    try:
        address = parse_address(args.address)
        rate = check_rate(args.rate_hz)
        topics = graph_topics(args.namespace)
    except ValueError as exc:
        print(f"dualarm-live: {exc}", file=sys.stderr)
        return 2
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, on_signal)
    from dualarm_msgs_util import lifeline

    lifeline.install(signal.SIGTERM)  # started by dualarm-run: it dies with it
    try:
        server = LiveServer(address, topics, rate, args.namespace)
    except Exception as exc:  # the SDK raises its own error type for a busy or bad address
        print(f"dualarm-live: cannot listen on {address}: {exc}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    node = view = None
    try:
        from rclpy.node import Node

        node = Node(NODE_NAME)
        view = LiveView(node, server, bool(node.get_parameter("use_sim_time").value))
        announce(server, args.address_file, "dualarm-live", sim=view.sim)
        period_s = server.sampler.period_s
        while stop["signal"] is None and rclpy.ok():
            t0 = time.monotonic()
            view.step(t0)
            time.sleep(max(0.0, period_s - (time.monotonic() - t0)))
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        if view is not None:
            view.close()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    refused = sum(view.refused.values()) if view is not None else 0
    print(
        f"dualarm-live: {server.summary()}"
        + (f"; refused {refused} from foreign publishers" if refused else ""),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
