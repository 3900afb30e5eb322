"""A Foxglove WebSocket protocol client: the live view's tests and bench use it, and it shows
what a live view serves without the Foxglove app. Written from the protocol's spec
(github.com/foxglove/ws-protocol), not from the server's code.

    python -m tools.foxglove_client ws://127.0.0.1:8765 --seconds 5   # topics, counts, rates

It connects (``websockets``' threaded client), reads ``serverInfo`` and ``advertise``, subscribes
to channels and keeps every binary ``MessageData`` frame (opcode 1: subscription id u32, log time
u64 ns, payload) and ``Time`` frame (opcode 2: u64 ns). Payloads are decoded by ``mcap_ros2``'s
dynamic CDR decoder from the ``ros2msg`` schema text the server advertised -- a decoder
independent of rclpy and of the server.
"""

from __future__ import annotations

import json
import struct
import threading
import time

from websockets.sync.client import connect

#: What the client offers: the Foxglove SDK's server speaks ``foxglove.sdk.v1`` (the same frames as
#: ``foxglove.websocket.v1``, which foxglove_bridge speaks).
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class FoxgloveClient:
    """``stall=True``: subscribe, then never read again (the socket's buffers fill up and the
    server has to drop what this client cannot take)."""

    def __init__(self, url: str, *, stall: bool = False, timeout_s: float = 10.0):
        self.ws = connect(  # the client lives longer than a with-block
            url,
            subprotocols=SUBPROTOCOLS,
            open_timeout=timeout_s,
            # A stalled client never reads: its close would wait the whole timeout for the
            # server's close frame, queued behind the frames it left unread.
            close_timeout=0.5 if stall else 10.0,
            max_queue=4,
            max_size=None,
            proxy=None,
            legacy=True,
        )
        self.server_info: dict = {}
        self.channels: dict[int, dict] = {}  # channel id -> advertisement
        self.messages: dict[str, list[tuple[int, bytes]]] = {}  # topic -> [(log time ns, data)]
        self.times: list[int] = []
        self.connected_at = time.monotonic()
        self._sub_topic: dict[int, str] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.stall = stall
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._handshake(timeout_s)

    def _handshake(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not (self.server_info and self.channels):
            self._handle(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        if not self.server_info:
            raise TimeoutError("no serverInfo from the live view")

    def _handle(self, frame) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                with self._lock:
                    self.channels.update({c["id"]: c for c in msg["channels"]})
            return
        op = frame[0]
        if op == 1:
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = self._sub_topic[sub_id]
            with self._lock:
                self.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))
        elif op == 2:
            (t,) = struct.unpack_from("<Q", frame, 1)
            with self._lock:
                self.times.append(t)

    def topics(self) -> dict[str, dict]:
        with self._lock:
            return {c["topic"]: c for c in self.channels.values()}

    def subscribe(self, topics=None) -> None:
        """Subscribe to ``topics`` (every advertised channel when None) and start reading."""
        chans = self.topics()
        subs = []
        for i, topic in enumerate(sorted(chans if topics is None else topics), start=1):
            self._sub_topic[i] = topic
            subs.append({"id": i, "channelId": chans[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        if not self.stall:
            self._reader.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the server went away: the reader ends
                return
            self._handle(frame)

    def received(self, topic: str) -> list[tuple[int, bytes]]:
        with self._lock:
            return list(self.messages.get(topic, ()))

    def decoder(self, topic: str):
        """The decoder of ``topic``'s messages built from its advertised schema."""
        from mcap_ros2._dynamic import generate_dynamic

        ch = self.topics()[topic]
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        return generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]

    def wait_for(self, topic: str, n: int = 1, timeout_s: float = 30.0) -> list:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = self.received(topic)
            if len(got) >= n:
                return got
            time.sleep(0.02)
        raise TimeoutError(f"{topic}: {len(self.received(topic))} of {n} messages")

    def wait_for_clock(self, t_s: float, timeout_s: float = 120.0) -> int:
        """Wait until a ``/clock`` message of sim time >= ``t_s`` (s) arrived; its log time
        (ns)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = self.received("/clock")
            if got and got[-1][0] >= t_s * 1e9:
                return got[-1][0]
            time.sleep(0.02)
        raise TimeoutError(f"/clock never reached {t_s:g} s")

    def close(self) -> None:
        self._stop.set()
        try:
            self.ws.close()
        except Exception:  # noqa: BLE001 - a stalled client's close may time out
            pass
        if self._reader.is_alive():
            self._reader.join(timeout=2.0)


def wait_for_url(address_file, timeout_s: float = 120.0, stop=None) -> str | None:
    """The ``url`` of a live view's address file (``live.json``) once it exists; None when
    ``stop`` (a threading.Event) is set first; TimeoutError after ``timeout_s``."""
    from pathlib import Path

    path = Path(address_file)
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if stop is not None and stop.is_set():
            return None
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path}: the live view never listened")
        time.sleep(0.02)
    return json.loads(path.read_text())["url"]


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url", help="the live view's address, e.g. ws://127.0.0.1:8765")
    ap.add_argument("--seconds", type=float, default=5.0, help="how long to listen (s)")
    a = ap.parse_args(argv)
    client = FoxgloveClient(a.url)
    client.subscribe()
    time.sleep(a.seconds)
    client.close()
    for topic, ch in sorted(client.topics().items()):
        got = client.received(topic)
        print(
            f"{topic:40s} {ch['schemaName']:36s} {len(got):6d} messages "
            f"{len(got) / a.seconds:6.1f} Hz"
        )
    if client.times:
        print(f"server time: {client.times[-1] * 1e-9:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
