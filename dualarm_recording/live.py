"""The live view's core: what ``dualarm-live`` serves to Foxglove, and how often. No rclpy.

``dualarm-live`` (:mod:`dualarm_recording.live_node`) is a Foxglove WebSocket server (the Foxglove
SDK, ``foxglove.start_server``) that shows a running graph: one channel per topic of
:func:`dualarm_recording.bag.graph_topics` -- the topics a bag holds, under the same fully
qualified names, so the layout of ``docs/foxglove/`` works against the live connection as it
does against a bag. Each channel carries the message's CDR bytes as rclpy received them
(``message_encoding`` ``cdr``) with its ``ros2msg`` schema (:func:`schema_text`), so Foxglove's
own panels decode them as they decode a rosbag2 MCAP file.

A view, not a recording. It is **throttled to a display rate** (:data:`DISPLAY_RATE_HZ` by
default): every ``1 / rate_hz`` s of wall time it forwards the newest message of each data topic
a client subscribes to (:class:`Sampler`); the events are forwarded every one. The bag holds every
message. Log time is the run's sim time (the last ``/clock``) in a simulation and wall time
against a robot, and the server broadcasts the sim time too (Foxglove's ``time`` capability), so
plots run in sim time.

Nothing a client does reaches the run: the graph's writers serve the view's readers best effort
(:data:`dualarm_msgs_util.qos.VIEW_QOS`, keep-last 1: a slow view has samples overwritten, no
writer ever waits or resends for it), the view subscribes to a topic only while a client
subscribes to it, and the SDK drops what a stalled client cannot take.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from dualarm_msgs_util import names

if TYPE_CHECKING:
    from .bag import TopicSpec

#: Default display rate of the live view (messages per topic per wall second, Hz): what a screen
#: shows; 30 Hz is the frame rate of Foxglove's 3D panel and plots of a 4 s run.
DISPLAY_RATE_HZ = 30.0
#: Default port of the live view (Foxglove's default, as foxglove_bridge's).
DEFAULT_PORT = 8765
#: Host the live view binds to unless told otherwise: loopback, reachable from this machine only.
DEFAULT_HOST = "127.0.0.1"
#: Topics whose every message is forwarded (a dropped event would be a lie on the events panel).
UNTHROTTLED = (names.EVENTS_TOPIC,)
#: Node name of the live view.
NODE_NAME = "live_view"


@dataclass(frozen=True)
class LiveAddress:
    """Where the live view listens: ``host`` (IPv4/IPv6 address or name) and TCP ``port``."""

    host: str
    port: int

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"

    @property
    def loopback(self) -> bool:
        return self.host in ("127.0.0.1", "::1", "localhost") or self.host.startswith("127.")

    @property
    def url(self) -> str:
        """The address Foxglove's "Open connection" takes (``ws://host:port``)."""
        return f"ws://{self}"


def parse_address(text: str) -> LiveAddress:
    """``[HOST:]PORT`` -> :class:`LiveAddress` (host :data:`DEFAULT_HOST` when not given; an
    IPv6 host in brackets, ``[::1]:8765``). ValueError naming the text on anything else; port 0
    asks the system for a free one."""
    raw = str(text).strip()
    host, sep, port_text = raw.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, raw
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"live address {text!r}: put an IPv6 host in brackets, [::1]:8765")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(
            f"live address {text!r}: the port {port_text!r} is not a number"
        ) from None
    if not 0 <= port <= 65535:
        raise ValueError(f"live address {text!r}: the port {port} is not in 0..65535")
    if not host:
        raise ValueError(f"live address {text!r}: empty host")
    return LiveAddress(host, port)


def check_rate(rate_hz: float) -> float:
    """The display rate (Hz) if it is finite and > 0, else ValueError naming it."""
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"live display rate = {rate_hz!r} Hz: must be finite and > 0")
    return rate


@functools.lru_cache(maxsize=None)
def schema_text(msgtype: str) -> str:
    """The ``ros2msg`` schema of ``msgtype`` (``pkg/msg/Type``): its definition and those of the
    types it uses, ``====``-separated, as rosbag2 stores it in an MCAP file (``rosbags``' Jazzy
    type store writes the bags' schemas the same way)."""
    from rosbags.typesys import Stores, get_typestore

    text, _md5 = get_typestore(Stores.ROS2_JAZZY).generate_msgdef(msgtype, ros_version=2)
    return text


class Sampler:
    """The newest message of each topic, forwarded at most once per display period.

    :meth:`offer` keeps a topic's newest message (raw bytes and log time, ns); :meth:`due` hands
    out, once per period of wall time, each topic's message offered since the last hand-out. The
    topics of :data:`UNTHROTTLED` (in ``namespace``) queue every message instead.
    """

    def __init__(self, rate_hz: float = DISPLAY_RATE_HZ, namespace: str = "/"):
        self.period_s = 1.0 / check_rate(rate_hz)
        self.unthrottled = frozenset(names.resolve(t, namespace) for t in UNTHROTTLED)
        self._newest: dict[str, tuple[bytes, int]] = {}
        self._queued: list[tuple[str, bytes, int]] = []
        self._next_s = -math.inf
        self.offered = 0
        self.forwarded = 0

    def offer(self, topic: str, data: bytes, log_time_ns: int) -> None:
        self.offered += 1
        if topic in self.unthrottled:
            self._queued.append((topic, data, log_time_ns))
        else:
            self._newest[topic] = (data, log_time_ns)

    def due(self, now_s: float) -> list[tuple[str, bytes, int]]:
        """What to forward at wall time ``now_s`` (s, monotonic): the queued events, and -- once a
        period has passed since the last hand-out -- every topic's newest message."""
        out, self._queued = self._queued, []
        if now_s >= self._next_s and self._newest:
            # from now, not from the last deadline: a late loop does not burst to catch up
            self._next_s = now_s + self.period_s
            out += [(t, d, ns) for t, (d, ns) in self._newest.items()]
            self._newest = {}
        self.forwarded += len(out)
        return out


class LiveServer:
    """The Foxglove server of a live view: one channel per topic of ``topics`` (fully qualified
    names), fed through :meth:`offer` and sent by :meth:`tick` through the display-rate
    :class:`Sampler`. Its host -- the ``dualarm-live`` node or the collector of a simulated
    graph, which takes every data topic anyway -- calls both from its loop."""

    def __init__(
        self,
        address: LiveAddress,
        topics: Sequence[TopicSpec],
        rate_hz: float = DISPLAY_RATE_HZ,
        namespace: str = "/",
    ):
        import foxglove

        self.sampler = Sampler(rate_hz, namespace)
        self.server = foxglove.start_server(
            name="dualarm",
            host=address.host,
            port=address.port,
            capabilities=[foxglove.Capability.Time],
            supported_encodings=["cdr"],
        )
        self.address = LiveAddress(address.host, self.server.port)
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

    def wanted(self, topic: str) -> bool:
        """Does a client subscribe to ``topic`` now?"""
        ch = self.channels.get(topic)
        return ch is not None and ch.has_sinks()

    def offer(self, topic: str, data: bytes, log_time_ns: int) -> None:
        if topic in self.channels:
            self.sampler.offer(topic, data, log_time_ns)

    def tick(self, now_s: float, time_ns: int | None = None) -> int:
        """Send what is due at wall time ``now_s`` (monotonic s); ``time_ns``: the run's time,
        broadcast with it (sim time). Returns the messages sent."""
        out = self.sampler.due(now_s)
        for name, data, t_ns in out:
            self.channels[name].log(data, log_time=t_ns)
        if out and time_ns is not None:
            self.server.broadcast_time(time_ns)
        return len(out)

    def summary(self) -> str:
        s = self.sampler
        return f"forwarded {s.forwarded} of the {s.offered} messages taken"

    def close(self) -> None:
        self.server.stop()
        for ch in self.channels.values():
            ch.close()


def write_address_file(path: Path, address: LiveAddress) -> None:
    """``{"host", "port", "url"}`` of the listening server, atomically (a launcher or a test
    reads the port the system chose for port 0)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(
        json.dumps({"host": address.host, "port": address.port, "url": address.url}) + "\n"
    )
    os.replace(tmp, path)


def announce(server: LiveServer, address_file: Path | None, who: str, sim: bool) -> None:
    """Say where the view listens: on stdout, and in ``address_file`` when given."""
    if address_file is not None:
        write_address_file(address_file, server.address)
    print(
        f"{who}: live view of {len(server.channels)} topics at {server.address.url} "
        f"({server.sampler.period_s * 1e3:.0f} ms display period, log time: "
        f"{'sim' if sim else 'wall'} time)",
        flush=True,
    )
