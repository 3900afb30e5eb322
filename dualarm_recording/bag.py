"""The bag core of ``dualarm-record``: rosbag2 bags in MCAP storage, written and queried. No rclpy.

The bag is what Jazzy's ``ros2 bag record`` writes: a directory ``BAGDIR/`` holding
``metadata.yaml``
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

This module imports without rclpy (the orchestrator and the report use it); the node that feeds
a :class:`BagWriter` is :class:`dualarm_recording.record_node.Recorder`.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

from dualarm_msgs_util import names
from dualarm_msgs_util.names import JOINT_NAMES

NODE_NAME = "recorder"

#: QoS kinds of the graph (docs/architecture.md, "ROS graph").
QOS_STATE = "state"  # reliable, volatile
QOS_CLOCK = "clock"  # best effort, volatile
QOS_EVENTS = "events"  # reliable, transient local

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


#: Graph topics the recorder leaves out: plumbing, not data (``collector/progress``, a keep-last-1
#: count the plant paces itself by; recorded, its overwritten samples would read as lost messages).
NOT_RECORDED = (names.COLLECTOR_PROGRESS_TOPIC,)


def graph_topics(namespace: str = "/") -> tuple[TopicSpec, ...]:
    """Every topic of the dualarm graph (docs/architecture.md "ROS graph", names from
    :mod:`dualarm_msgs_util.names`) but :data:`NOT_RECORDED`, in table order, plus the plant's
    start trigger and /diagnostics;
    fully qualified in ``namespace`` (the bag's topic names)."""
    js, fma = "sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray"
    topics = [
        TopicSpec(names.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", QOS_CLOCK),
        TopicSpec(names.JOINT_STATES_TOPIC, js),
        TopicSpec(names.REFERENCE_TOPIC, js),
    ]
    for j in JOINT_NAMES:
        topics.append(TopicSpec(names.command_topic(j), js))
        topics.append(TopicSpec(names.terms_topic(j), fma))
    topics += [
        TopicSpec(names.DISTURBANCE_TORQUES_TOPIC, js),
        TopicSpec(names.DISTURBANCE_COMPONENTS_TOPIC, fma),
        TopicSpec(names.INTERACTION_TOPIC, fma),
        TopicSpec(names.ARM1_TIP_WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped"),
        TopicSpec(names.ARM2_TIP_WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped"),
        TopicSpec(names.EVENTS_TOPIC, "std_msgs/msg/String", QOS_EVENTS),
        TopicSpec(names.EFFORT_COMMANDS_TOPIC, fma),
        TopicSpec(names.HARDWARE_JOINT_STATES_TOPIC, js),
        TopicSpec(names.START_TOPIC, "std_msgs/msg/Empty", QOS_EVENTS),
        TopicSpec(names.DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray"),
        TopicSpec(names.MARKERS_TOPIC, "visualization_msgs/msg/MarkerArray"),
        TopicSpec(names.GRIP_TORQUES_TOPIC, js),
        TopicSpec(names.GRIP_TERMS_TOPIC, fma),
    ]
    return tuple(TopicSpec(names.resolve(t.name, namespace), t.msgtype, t.qos) for t in topics)


def select_topics(names: Sequence[str] | None, namespace: str = "/") -> tuple[TopicSpec, ...]:
    """The :class:`TopicSpec` of each name in ``names`` (all graph topics when None or empty).

    A name of the graph (relative names resolve in ``namespace``) is looked up in
    :func:`graph_topics`; any other topic is given as ``NAME:pkg/msg/Type`` (reliable, volatile).
    ValueError on an unknown name.
    """
    from dualarm_msgs_util.names import resolve

    table = {t.name: t for t in graph_topics(namespace)}
    if not names:
        return tuple(table.values())
    out: list[TopicSpec] = []
    for n in names:
        if ":" in n:
            name, msgtype = n.split(":", 1)
            out.append(TopicSpec(name, msgtype))
        elif resolve(n, namespace) in table:
            out.append(table[resolve(n, namespace)])
        else:
            raise ValueError(
                f"unknown topic {n!r}: not in the dualarm graph; give it as NAME:pkg/msg/Type "
                f"or choose from {', '.join(table)}"
            )
    if len({t.name for t in out}) != len(out):
        raise ValueError(f"topic listed twice in {list(names)}")
    return tuple(out)


def _bag_qos(kind: str):
    """The rosbags ``Qos`` stored as ``offered_qos_profiles`` for a topic of QoS ``kind``."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    inf = QosTime(2147483647, 4294967295)  # rmw "infinite" duration as ros2 bag writes it
    rel = QosReliability.BEST_EFFORT if kind == QOS_CLOCK else QosReliability.RELIABLE
    dur = QosDurability.TRANSIENT_LOCAL if kind == QOS_EVENTS else QosDurability.VOLATILE
    depth = 1 if kind == QOS_CLOCK else 10
    return Qos(
        QosHistory.KEEP_LAST, depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False
    )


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
        self._base = fh.tell()  # file offset where the buffer goes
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

    def __init__(
        self, path: str | Path, topics: Iterable[TopicSpec], checkpoint_period_s: float = 0.5
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.topics = tuple(topics)
        self.checkpoint_period_s = float(checkpoint_period_s)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        for t in self.topics:
            if t.msgtype not in self.typestore.types:
                raise ValueError(
                    f"topic {t.name}: message type {t.msgtype!r} is not in the Jazzy type store"
                )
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
            self._conns[t.name] = w.add_connection(
                t.name, t.msgtype, typestore=self.typestore, offered_qos_profiles=[_bag_qos(t.qos)]
            )
        w.set_custom_data(
            "dualarm.recorder", "dualarm-record (rosbags MCAP writer with checkpoints)"
        )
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
        """Make the bag on disk complete now: chunk, summary, footer, flushed; metadata.yaml
        rewritten."""
        w = self._writer
        storage = w.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        pos = self._file.tell()
        self._set_lost()
        w.close()  # writes summary + footer (our file only flushes) and metadata.yaml
        w.storage = storage  # Writer.close forgets its storage; keep writing into the same file
        self._file.mark(pos)  # the next checkpoint writes over the summary just written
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

    from dualarm_msgs_util.params import SAFE_LOADER

    meta = Path(bag) / "metadata.yaml"
    try:
        info = yaml.load(meta.read_text(), Loader=SAFE_LOADER)["rosbag2_bagfile_information"]
    except (FileNotFoundError, TypeError, KeyError):
        return {}
    return {
        t["topic_metadata"]["name"]: int(t["message_count"])
        for t in info["topics_with_message_count"]
    }


def bag_lost(bag: str | Path) -> dict[str, int] | None:
    """Messages per topic that never reached the recorder of ``bag`` (from its ``metadata.yaml``):
    {} when none were lost; None when the bag keeps no such record (not written by
    dualarm-record)."""
    import yaml

    from dualarm_msgs_util.params import SAFE_LOADER

    try:
        info = yaml.load((Path(bag) / "metadata.yaml").read_text(), Loader=SAFE_LOADER)[
            "rosbag2_bagfile_information"
        ]
        text = (info.get("custom_data") or {}).get(LOST_KEY)
        return None if text is None else {str(t): int(n) for t, n in json.loads(text).items()}
    except (OSError, TypeError, KeyError, ValueError, AttributeError):
        return None


def wait_for_counts(
    bag: str | Path,
    want: dict[str, int],
    timeout_s: float = 10.0,
    poll_s: float = 0.1,
    stop: Callable[[], int] | None = None,
) -> dict[str, int]:
    """Wait until the bag on disk holds at least ``want[topic]`` messages of every topic, or
    ``timeout_s`` passed; returns the last counts. For a supervisor: call it after the run finished
    and before stopping the publishers, so that samples the recorder gets late (reliable DDS
    repairs lost samples after a heartbeat period) are not lost with their writers. ``stop()``
    true (a Ctrl-C counted) ends the wait at once."""
    deadline = time.monotonic() + timeout_s
    while True:
        counts = bag_counts(bag)
        if (
            all(counts.get(t, 0) >= n for t, n in want.items())
            or time.monotonic() >= deadline
            or (stop is not None and stop())
        ):
            return counts
        time.sleep(poll_s)
