"""dualarm-record: bag round trip over real DDS, interrupted recordings, and the bag writer core.

The publisher side runs in a separate process (this file run as a script: ``python test_record.py
publish ...``) and publishes, for each step k, one message on every topic of the graph with values
that are closed-form functions of k. The recorder runs as the real console entry point
(``python -m dualarm_recording.record_node``). The bag is read back with two readers that share no
code with the writer: the ``mcap`` package (raw records) and ``rosbags.highlevel.AnyReader``
(deserialized messages).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dualarm_msgs_util.names import JOINT_NAMES

HERE = Path(__file__).resolve()
DT = 0.001


# ---- the publisher process
# ---------------------------------------------------------------------------


def _pub_qos(kind, depth):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    if kind == "clock":
        return QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE,
        )
    if kind == "events":
        return QoSProfile(
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    return QoSProfile(
        depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
    )


def publisher_main(argv) -> int:
    """Publish ``steps`` steps on every graph topic at ``rate`` Hz (0: as fast as possible).

    Waits until every reliable topic has a subscriber. Writes a JSON line with the counts sent.
    Event k is published on /plant/events every 100 steps. ``--hang`` keeps the process alive after
    publishing until it is signalled. ``--mark-at K`` writes ``{"at": K}`` once step K is out.
    """
    import argparse

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Empty, Float64MultiArray, String
    from visualization_msgs.msg import Marker, MarkerArray

    from dualarm_recording.bag import graph_topics

    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--rate", type=float, default=0.0)
    ap.add_argument("--depth", type=int, default=1000)
    ap.add_argument("--hang", action="store_true")
    ap.add_argument("--mark-at", type=int, default=-1)
    a = ap.parse_args(argv)
    from rclpy.signals import SignalHandlerOptions

    # No rclpy signal handlers: SIGINT must raise KeyboardInterrupt here (the branch below), not
    # shut the context down under the publishing loop.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("test_publisher")
    topics = graph_topics()
    classes = {
        "rosgraph_msgs/msg/Clock": Clock,
        "sensor_msgs/msg/JointState": JointState,
        "std_msgs/msg/Float64MultiArray": Float64MultiArray,
        "std_msgs/msg/String": String,
        "std_msgs/msg/Empty": Empty,
        "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
        "visualization_msgs/msg/MarkerArray": MarkerArray,
        "geometry_msgs/msg/WrenchStamped": WrenchStamped,
    }
    pubs = {
        t.name: node.create_publisher(classes[t.msgtype], t.name, _pub_qos(t.qos, a.depth))
        for t in topics
    }
    deadline = time.monotonic() + 20.0
    while (
        any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline
    ):
        time.sleep(0.02)
    # Our writers see the recorder's readers; its readers may see our writers later, and a volatile
    # reader drops what came before (under load the recorder once began ~0.75 s after this point:
    # 26 of 300 /joint_states). Give the other side time to match too.
    time.sleep(1.0)
    sent = {t.name: 0 for t in topics}
    t0 = time.monotonic()
    try:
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
                elif t.msgtype == "geometry_msgs/msg/WrenchStamped":
                    msg = WrenchStamped()
                    msg.header.stamp = stamp
                    msg.header.frame_id = t.name.strip("/").split("/")[0] + "_tip"
                    msg.wrench.force.x, msg.wrench.torque.z = float(k), float(-k)
                elif t.msgtype == "std_msgs/msg/Empty":  # the start trigger, once
                    if k:
                        continue
                    msg = Empty()
                elif t.msgtype == "diagnostic_msgs/msg/DiagnosticArray":
                    if k % 100:
                        continue
                    msg = DiagnosticArray(status=[DiagnosticStatus(name="test", message=str(k))])
                    msg.header.stamp = stamp
                elif t.msgtype == "visualization_msgs/msg/MarkerArray":
                    if k % 20:
                        continue
                    m = Marker(ns="test", id=k, type=Marker.SPHERE_LIST, text=str(k))
                    m.header.stamp, m.header.frame_id = stamp, "world"
                    msg = MarkerArray(markers=[m])
                else:
                    if k % 100:
                        continue
                    msg = String(
                        data=json.dumps({"t_s": k * DT, "kind": "test", "detail": {"k": k}})
                    )
                pubs[t.name].publish(msg)
                sent[t.name] += 1
            if k == a.mark_at:
                print(json.dumps({"at": k}), flush=True)
            if a.rate > 0:
                wait = t0 + (k + 1) / a.rate - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
    except KeyboardInterrupt:  # stopped by the test mid-stream
        a.hang = False
    wall = time.monotonic() - t0
    print(json.dumps({"sent": sent, "wall_s": wall}), flush=True)
    try:
        if a.hang:
            while True:
                time.sleep(0.1)
        else:
            time.sleep(0.5)  # reliable delivery of the tail before the writers go away
    except (
        KeyboardInterrupt
    ):  # stopped by the test after the stream (e.g. the recorder drained it all)
        pass
    # From here on the process only exits: a (late) SIGINT must not turn exit code 0 into -2.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] == "publish":
    sys.exit(publisher_main(sys.argv[2:]))


# ---- helpers
# ---------------------------------------------------------------------------------------------

PY = sys.executable


def start_recorder(procs, env, bag: Path, *extra: str) -> subprocess.Popen:
    p = subprocess.Popen(
        [PY, "-m", "dualarm_recording.record_node", "--out", str(bag), *extra],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(p)
    line = p.stdout.readline()  # blocks until the subscriptions exist (or the process died)
    assert "recording" in line, (line, p.stderr.read() if p.poll() is not None else "")
    return p


def start_publisher(procs, env, *args: str) -> subprocess.Popen:
    p = subprocess.Popen(
        [PY, str(HERE), "publish", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(p)
    return p


def wait_sent(pub: subprocess.Popen) -> dict:
    """The JSON line the publisher prints when it has published everything."""
    while True:
        line = pub.stdout.readline()
        assert line, pub.stderr.read()
        doc = json.loads(line)
        if "sent" in doc:
            return doc["sent"]


def wait_mark(pub: subprocess.Popen, k: int) -> None:
    """Until the publisher has published step k (``--mark-at k``)."""
    line = pub.stdout.readline()
    assert line, pub.stderr.read()
    assert json.loads(line) == {"at": k}, line


def stop(p: subprocess.Popen, sig=signal.SIGINT, timeout=10.0) -> int:
    p.send_signal(sig)
    return p.wait(timeout)


def read_mcap(bag: Path):
    """(topic, log_time_ns, cdr bytes) of every message, with the ``mcap`` package's indexed
    reader."""
    from mcap.reader import make_reader

    files = list(bag.glob("*.mcap"))
    assert len(files) == 1, files
    with files[0].open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, (
            "no MCAP summary: bag not closed"
        )
        out = [
            (ch.topic, m.log_time, bytes(m.data))
            for _s, ch, m in reader.iter_messages(log_time_order=False)
        ]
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
    """Every topic holds steps 0..n-1 in order with the values the publisher sent; returns {topic:
    n}."""
    n = {}
    for topic, items in msgs.items():
        if topic == "/plant/events":
            ks = [json.loads(m.data)["detail"]["k"] for _t, m in items]
            assert ks == list(range(0, 100 * len(ks), 100)), (topic, ks[:5])
        elif topic == "/diagnostics":
            ks = [int(m.status[0].message) for _t, m in items]
            assert ks == list(range(0, 100 * len(ks), 100)), (topic, ks[:5])
        elif topic == "/plant/start":
            assert len(items) == 1
        elif topic == "/visualization/markers":
            ks = [m.markers[0].id for _t, m in items]
            assert ks == list(range(0, 20 * len(ks), 20)), (topic, ks[:5])
            assert all(m.markers[0].header.frame_id == "world" for _t, m in items)
        else:
            ks = []
            for _t, m in items:
                if topic == "/clock":
                    k = round((m.clock.sec * 1e9 + m.clock.nanosec) / 1e6)
                elif hasattr(m, "wrench"):
                    k = round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) / 1e6)
                    assert m.header.frame_id == topic.strip("/").split("/")[0] + "_tip"
                    assert (m.wrench.force.x, m.wrench.torque.z) == (float(k), float(-k))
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


def _metadata_count(bag: Path) -> int:
    import yaml

    meta = bag / "metadata.yaml"
    if not meta.exists():
        return -1
    return int(yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]["message_count"])


def _wait_metadata_count(bag: Path, at_least: int, timeout: float = 20.0) -> int:
    """Poll metadata.yaml (rewritten at each checkpoint) until it reports ``at_least`` messages."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = _metadata_count(bag)
        if n >= at_least:
            return n
        time.sleep(0.05)
    raise AssertionError(
        f"{bag}: metadata.yaml reports {_metadata_count(bag)} < {at_least} messages"
    )


def _wait_events_recorded(bag: Path, sent: dict, timeout: float = 30.0) -> None:
    """Poll metadata.yaml until the bag holds every /plant/events message the publisher sent
    (``sent``: its counts), which reliable repair may bring after the stream ended."""
    deadline = time.monotonic() + timeout
    events = "/plant/events"
    while _metadata_topic_counts(bag).get(events, 0) < sent[events]:
        assert time.monotonic() < deadline, (_metadata_topic_counts(bag), sent)
        time.sleep(0.05)


def _metadata_topic_counts(bag: Path) -> dict:
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }


# ---- tests over DDS
# ----------------------------------------------------------------------------------------


@pytest.mark.ros
def test_round_trip_sim_time(tmp_path, ros_env, procs):
    """Every message sent arrives in the bag with its values; log times are sim times."""
    from dualarm_recording.bag import graph_topics

    bag = tmp_path / "bag"
    steps = 300
    rec = start_recorder(procs, ros_env, bag, "--ros-args", "-p", "use_sim_time:=true")
    pub = start_publisher(procs, ros_env, "--steps", str(steps), "--rate", "500")
    sent = wait_sent(pub)
    _wait_events_recorded(bag, sent)
    assert stop(pub) == 0
    assert stop(rec) == 0

    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    raw = read_mcap(bag)
    from collections import Counter

    by_topic = Counter(t for t, _ts, _d in raw)
    # every topic of the graph is in the bag; reliable topics lose nothing
    assert set(by_topic) == {t.name for t in graph_topics()}
    for t in graph_topics():
        if t.qos == "clock":
            assert 0 < by_topic[t.name] <= sent[t.name]
        else:
            assert by_topic[t.name] == sent[t.name], t.name
    assert sent["/plant/events"] == 3 and sent["/joint_states"] == steps

    msgs = read_any(bag)
    n = check_prefix(msgs)
    assert n == dict(by_topic)
    assert _metadata_topic_counts(bag) == dict(by_topic)
    # the same bytes through both readers
    js_raw = [d for t, _ts, d in raw if t == "/joint_states"]
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    m10 = ts.deserialize_cdr(js_raw[10], "sensor_msgs/msg/JointState")
    assert m10.header.stamp.nanosec == 10_000_000 and list(m10.velocity) == [10.0] * 4
    # log time = receive time in sim time: never wall time, never beyond the last /clock, close to
    # the stamp
    stamps = []
    for t_ns, m in msgs["/joint_states"]:
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert 0 <= t_ns <= (steps - 1) * 10**6
        stamps.append(abs(t_ns - stamp))
    stamps.sort()
    assert stamps[len(stamps) // 2] <= 10**6  # median within one step


@pytest.mark.ros
def test_wall_time_and_sigterm_mid_stream(tmp_path, ros_env, procs):
    """SIGTERM while messages flow: the bag closes with a prefix of every topic, metadata.yaml
    agrees,
    and log times are wall times."""
    bag = tmp_path / "bag"
    t_before = time.time_ns()
    rec = start_recorder(
        procs, ros_env, bag, "--checkpoint-period-s", "0.1", "--drain-max-s", "0.5"
    )
    pub = start_publisher(procs, ros_env, "--steps", "5000", "--rate", "1000")
    _wait_metadata_count(bag, 1500)
    assert stop(rec, signal.SIGTERM) == 0
    t_after = time.time_ns()
    assert stop(pub) == 0
    sent = wait_sent(pub)
    msgs = read_any(bag)
    n = check_prefix(msgs)
    total = sum(n.values())
    assert 1500 <= total <= sum(sent.values())
    assert _metadata_topic_counts(bag) == {t: n.get(t, 0) for t in _metadata_topic_counts(bag)}
    assert len(read_mcap(bag)) == total
    for items in msgs.values():
        for t_ns, _m in items:
            assert t_before <= t_ns <= t_after


@pytest.mark.ros
def test_sigint_mid_stream_keeps_everything_received(tmp_path, ros_env, procs):
    bag = tmp_path / "bag"
    rec = start_recorder(
        procs, ros_env, bag, "--checkpoint-period-s", "0.1", "--drain-max-s", "0.5"
    )
    pub = start_publisher(procs, ros_env, "--steps", "5000", "--rate", "1000")
    seen = _wait_metadata_count(bag, 1500)
    assert stop(rec, signal.SIGINT) == 0
    assert stop(pub) == 0
    n = check_prefix(read_any(bag))
    assert sum(n.values()) >= seen  # the final close adds what came after the last checkpoint
    assert len(read_mcap(bag)) == sum(n.values()) == _metadata_count(bag)


@pytest.mark.ros
def test_messages_that_never_reach_the_recorder_are_counted_not_hidden(tmp_path, ros_env, procs):
    """A recorder stalled (SIGSTOP) while a stream runs misses what the writers' short queues
    (depth 50) and its own socket cannot hold for it. The bag says so: per reliable topic,
    recorded + lost = sent exactly, and the steps absent from the bag are as many as it reports
    lost. The stall lasts until the publisher has sent step 2,000 of its 3,000, however long that
    takes: 2 s of wall time, the stall before, lost nothing in one run of about ten beside the
    lockstep stream's graphs (1 s once lost a single message) where this test wants more than
    100, and a stall to the end of the stream leaves no later message to show the last gap. What
    held the rest for the stalled recorder (its socket, the writer) was not measured. The
    publisher stays after its stream
    (``--hang``) until the recorder has every event, which its writer still holds and reliable
    repair brings: a publisher that ended 0.5 s or 1.5 s after the stall took 27 of 30 (36 of
    40) events with it, unrecorded, and the bag's lost count had none of them."""
    from dualarm_recording.bag import bag_lost

    bag = tmp_path / "bag"
    rec = start_recorder(procs, ros_env, bag, "--checkpoint-period-s", "0.1")
    steps_sent = 3000
    pub = start_publisher(
        procs,
        ros_env,
        "--steps",
        str(steps_sent),
        "--rate",
        "1000",
        "--depth",
        "50",
        "--hang",
        "--mark-at",
        "2000",
    )
    _wait_metadata_count(bag, 500)
    os.kill(rec.pid, signal.SIGSTOP)  # some 2,000 steps of every topic against 50-deep queues
    try:
        wait_mark(pub, 2000)
    finally:
        os.kill(rec.pid, signal.SIGCONT)
    sent = wait_sent(pub)
    try:
        _wait_events_recorded(bag, sent)
    except AssertionError:
        # Seen under load: after SIGCONT the bag grew no more for 30 s. Where was the recorder?
        if rec.poll() is None:
            os.kill(rec.pid, signal.SIGUSR1)  # its stacks to stderr (runtime.install_stack_dump)
            time.sleep(0.5)
            rec.kill()
        raise AssertionError(f"recorder stacks: {rec.stderr.read()[-4000:]}") from None
    assert stop(pub) == 0
    assert stop(rec) == 0
    out = rec.stdout.read()
    lost = bag_lost(bag)
    recorded = _metadata_topic_counts(bag)
    assert lost.get("/joint_states", 0) > 100, (lost, out)
    assert "messages never reached the recorder" in out, out
    for topic, n_sent in sent.items():
        if topic == "/clock":  # best effort: drops by design, not counted
            continue
        assert recorded.get(topic, 0) + lost.get(topic, 0) == n_sent, (
            topic,
            recorded.get(topic),
            lost.get(topic),
        )
    steps = [
        round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) / 1e6)
        for _t, m in read_any(bag)["/joint_states"]
    ]
    assert steps == sorted(set(steps))  # never reordered or repeated
    assert steps_sent - len(steps) == lost["/joint_states"]


@pytest.mark.ros
def test_sigkill_keeps_last_checkpoint(tmp_path, ros_env, procs):
    """SIGKILL leaves a bag both readers open, holding at least what the last checkpoint reported;
    killed mid-stream, and killed after everything arrived (then nothing is missing)."""
    bag = tmp_path / "bag"
    rec = start_recorder(procs, ros_env, bag, "--checkpoint-period-s", "0.2")
    pub = start_publisher(procs, ros_env, "--steps", "5000", "--rate", "1000")
    seen = _wait_metadata_count(bag, 1500)
    rec.kill()
    assert rec.wait(10) == -signal.SIGKILL
    assert stop(pub) == 0
    n = check_prefix(read_any(bag))
    assert sum(n.values()) >= seen
    assert len(read_mcap(bag)) == sum(n.values())

    bag2 = tmp_path / "bag2"
    rec = start_recorder(procs, ros_env, bag2, "--checkpoint-period-s", "0.2")
    pub = start_publisher(procs, ros_env, "--steps", "200", "--hang")
    sent = wait_sent(pub)
    from dualarm_recording.bag import wait_for_counts

    want = {t: c for t, c in sent.items() if t != "/clock"}
    got = wait_for_counts(
        bag2, want, timeout_s=20.0
    )  # every reliable message is in a checkpoint now
    assert all(got.get(t, 0) >= c for t, c in want.items()), (got, want)
    rec.kill()
    assert rec.wait(10) == -signal.SIGKILL
    assert stop(pub) == 0
    msgs = read_any(bag2)
    n = check_prefix(msgs)
    assert {t: c for t, c in n.items() if t != "/clock"} == {
        t: c for t, c in sent.items() if t != "/clock"
    }


def test_cli_errors(tmp_path):
    """Bad arguments: a clear message naming the topic or the path, exit code 2, no bag."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run(
        [
            PY,
            "-m",
            "dualarm_recording.record_node",
            "--out",
            str(tmp_path / "b"),
            "--topics",
            "/nope",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "/nope" in r.stderr and not (tmp_path / "b").exists()
    (tmp_path / "exists").mkdir()
    r = subprocess.run(
        [PY, "-m", "dualarm_recording.record_node", "--out", str(tmp_path / "exists")],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "exists" in r.stderr


# ---- the writer core without DDS
# ---------------------------------------------------------------------------

_KILL_SCRIPT = r"""
import os, signal, sys
from dualarm_recording.bag import BagWriter, select_topics
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_JAZZY)
S = ts.types["std_msgs/msg/String"]
bag = BagWriter(sys.argv[1], select_topics(["/plant/events", "/joint_states"]),
checkpoint_period_s=0)
bag.open()
n_ckpt, n_after = int(sys.argv[2]), int(sys.argv[3])
for i in range(n_ckpt + n_after):
    bag.write("/plant/events", 1000 * i, ts.serialize_cdr(S(data=str(i) * 50),
    "std_msgs/msg/String"))
    if i + 1 == n_ckpt:
        bag.checkpoint()
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("n_ckpt,n_after", [(0, 10), (5000, 1), (5000, 20000)])
def test_writer_killed_after_checkpoint(tmp_path, n_ckpt, n_after):
    """A writer SIGKILLed after a checkpoint leaves exactly the checkpointed messages, readable by
    the mcap reader and by AnyReader (also with > 1 MiB written after it: rosbags' own chunking
    must not touch the file between checkpoints)."""
    bag = tmp_path / "bag"
    r = subprocess.run([PY, "-c", _KILL_SCRIPT, str(bag), str(n_ckpt), str(n_after)], timeout=60)
    assert r.returncode == -signal.SIGKILL
    raw = read_mcap(bag)
    assert len(raw) == n_ckpt
    assert [int(ts) for _t, ts, _d in raw] == [1000 * i for i in range(n_ckpt)]
    msgs = read_any(bag)
    assert [m.data for _t, m in msgs.get("/plant/events", [])] == [
        str(i) * 50 for i in range(n_ckpt)
    ]
    assert _metadata_count(bag) == n_ckpt


def test_select_topics():
    from dualarm_recording.bag import graph_topics, select_topics

    allt = graph_topics()
    assert len(allt) == 24 and len({t.name for t in allt}) == 24
    assert select_topics(None) == allt
    assert [t.name for t in select_topics(["/clock", "/x:std_msgs/msg/String"])] == [
        "/clock",
        "/x",
    ]
    with pytest.raises(ValueError, match="twice"):
        select_topics(["/clock", "/clock"])
