"""``dualarm-record``: record the topics of the dualarm graph into a rosbag2 bag in MCAP storage.

The bag is what Jazzy's ``ros2 bag record`` writes: a directory ``BAGDIR/`` holding ``metadata.yaml``
and ``BAGDIR.mcap`` (rosbag2 format version 9, ``ros2`` MCAP profile, CDR messages). Writing goes
through the ``rosbags`` library (:class:`rosbags.rosbag2.Writer`); the messages are the CDR bytes
rclpy receives (``raw=True`` subscriptions), written unchanged.

Log time of a message = its receive time on the recorder node's clock, in ns: sim time (the last
``/clock``) when the node runs with ``use_sim_time: true``, wall time otherwise. The header stamps
inside the messages are untouched.

Crash safety. :class:`BagWriter` changes the ``.mcap`` file only at checkpoints, every
``checkpoint_period_s`` of wall time: it closes the pending MCAP chunk and writes the new chunks
plus a complete summary and footer with one ``pwrite`` over the previous summary, then rewrites
``metadata.yaml`` atomically (temp file + rename). So at any moment the bag on disk is a complete,
indexed bag holding every message received up to the last checkpoint; only during that one
``pwrite`` (well under a millisecond for 0.5 s of data) is the file in between two versions. A
SIGKILLed recorder loses at most the last ``checkpoint_period_s`` of messages; SIGINT, SIGTERM and
SIGHUP close the bag with everything received.

Nothing lost unseen. A message that never reached the recorder (its subscription queue overflowed)
is counted per topic from the gaps in the publication sequence numbers, logged, printed at the end
and stored in ``metadata.yaml`` under ``custom_data["dualarm.lost_messages"]`` (JSON).

The :class:`BagWriter` core imports without rclpy; the node is :class:`Recorder`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

from dualarm_msgs_util import names
from dualarm_msgs_util.names import JOINT_NAMES

NODE_NAME = "recorder"

#: QoS kinds of the graph (docs/architecture.md, "ROS graph").
QOS_STATE = "state"      # reliable, volatile
QOS_CLOCK = "clock"      # best effort, volatile
QOS_EVENTS = "events"    # reliable, transient local

#: History depth of the recorder's subscriptions: deep enough to buffer ~1 s of a 1 kHz topic
#: while the writer checkpoints.
SUBSCRIPTION_DEPTH = 1000
#: Sleep of the receive loop when no message was waiting (s).
POLL_S = 0.002
#: Key of ``metadata.yaml``'s ``custom_data`` holding the messages that never reached the recorder
#: (JSON ``{topic: count}``; written at every checkpoint).
LOST_KEY = "dualarm.lost_messages"


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: name, ROS 2 type name (``pkg/msg/Type``) and QoS kind."""

    name: str
    msgtype: str
    qos: str = QOS_STATE


def graph_topics() -> tuple[TopicSpec, ...]:
    """Every topic of the dualarm graph (docs/architecture.md "ROS graph", names from
    :mod:`dualarm_msgs_util.names`), in table order, plus the plant's start trigger and /diagnostics."""
    js, fma = "sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray"
    topics = [TopicSpec(names.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", QOS_CLOCK),
              TopicSpec(names.JOINT_STATES_TOPIC, js),
              TopicSpec(names.REFERENCE_TOPIC, js)]
    for j in JOINT_NAMES:
        topics.append(TopicSpec(names.command_topic(j), js))
        topics.append(TopicSpec(names.terms_topic(j), fma))
    topics += [TopicSpec(names.DISTURBANCE_TORQUES_TOPIC, js),
               TopicSpec(names.DISTURBANCE_COMPONENTS_TOPIC, fma),
               TopicSpec(names.INTERACTION_TOPIC, fma),
               TopicSpec(names.EVENTS_TOPIC, "std_msgs/msg/String", QOS_EVENTS),
               TopicSpec(names.EFFORT_COMMANDS_TOPIC, fma),
               TopicSpec(names.HARDWARE_JOINT_STATES_TOPIC, js),
               TopicSpec(names.START_TOPIC, "std_msgs/msg/Empty", QOS_EVENTS),
               TopicSpec(names.DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray")]
    return tuple(topics)


def select_topics(names: Sequence[str] | None) -> tuple[TopicSpec, ...]:
    """The :class:`TopicSpec` of each name in ``names`` (all graph topics when None or empty).

    A name of the graph is looked up in :func:`graph_topics`; any other topic is given as
    ``NAME:pkg/msg/Type`` (reliable, volatile). ValueError on an unknown name.
    """
    table = {t.name: t for t in graph_topics()}
    if not names:
        return tuple(table.values())
    out: list[TopicSpec] = []
    for n in names:
        if ":" in n:
            name, msgtype = n.split(":", 1)
            out.append(TopicSpec(name, msgtype))
        elif n in table:
            out.append(table[n])
        else:
            raise ValueError(f"unknown topic {n!r}: not in the dualarm graph; give it as NAME:pkg/msg/Type "
                             f"or choose from {', '.join(table)}")
    if len({t.name for t in out}) != len(out):
        raise ValueError(f"topic listed twice in {list(names)}")
    return tuple(out)


def _bag_qos(kind: str):
    """The rosbags ``Qos`` stored as ``offered_qos_profiles`` for a topic of QoS ``kind``."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    inf = QosTime(2147483647, 4294967295)  # rmw "infinite" duration as ros2 bag writes it
    rel = QosReliability.BEST_EFFORT if kind == QOS_CLOCK else QosReliability.RELIABLE
    dur = QosDurability.TRANSIENT_LOCAL if kind == QOS_EVENTS else QosDurability.VOLATILE
    depth = 1 if kind == QOS_CLOCK else 10
    return Qos(QosHistory.KEEP_LAST, depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False)


class _CheckpointFile:
    """File object under rosbags' MCAP writer that changes the file on disk only at checkpoints.

    Everything the MCAP writer writes is buffered in memory; :meth:`close` (which the writer calls
    after each summary + footer) puts the buffer into the file with one ``pwrite`` at its offset.
    After a checkpoint, :meth:`mark` moves the write offset back to the start of that summary, so
    the next checkpoint's data and summary replace it. The file on disk is therefore always the
    last complete MCAP file, except while one ``pwrite`` runs (a new summary is always longer than
    the one it replaces, so no stale tail is left).
    """

    def __init__(self, fh):
        fh.flush()
        self._fh = fh
        self._fd = fh.fileno()
        self._base = fh.tell()          # file offset where the buffer goes
        self._buf = bytearray()
        self.final = False

    def tell(self) -> int:
        return self._base + len(self._buf)

    def write(self, data) -> int:
        self._buf += data
        return len(data)

    def mark(self, pos: int) -> None:
        """Continue writing at offset ``pos`` (the start of the summary just committed)."""
        self._base, self._buf = pos, bytearray()

    def close(self) -> None:
        view, off = memoryview(self._buf), self._base
        while view:
            n = os.pwrite(self._fd, view, off)
            view, off = view[n:], off + n
        os.ftruncate(self._fd, off)
        self._base, self._buf = off, bytearray()
        if self.final:
            self._fh.close()


class BagWriter:
    """rosbag2 (MCAP, version 9) bag writer with periodic crash-safe checkpoints. No rclpy.

    Args:
        path: bag directory to create (must not exist).
        topics: the topics (connections) of the bag; all are registered before the first message.
        checkpoint_period_s: wall-clock period (s) of :meth:`maybe_checkpoint`; <= 0 disables
            automatic checkpoints (then only :meth:`checkpoint` and :meth:`close` write a summary).

    Use as a context manager or call :meth:`open` / :meth:`close`. ``write(topic, t_ns, cdr)``
    takes the serialized CDR bytes of a message and its log time in ns.
    """

    def __init__(self, path: str | Path, topics: Iterable[TopicSpec], checkpoint_period_s: float = 0.5):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.topics = tuple(topics)
        self.checkpoint_period_s = float(checkpoint_period_s)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        for t in self.topics:
            if t.msgtype not in self.typestore.types:
                raise ValueError(f"topic {t.name}: message type {t.msgtype!r} is not in the Jazzy type store")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._conns: dict = {}
        self._file: _CheckpointFile | None = None
        self._last_checkpoint = 0.0
        self.n_checkpoints = 0
        self.closed = False
        #: Messages per topic that never reached the recorder (see :class:`Recorder`).
        self.lost: dict[str, int] = {}

    # -- lifecycle -------------------------------------------------------------------------------
    def open(self) -> "BagWriter":
        """Create the bag directory, register every connection and write a first checkpoint."""
        w = self._writer
        w.open()
        storage = w.storage
        self._file = _CheckpointFile(storage.bio)
        storage.bio = self._file
        for t in self.topics:
            self._conns[t.name] = w.add_connection(t.name, t.msgtype, typestore=self.typestore,
                                                   offered_qos_profiles=[_bag_qos(t.qos)])
        w.set_custom_data("dualarm.recorder", "dualarm-record (rosbags MCAP writer with checkpoints)")
        self.checkpoint()  # an empty but valid bag exists from the start
        return self

    def __enter__(self) -> "BagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message of ``topic`` with log time ``t_ns`` (ns)."""
        self._writer.write(self._conns[topic], int(t_ns), data)

    def maybe_checkpoint(self, now: float | None = None) -> bool:
        """Checkpoint if ``checkpoint_period_s`` of wall time passed since the last one."""
        if self.checkpoint_period_s <= 0 or self.closed:
            return False
        now = time.monotonic() if now is None else now
        if now - self._last_checkpoint < self.checkpoint_period_s:
            return False
        self.checkpoint()
        return True

    def checkpoint(self) -> None:
        """Make the bag on disk complete now: chunk, summary, footer, flushed; metadata.yaml rewritten."""
        w = self._writer
        storage = w.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        pos = self._file.tell()
        self._set_lost()
        w.close()              # writes summary + footer (our file only flushes) and metadata.yaml
        w.storage = storage    # Writer.close forgets its storage; keep writing into the same file
        self._file.mark(pos)   # the next checkpoint writes over the summary just written
        self._last_checkpoint = time.monotonic()
        self.n_checkpoints += 1

    def close(self) -> None:
        """Write the final summary and metadata.yaml and close the file (idempotent)."""
        if self.closed or self._file is None:
            return
        self._file.final = True
        self._set_lost()
        self._writer.close()
        self.closed = True

    def _set_lost(self) -> None:
        self._writer.set_custom_data(LOST_KEY, json.dumps(self.lost, sort_keys=True))

    # -- counters --------------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {name: self._writer.counts[c.id] for name, c in self._conns.items()}

    @property
    def message_count(self) -> int:
        return sum(self._writer.counts.values())

    @property
    def mcap_path(self) -> Path:
        return self.path / f"{self.path.name}.mcap"


def bag_counts(bag: str | Path) -> dict[str, int]:
    """Messages per topic that the bag on disk holds now (from its ``metadata.yaml``, rewritten at
    every checkpoint); {} while the bag does not exist yet."""
    import yaml

    meta = Path(bag) / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    except (FileNotFoundError, TypeError, KeyError):
        return {}
    return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in info["topics_with_message_count"]}


def bag_lost(bag: str | Path) -> dict[str, int] | None:
    """Messages per topic that never reached the recorder of ``bag`` (from its ``metadata.yaml``):
    {} when none were lost; None when the bag keeps no such record (not written by dualarm-record)."""
    import yaml

    try:
        info = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        text = (info.get("custom_data") or {}).get(LOST_KEY)
        return None if text is None else {str(t): int(n) for t, n in json.loads(text).items()}
    except (OSError, TypeError, KeyError, ValueError, AttributeError):
        return None


def wait_for_counts(bag: str | Path, want: dict[str, int], timeout_s: float = 10.0, poll_s: float = 0.1) -> dict[str, int]:
    """Wait until the bag on disk holds at least ``want[topic]`` messages of every topic, or
    ``timeout_s`` passed; returns the last counts. For a supervisor: call it after the run finished
    and before stopping the publishers, so that samples the recorder gets late (reliable DDS
    repairs lost samples after a heartbeat period) are not lost with their writers."""
    deadline = time.monotonic() + timeout_s
    while True:
        counts = bag_counts(bag)
        if all(counts.get(t, 0) >= n for t, n in want.items()) or time.monotonic() >= deadline:
            return counts
        time.sleep(poll_s)


# ---- the node --------------------------------------------------------------------------------------

def subscription_qos(kind: str):
    """rclpy QoS of the recorder's subscription for a topic of QoS ``kind``: the reliability and
    durability of the publishers' profile (:mod:`dualarm_msgs_util.qos`), a history of
    :data:`SUBSCRIPTION_DEPTH` so that bursts wait in the reader's queue while the writer checkpoints."""
    from rclpy.qos import HistoryPolicy, QoSProfile

    from dualarm_msgs_util import qos

    ref = {QOS_CLOCK: qos.CLOCK_QOS, QOS_EVENTS: qos.EVENTS_QOS}.get(kind, qos.DATA_QOS)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(SUBSCRIPTION_DEPTH, ref.depth),
                      reliability=ref.reliability, durability=ref.durability)


def _msg_class(msgtype: str):
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class Recorder:
    """The recorder node: subscriptions (raw CDR) to every topic of ``bag``, taken by :meth:`take_all`.

    Not on an executor: :meth:`take_all` takes each queued message together with its message info,
    whose ``publication_sequence_number`` (consecutive per writer) shows a message that never
    reached the recorder -- a reliable keep-last queue overflows silently when the recorder falls
    a whole queue behind. Such gaps are counted per topic in ``bag.lost`` (for topics with one
    reliable publisher; best-effort ``/clock`` may drop by design) and logged.

    Log time: the last ``/clock`` taken (sim time) with ``use_sim_time``, else wall time (ns).
    The caller owns ``rclpy.init``; call :meth:`take_all` and ``bag.maybe_checkpoint()`` in a loop.
    """

    def __init__(self, bag: BagWriter, node_name: str = NODE_NAME, **node_kwargs):
        from rclpy.node import Node

        self.node = node = Node(node_name, **node_kwargs)
        self.bag = bag
        self.sim = bool(node.get_parameter("use_sim_time").value)
        self.clock_ns = 0                    # sim time: 0 until the first /clock, as ROS time is
        noop = lambda _m: None  # noqa: E731 - never called: messages are taken in take_all()
        topics = sorted(bag.topics, key=lambda t: t.name != names.CLOCK_TOPIC)   # /clock first
        self.subs = [(t, node.create_subscription(_msg_class(t.msgtype), t.name, noop, subscription_qos(t.qos),
                                                  raw=True), True) for t in topics]
        if self.sim and all(t.name != names.CLOCK_TOPIC for t in topics):   # the log time needs it
            t = TopicSpec(names.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", QOS_CLOCK)
            self.subs.insert(0, (t, node.create_subscription(_msg_class(t.msgtype), t.name, noop,
                                                             subscription_qos(t.qos), raw=True), False))
        self._last_seq: dict[str, int] = {}
        from dualarm_msgs_util.conversions import MessageError, parse_clock_raw   # rclpy messages: not at module level
        self._parse_clock, self._cdr_error = parse_clock_raw, MessageError

    def now_ns(self) -> int:
        return self.clock_ns if self.sim else time.time_ns()

    def take_all(self) -> int:
        """Take and write every message waiting in the subscriptions; returns how many."""
        n = 0
        write = self.bag.write
        for spec, sub, record in self.subs:
            is_clock = spec.name == names.CLOCK_TOPIC
            with sub.handle:
                while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
                    raw, info = got
                    if is_clock and self.sim:
                        try:
                            self.clock_ns = max(self.clock_ns, self._parse_clock(raw))
                        except self._cdr_error:
                            pass
                    if record:
                        write(spec.name, self.now_ns(), raw)
                        if spec.qos != QOS_CLOCK:
                            self._check_sequence(spec.name, sub, info.get("publication_sequence_number"))
                    n += 1
        return n

    def _check_sequence(self, topic: str, sub, seq: int | None) -> None:
        if seq is None:
            return
        last = self._last_seq.get(topic)
        self._last_seq[topic] = seq
        # first message (a late joiner misses the volatile past, not a loss) or a new writer (restart)
        if last is None or seq <= last + 1:
            return
        if sub.get_publisher_count() != 1:   # several writers: their numbers interleave
            return
        missed = seq - last - 1
        first = topic not in self.bag.lost
        self.bag.lost[topic] = self.bag.lost.get(topic, 0) + missed
        if first:
            self.node.get_logger().warning(
                f"{topic}: {missed} messages never reached the recorder (publication sequence "
                f"{last} -> {seq}): its queue overflowed; the bag lacks them")

    def destroy(self) -> None:
        self.node.destroy_node()


def drain(rec: Recorder, stop: dict, idle_s: float = 0.2, max_s: float = 5.0) -> int:
    """After a stop signal, take what already waits in the subscriptions' queues: until no
    message came for ``idle_s`` or ``max_s`` passed or a second signal arrives; returns the number
    of messages taken. (A graph stopped together with the recorder leaves samples the DDS layer has
    delivered but the recorder has not taken yet.)"""
    t0 = last = time.monotonic()
    total = 0
    while stop.get("count", 1) < 2:
        got = rec.take_all()
        now = time.monotonic()
        if got:
            total, last = total + got, now
        elif now - last >= idle_s or now - t0 >= max_s:
            break
        else:
            time.sleep(POLL_S)
        rec.bag.maybe_checkpoint()
    return total


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="dualarm-record", description=__doc__.split("\n\n")[0],
                                epilog="ROS arguments go after --ros-args (e.g. -p use_sim_time:=true, "
                                       "--params-file FILE). Stop with Ctrl-C / SIGINT / SIGTERM.")
    p.add_argument("--out", required=True, type=Path, help="bag directory to create (must not exist)")
    p.add_argument("--topics", nargs="*", default=None,
                   help="topics to record (default: every topic of the graph); other topics as NAME:pkg/msg/Type")
    p.add_argument("--checkpoint-period-s", type=float, default=0.5,
                   help="wall-clock period of crash-safe checkpoints (s); a SIGKILL loses at most this much")
    p.add_argument("--drain-idle-s", type=float, default=0.2,
                   help="after SIGINT/SIGTERM keep taking queued messages until none came for this long (s)")
    p.add_argument("--drain-max-s", type=float, default=5.0,
                   help="longest drain after a stop signal (s); a second signal stops at once")
    p.add_argument("--duration-s", type=float, default=None,
                   help="stop by itself after this wall-clock time (s)")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    args_all = list(sys.argv if argv is None else ["dualarm-record", *argv])
    args = parse_args(remove_ros_args(args_all)[1:])
    try:
        topics = select_topics(args.topics)
    except ValueError as exc:
        print(f"dualarm-record: {exc}", file=sys.stderr)
        return 2
    if args.out.exists():
        print(f"dualarm-record: {args.out} exists already; not overwriting", file=sys.stderr)
        return 2

    stop = {"signal": None, "count": 0}

    def on_signal(signum, _frame):
        stop["signal"] = signum
        stop["count"] += 1

    # Our own handlers: the loop below notices the flag within one spin timeout and closes the bag.
    rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, on_signal)
    from dualarm_msgs_util.runtime import install_stack_dump
    install_stack_dump()

    bag = BagWriter(args.out, topics, checkpoint_period_s=args.checkpoint_period_s)
    rec = None
    t0 = time.monotonic()
    try:
        bag.open()
        rec = Recorder(bag)
        print(f"dualarm-record: recording {len(topics)} topics to {args.out} "
              f"(log time: {'sim' if rec.sim else 'wall'} time)", flush=True)
        deadline = math.inf if args.duration_s is None else t0 + args.duration_s
        while stop["signal"] is None and rclpy.ok() and time.monotonic() < deadline:
            if not rec.take_all():
                time.sleep(POLL_S)
            bag.maybe_checkpoint()
        if stop["signal"] is not None:
            n_drained = drain(rec, stop, idle_s=args.drain_idle_s, max_s=args.drain_max_s)
            if n_drained:
                print(f"dualarm-record: took {n_drained} queued messages after the stop signal", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        bag.close()
        if rec is not None:
            rec.destroy()
        if rclpy.ok():
            rclpy.shutdown()
    wall = time.monotonic() - t0
    counts = bag.counts
    print(f"dualarm-record: wrote {bag.message_count} messages on {sum(1 for c in counts.values() if c)} topics "
          f"in {wall:.1f} s to {args.out}", flush=True)
    if bag.lost:
        print(f"dualarm-record: warning: {sum(bag.lost.values())} messages never reached the recorder: "
              + ", ".join(f"{t} {n}" for t, n in bag.lost.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
