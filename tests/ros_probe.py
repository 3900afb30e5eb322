"""A test-side rclpy process: publishes what it is told on stdin, prints what it receives on
stdout.

    python tests/ros_probe.py --sub /joint_states:sensor_msgs/msg/JointState \
                              --pub /reference/joint_states:sensor_msgs/msg/JointState ...

Runs on the ROS_DOMAIN_ID of its environment (the tests give it the node's). QoS per topic is the
graph's (``dualarm_msgs_util.qos``): /clock best effort depth 1, /plant/events and /plant/start
reliable transient local, /diagnostics and data topics reliable volatile.

Protocol, one JSON object per line (NaN/inf allowed, as Python's json writes them):

stdin (commands)
    {"op": "wait", "pubs": {topic: n}, "subs": {topic: n}, "timeout": s}
        until each publisher has >= n matched subscriptions and each subscription >= n matched
        publishers; answers {"op": "ready"} or {"op": "timeout", "missing": [...]}
    {"op": "pub", "topic": t, "msg": {field: value, ...}}   publish (nested fields as dicts);
        answers {"op": "published", "topic": t}
    {"op": "quit"}                                           exit 0
stdout (events)
    {"op": "up"} once every endpoint exists
    {"op": "msg", "topic": t, "msg": {...}} for each message received (every field, arrays as
    lists)

SIGINT/SIGTERM or EOF on stdin end the process with code 0.
"""

from __future__ import annotations

import argparse
import array
import importlib
import json
import queue
import signal
import sys
import threading
import time


def msg_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def to_plain(v):
    """A message (or field value) as JSON-able Python values."""
    if hasattr(v, "get_fields_and_field_types"):
        return {f: to_plain(getattr(v, f)) for f in v.get_fields_and_field_types()}
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple, array.array)):
        return [to_plain(x) for x in v]
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return v.tolist()
    return v


def _elem_class(type_str: str):
    """The message class of a ``sequence<pkg/Type>`` field, or None for primitives."""
    inner = (
        type_str.split("<", 1)[1].rstrip(">").split(",")[0]
        if type_str.startswith("sequence<")
        else type_str
    )
    if "/" not in inner:
        return None
    pkg, name = inner.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def from_plain(cls, d: dict):
    """A message of ``cls`` with the fields of ``d`` set (the rest default)."""
    m = cls()
    types = cls.get_fields_and_field_types()
    for k, v in d.items():
        if k not in types:
            raise KeyError(f"{cls.__name__} has no field {k!r}")
        cur = getattr(m, k)
        if hasattr(cur, "get_fields_and_field_types"):
            v = from_plain(type(cur), v)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            ec = _elem_class(types[k])
            v = [from_plain(ec, x) for x in v]
        elif types[k] in ("float", "double") and isinstance(v, int):
            v = float(v)
        elif types[k].startswith("sequence<double") or types[k].startswith("double["):
            v = [float(x) for x in v]
        setattr(m, k, v)
    return m


def qos_for(topic: str):
    from dualarm_msgs_util import qos

    return {
        "/clock": qos.CLOCK_QOS,
        "/plant/events": qos.EVENTS_QOS,
        "/plant/start": qos.START_QOS,
        "/diagnostics": qos.DIAGNOSTICS_QOS,
    }.get(topic, qos.DATA_QOS)


def _spec(s: str) -> tuple[str, str]:
    topic, msgtype = s.split(":", 1)
    return topic, msgtype


def out(obj) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--sub", action="append", default=[], type=_spec, help="TOPIC:pkg/msg/Type to print"
    )
    ap.add_argument(
        "--pub", action="append", default=[], type=_spec, help="TOPIC:pkg/msg/Type to publish on"
    )
    ap.add_argument("--name", default="ros_probe")
    a = ap.parse_args(argv)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}

    def on_signal(_s, _f):
        stop["flag"] = True

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = rclpy.create_node(a.name)
    subs = {}
    for topic, msgtype in a.sub:
        subs[topic] = node.create_subscription(
            msg_class(msgtype),
            topic,
            lambda m, t=topic: out({"op": "msg", "topic": t, "msg": to_plain(m)}),
            qos_for(topic),
        )
    pubs = {
        topic: (
            node.create_publisher(msg_class(msgtype), topic, qos_for(topic)),
            msg_class(msgtype),
        )
        for topic, msgtype in a.pub
    }
    cmds: queue.Queue = queue.Queue()

    def read_stdin():
        for line in sys.stdin:
            if line.strip():
                cmds.put(json.loads(line))
        cmds.put({"op": "quit"})

    threading.Thread(target=read_stdin, daemon=True).start()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    out({"op": "up"})
    waiting = None  # (deadline, pubs, subs) of a pending "wait"
    try:
        while not stop["flag"]:
            executor.spin_once(timeout_sec=0.005)
            if waiting is not None:
                deadline, wp, ws = waiting
                missing = [
                    f"pub {t}: {pubs[t][0].get_subscription_count()}/{n}"
                    for t, n in wp.items()
                    if pubs[t][0].get_subscription_count() < n
                ]
                missing += [
                    f"sub {t}: {subs[t].get_publisher_count()}/{n}"
                    for t, n in ws.items()
                    if subs[t].get_publisher_count() < n
                ]
                if not missing:
                    out({"op": "ready"})
                    waiting = None
                elif time.monotonic() > deadline:
                    out({"op": "timeout", "missing": missing})
                    waiting = None
                continue  # commands after a wait run once it answered
            try:
                cmd = cmds.get_nowait()
            except queue.Empty:
                continue
            op = cmd["op"]
            if op == "quit":
                break
            if op == "wait":
                waiting = (
                    time.monotonic() + float(cmd.get("timeout", 20.0)),
                    cmd.get("pubs", {}),
                    cmd.get("subs", {}),
                )
            elif op == "pub":
                pub, cls = pubs[cmd["topic"]]
                pub.publish(from_plain(cls, cmd.get("msg", {})))
                out({"op": "published", "topic": cmd["topic"]})
            else:
                raise ValueError(f"unknown op {op!r}")
    finally:
        for pub, _cls in pubs.values():
            try:
                from rclpy.duration import Duration

                pub.wait_for_all_acked(Duration(seconds=1.0))
            except Exception:  # noqa: BLE001
                pass
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# ---- the test side (no rclpy)
# -------------------------------------------------------------------------


class Probe:
    """Drives one probe process from a test. ``procs``: the test's process list (the fixture)."""

    def __init__(self, procs: list, env: dict, subs=(), pubs=(), name: str = "ros_probe"):
        import subprocess
        from pathlib import Path

        cmd = [sys.executable, str(Path(__file__).resolve()), "--name", name]
        for topic, msgtype in subs:
            cmd += ["--sub", f"{topic}:{msgtype}"]
        for topic, msgtype in pubs:
            cmd += ["--pub", f"{topic}:{msgtype}"]
        self.proc = subprocess.Popen(
            cmd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        procs.append(self.proc)
        self.events: queue.Queue = queue.Queue()
        self.received: list[tuple[str, dict]] = []  # (topic, msg) in arrival order
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()
        self._expect_op("up", 30.0)

    def _read(self):
        for line in self.proc.stdout:
            ev = json.loads(line)
            if ev["op"] == "msg":
                with self._cond:
                    self.received.append((ev["topic"], ev["msg"]))
                    self._cond.notify_all()
            else:
                self.events.put(ev)
        self.events.put({"op": "eof"})
        with self._cond:
            self._cond.notify_all()

    def _send(self, obj) -> None:
        self.proc.stdin.write(json.dumps(obj) + "\n")
        self.proc.stdin.flush()

    def _expect_op(self, op: str, timeout: float) -> dict:
        timeout = _patient(timeout)
        try:
            ev = self.events.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"probe: no {op!r} within {timeout} s") from None
        if ev["op"] != op:
            err = self.proc.stderr.read() if ev["op"] == "eof" else ""
            raise AssertionError(
                f"probe: expected {op!r}, got {ev}{' stderr: ' + err[-2000:] if err else ''}"
            )
        return ev

    def wait_matched(self, pubs=None, subs=None, timeout: float = 20.0) -> None:
        """Until every given publisher/subscription has the given number of matched peers
        (``timeout`` in s, stretched by tests/patience.py)."""
        timeout = _patient(timeout)
        self._send({"op": "wait", "pubs": pubs or {}, "subs": subs or {}, "timeout": timeout})
        ev = self.events.get(timeout=timeout + 10.0)
        assert ev["op"] == "ready", f"probe: endpoints not matched: {ev}"

    def publish(self, topic: str, msg: dict) -> None:
        self._send({"op": "pub", "topic": topic, "msg": msg})
        self._expect_op("published", 10.0)

    def messages(self, topic: str, where=None) -> list[dict]:
        with self._cond:
            return [m for t, m in self.received if t == topic and (where is None or where(m))]

    def wait_for(self, topic: str, n: int = 1, where=None, timeout: float = 20.0) -> list[dict]:
        """The messages on ``topic`` (satisfying ``where``) once at least ``n`` have come
        (``timeout`` in s, stretched by tests/patience.py)."""
        deadline = time.monotonic() + _patient(timeout)
        with self._cond:
            while True:
                got = [m for t, m in self.received if t == topic and (where is None or where(m))]
                if len(got) >= n:
                    return got
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise AssertionError(
                        f"probe: {len(got)} < {n} messages on {topic} within {timeout} s "
                        f"(received on: {sorted({t for t, _ in self.received})})"
                    )
                self._cond.wait(min(left, 0.1))

    def close(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            try:
                self._send({"op": "quit"})
            except (BrokenPipeError, OSError):
                pass
        return self.proc.wait(timeout)


def _patient(seconds: float) -> float:
    # imported on the test's side only: the probe process gets its deadlines already stretched
    from patience import patient

    return patient(seconds)


def stamp(k: int, dt: float = 0.001) -> dict:
    """builtin_interfaces/Time of step k as a probe message field."""
    ns = int(round(k * dt * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def stamp_k(msg: dict, dt: float = 0.001):
    """The step of a received message's header stamp: an int on the grid, else a float (so that an
    off-grid stamp never compares equal to a step)."""
    st = msg["header"]["stamp"]
    ns = st["sec"] * 1_000_000_000 + st["nanosec"]
    step = int(round(dt * 1e9))
    return ns // step if ns % step == 0 else ns / step


def joint_state(k: int, names, position=(), velocity=(), effort=(), dt: float = 0.001) -> dict:
    return {
        "header": {"stamp": stamp(k, dt)},
        "name": list(names),
        "position": [float(x) for x in position],
        "velocity": [float(x) for x in velocity],
        "effort": [float(x) for x in effort],
    }


if __name__ == "__main__":
    sys.exit(main())
