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
import json
import os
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
    LiveAddress,
    Sampler,
    check_rate,
    parse_address,
    schema_text,
)


def _msg_class(msgtype: str):
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos(kind: str):
    from dualarm_msgs_util import qos

    return {QOS_CLOCK: qos.CLOCK_QOS, QOS_EVENTS: qos.EVENTS_QOS}.get(kind, qos.VIEW_QOS)


class LiveView:
    """The channels of ``topics`` on a Foxglove server, fed from the graph.

    Not on an executor: :meth:`step` (called once per loop) opens and closes subscriptions as
    clients subscribe and leave, takes what waits in them and logs it through the
    :class:`Sampler`. A message is refused (counted in ``refused``, not shown) while its topic
    has more publishers than the run's graph file names (a foreign writer on the domain).
    The caller owns ``rclpy.init`` and the server.
    """

    def __init__(self, node, server, topics: Sequence[TopicSpec], sampler: Sampler, sim: bool):
        import foxglove

        from dualarm_msgs_util.guard import load_graph_publishers

        self.node, self.server, self.sampler, self.sim = node, server, sampler, sim
        self.specs = {t.name: t for t in topics}
        self.channels = {
            t.name: foxglove.Channel(
                t.name,
                schema=foxglove.Schema(
                    name=t.msgtype, encoding="ros2msg", data=schema_text(t.msgtype).encode()
                ),
                message_encoding="cdr",
            )
            for t in topics
        }
        self.subs: dict[str, object] = {}
        expected = load_graph_publishers()
        self.expected = {t: len(v) for t, v in (expected or {}).items()}
        self.refused: dict[str, int] = {}
        self.clock_ns = 0  # sim time: 0 until the first /clock, as ROS time is
        self._parse_clock = None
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

    def _follow_clients(self) -> None:
        """A subscription for each channel a client subscribes to, none for the others."""
        for name, ch in self.channels.items():
            wanted = ch.has_sinks()
            if wanted and name not in self.subs:
                self.subs[name] = self._subscribe(self.specs[name])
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
        """One loop of the view at wall time ``now_s`` (monotonic s); returns the messages
        logged."""
        self._follow_clients()
        if self.clock_sub is not None:
            for raw in self._take(self.clock_sub):
                try:
                    self.clock_ns = max(self.clock_ns, self._parse_clock(raw))
                except self._cdr_error:
                    pass
        for name, sub in self.subs.items():
            for raw in self._take(sub):
                limit = self.expected.get(name)
                if limit is not None and sub.get_publisher_count() > limit:
                    self.refused[name] = self.refused.get(name, 0) + 1
                    continue
                self.sampler.offer(name, bytes(raw), self.now_ns())
        out = self.sampler.due(now_s)
        for name, data, t_ns in out:
            ch = self.channels[name]
            ch.log(data, log_time=t_ns)
        if out and self.sim:
            self.server.broadcast_time(self.clock_ns)
        return len(out)

    def close(self) -> None:
        for ch in self.channels.values():
            ch.close()
        self.node.destroy_node()


def write_address_file(path: Path, address: LiveAddress) -> None:
    """``{"host", "port", "url"}`` of the listening server, atomically (a launcher or a test
    reads the port the system chose for port 0)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(
        json.dumps({"host": address.host, "port": address.port, "url": address.url}) + "\n"
    )
    os.replace(tmp, path)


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


def start_server(address: LiveAddress):
    """The Foxglove WebSocket server on ``address`` (CDR messages, the ``time`` capability)."""
    import foxglove

    return foxglove.start_server(
        name="dualarm",
        host=address.host,
        port=address.port,
        capabilities=[foxglove.Capability.Time],
        supported_encodings=["cdr"],
    )


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    args_all = list(sys.argv if argv is None else ["dualarm-live", *argv])
    args = parse_args(remove_ros_args(args_all)[1:])
    try:
        address = parse_address(args.address)
        sampler = Sampler(check_rate(args.rate_hz), args.namespace)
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
        server = start_server(address)
    except Exception as exc:  # the SDK raises its own error type for a busy or bad address
        print(f"dualarm-live: cannot listen on {address}: {exc}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    listening = LiveAddress(address.host, server.port)
    view = None
    try:
        from rclpy.node import Node

        node = Node(NODE_NAME)
        view = LiveView(
            node, server, topics, sampler, bool(node.get_parameter("use_sim_time").value)
        )
        if args.address_file is not None:
            write_address_file(args.address_file, listening)
        print(
            f"dualarm-live: serving {len(topics)} topics at {listening.url} "
            f"({sampler.period_s * 1e3:.0f} ms display period, log time: "
            f"{'sim' if view.sim else 'wall'} time)",
            flush=True,
        )
        while stop["signal"] is None and rclpy.ok():
            t0 = time.monotonic()
            view.step(t0)
            time.sleep(max(0.0, sampler.period_s - (time.monotonic() - t0)))
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if view is not None:
            view.close()
        if rclpy.ok():
            rclpy.shutdown()
    refused = sum(view.refused.values()) if view is not None else 0
    print(
        f"dualarm-live: forwarded {sampler.forwarded} of the {sampler.offered} messages taken"
        + (f"; refused {refused} from foreign publishers" if refused else ""),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
