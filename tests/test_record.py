"""dualarm-record: bag round trip over real DDS, interrupted recordings, and the bag writer core.

The publisher side runs in a separate process (this file run as a script: ``python test_record.py
publish ...``) and publishes, for each step k, one message on every topic of the graph with values
that are closed-form functions of k. The recorder runs as the real console entry point
(``python -m dualarm_sim.bringup.record_node``). The bag is read back with two readers that share no
code with the writer: the ``mcap`` package (raw records) and ``rosbags.highlevel.AnyReader``
(deserialized messages).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dualarm_msgs_util.names import JOINT_NAMES

HERE = Path(__file__).resolve()
DT = 0.001


# ---- the publisher process ---------------------------------------------------------------------------

def _pub_qos(kind, depth):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    if kind == "clock":
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    if kind == "events":
        return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def publisher_main(argv) -> int:
    """Publish ``steps`` steps on every graph topic at ``rate`` Hz (0: as fast as possible).

    Waits until every reliable topic has a subscriber. Writes a JSON line with the counts sent.
    Event k is published on /plant/events every 100 steps. ``--hang`` keeps the process alive after
    publishing until it is signalled.
    """
    import argparse

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from dualarm_sim.bringup.record_node import graph_topics

    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--rate", type=float, default=0.0)
    ap.add_argument("--depth", type=int, default=1000)
    ap.add_argument("--hang", action="store_true")
    a = ap.parse_args(argv)
    rclpy.init()
    node = Node("test_publisher")
    topics = graph_topics()
    classes = {"rosgraph_msgs/msg/Clock": Clock, "sensor_msgs/msg/JointState": JointState,
               "std_msgs/msg/Float64MultiArray": Float64MultiArray, "std_msgs/msg/String": String}
    pubs = {t.name: node.create_publisher(classes[t.msgtype], t.name, _pub_qos(t.qos, a.depth)) for t in topics}
    deadline = time.monotonic() + 20.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.2)  # let the matching settle on both sides
    sent = {t.name: 0 for t in topics}
    t0 = time.monotonic()
    for k in range(a.steps):
        ns = k * 1_000_000
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        for t in topics:
            if t.msgtype == "rosgraph_msgs/msg/Clock":
                msg = Clock(clock=stamp)
            elif t.msgtype == "sensor_msgs/msg/JointState":
                msg = JointState()
                msg.header.stamp = stamp
                msg.name = list(JOINT_NAMES)
                msg.position = [k * 1e-3 + j for j in range(4)]
                msg.velocity = [float(k)] * 4
                msg.effort = [float(-k)] * 4
            elif t.msgtype == "std_msgs/msg/Float64MultiArray":
                msg = Float64MultiArray(data=[k * DT, float(k), float(len(t.name))])
            else:
                if k % 100:
                    continue
                msg = String(data=json.dumps({"t_s": k * DT, "kind": "test", "detail": {"k": k}}))
            pubs[t.name].publish(msg)
            sent[t.name] += 1
        if a.rate > 0:
            wait = t0 + (k + 1) / a.rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
    wall = time.monotonic() - t0
    print(json.dumps({"sent": sent, "wall_s": wall}), flush=True)
    if a.hang:
        try:
            while True:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
    else:
        time.sleep(0.5)  # reliable delivery of the tail before the writers go away
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "publish":
    sys.exit(publisher_main(sys.argv[2:]))


# ---- helpers ---------------------------------------------------------------------------------------------

PY = sys.executable


@pytest.fixture
def ros_env(tmp_path):
    """Environment of an isolated DDS graph: a domain id of its own, localhost discovery only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() * 7919 + time.time_ns()).randint(1, 100))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    return env


@pytest.fixture
def procs():
    """Processes started by a test; all are gone (killed if need be) after it, and the test fails
    if one had to be SIGKILLed at teardown without the test asking for it."""
    started: list[subprocess.Popen] = []
    yield started
    leftovers = []
    for p in started:
        if p.poll() is None:
            leftovers.append(p.args)
            p.send_signal(signal.SIGINT)
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
    assert not leftovers, f"processes left running: {leftovers}"


def start_recorder(procs, env, bag: Path, *extra: str) -> subprocess.Popen:
    p = subprocess.Popen([PY, "-m", "dualarm_sim.bringup.record_node", "--out", str(bag), *extra],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs.append(p)
    line = p.stdout.readline()  # blocks until the subscriptions exist (or the process died)
    assert "recording" in line, (line, p.stderr.read() if p.poll() is not None else "")
    return p


def start_publisher(procs, env, *args: str) -> subprocess.Popen:
    p = subprocess.Popen([PY, str(HERE), "publish", *args], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    procs.append(p)
    return p


def wait_sent(pub: subprocess.Popen) -> dict:
    """The JSON line the publisher prints when it has published everything."""
    line = pub.stdout.readline()
    assert line, pub.stderr.read()
    return json.loads(line)["sent"]


def stop(p: subprocess.Popen, sig=signal.SIGINT, timeout=10.0) -> int:
    p.send_signal(sig)
    return p.wait(timeout)


def read_mcap(bag: Path):
    """(topic, log_time_ns, cdr bytes) of every message, with the ``mcap`` package's indexed reader."""
    from mcap.reader import make_reader

    files = list(bag.glob("*.mcap"))
    assert len(files) == 1, files
    with files[0].open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, "no MCAP summary: bag not closed"
        out = [(ch.topic, m.log_time, bytes(m.data)) for _s, ch, m in reader.iter_messages(log_time_order=False)]
        assert summary.statistics.message_count == len(out)
    return out


def read_any(bag: Path):
    """{topic: [(log_time_ns, msg)]} with rosbags' AnyReader (reads metadata.yaml and the MCAP)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def check_prefix(msgs: dict, topic_counts: dict | None = None) -> dict:
    """Every topic holds steps 0..n-1 in order with the values the publisher sent; returns {topic: n}."""
    n = {}
    for topic, items in msgs.items():
        if topic == "/plant/events":
            ks = [json.loads(m.data)["detail"]["k"] for _t, m in items]
            assert ks == list(range(0, 100 * len(ks), 100)), (topic, ks[:5])
        else:
            ks = []
            for _t, m in items:
                if topic == "/clock":
                    k = round((m.clock.sec * 1e9 + m.clock.nanosec) / 1e6)
                elif hasattr(m, "header"):
                    k = round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) / 1e6)
                    assert list(m.name) == list(JOINT_NAMES)
                    assert list(m.position) == [k * 1e-3 + j for j in range(4)]
                    assert list(m.effort) == [float(-k)] * 4
                else:
                    k = int(m.data[1])
                    assert list(m.data) == [k * DT, float(k), float(len(topic))]
                ks.append(k)
            if topic != "/clock":  # best effort: may drop, but never reorders or invents
                assert ks == list(range(len(ks))), (topic, ks[:5], len(ks))
            else:
                assert ks == sorted(set(ks)), topic
        n[topic] = len(items)
    if topic_counts is not None:
        assert {t: c for t, c in n.items()} == {t: c for t, c in topic_counts.items() if c}
    return n
