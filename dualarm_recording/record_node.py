"""``dualarm-record``: record the topics of the dualarm graph into a rosbag2 bag in MCAP storage.

The recorder node takes every message of the graph's topics with its message info and writes its
raw CDR bytes, unchanged, into a :class:`dualarm_recording.bag.BagWriter` (the rclpy-free core:
format, crash safety and the lost-message count are described there).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import Sequence

from dualarm_msgs_util import names

from .bag import (
    NODE_NAME,
    POLL_S,
    QOS_CLOCK,
    QOS_EVENTS,
    SUBSCRIPTION_DEPTH,
    BagWriter,
    TopicSpec,
    select_topics,
)


def subscription_qos(kind: str):
    """rclpy QoS of the recorder's subscription for a topic of QoS ``kind``: the reliability and
    durability of the publishers' profile (:mod:`dualarm_msgs_util.qos`), a history of
    :data:`SUBSCRIPTION_DEPTH` so that bursts wait in the reader's queue while the writer
    checkpoints."""
    from rclpy.qos import HistoryPolicy, QoSProfile

    from dualarm_msgs_util import qos

    ref = {QOS_CLOCK: qos.CLOCK_QOS, QOS_EVENTS: qos.EVENTS_QOS}.get(kind, qos.DATA_QOS)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(SUBSCRIPTION_DEPTH, ref.depth),
        reliability=ref.reliability,
        durability=ref.durability,
    )


def _msg_class(msgtype: str):
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class Recorder:
    """The recorder node: subscriptions (raw CDR) to every topic of ``bag``, taken by
    :meth:`take_all`.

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
        self.clock_ns = 0  # sim time: 0 until the first /clock, as ROS time is
        noop = lambda _m: None  # noqa: E731 - never called: messages are taken in take_all()
        topics = sorted(bag.topics, key=lambda t: t.name != names.CLOCK_TOPIC)  # /clock first
        self.subs = [
            (
                t,
                node.create_subscription(
                    _msg_class(t.msgtype), t.name, noop, subscription_qos(t.qos), raw=True
                ),
                True,
            )
            for t in topics
        ]
        if self.sim and all(t.name != names.CLOCK_TOPIC for t in topics):  # the log time needs it
            t = TopicSpec(names.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", QOS_CLOCK)
            self.subs.insert(
                0,
                (
                    t,
                    node.create_subscription(
                        _msg_class(t.msgtype), t.name, noop, subscription_qos(t.qos), raw=True
                    ),
                    False,
                ),
            )
        self._last_seq: dict[str, int] = {}
        # Started by dualarm-run: only the graph's own publishers get into the bag.
        from dualarm_msgs_util.guard import PublisherGuard, load_graph_publishers

        pubs = load_graph_publishers()
        self.guard = PublisherGuard(node, pubs) if pubs is not None else None
        for spec, sub, _record in self.subs:
            if self.guard is not None and self.guard.guards(spec.name):
                self.guard.watch(spec.name, sub)
        from dualarm_msgs_util.conversions import (
            MessageError,
            parse_clock_raw,
        )  # rclpy messages: not at module level

        self._parse_clock, self._cdr_error = parse_clock_raw, MessageError

    def now_ns(self) -> int:
        return self.clock_ns if self.sim else time.time_ns()

    def take_all(self) -> int:
        """Take and write every message waiting in the subscriptions; returns how many."""
        n = 0
        write = self.bag.write
        g = self.guard
        for spec, sub, record in self.subs:
            is_clock = spec.name == names.CLOCK_TOPIC
            check = g is not None and g.guards(spec.name)
            with sub.handle:
                while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
                    raw, info = got
                    # before sealing only the graph's diagnostics flow; after it, nothing foreign
                    if check and not g.admit(spec.name, sub, unsealed_ok=True):
                        continue  # not recorded; the guard's check fails the recorder
                    if is_clock and self.sim:
                        try:
                            self.clock_ns = max(self.clock_ns, self._parse_clock(raw))
                        except self._cdr_error:
                            pass
                    if record:
                        write(spec.name, self.now_ns(), raw)
                        if spec.qos != QOS_CLOCK:
                            self._check_sequence(
                                spec.name, sub, info.get("publication_sequence_number")
                            )
                    n += 1
        return n

    def _check_sequence(self, topic: str, sub, seq: int | None) -> None:
        if seq is None:
            return
        last = self._last_seq.get(topic)
        self._last_seq[topic] = seq
        # first message (a late joiner misses the volatile past, not a loss) or a new writer
        # (restart)
        if last is None or seq <= last + 1:
            return
        if sub.get_publisher_count() != 1:  # several writers: their numbers interleave
            return
        missed = seq - last - 1
        first = topic not in self.bag.lost
        self.bag.lost[topic] = self.bag.lost.get(topic, 0) + missed
        if first:
            self.node.get_logger().warning(
                f"{topic}: {missed} messages never reached the recorder (publication sequence "
                f"{last} -> {seq}): its queue overflowed; the bag lacks them"
            )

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
    p = argparse.ArgumentParser(
        prog="dualarm-record",
        description=__doc__.split("\n\n")[0],
        epilog="ROS arguments go after --ros-args (e.g. -p use_sim_time:=true, "
        "--params-file FILE). Stop with Ctrl-C / SIGINT / SIGTERM.",
    )
    p.add_argument(
        "--out", required=True, type=Path, help="bag directory to create (must not exist)"
    )
    p.add_argument(
        "--topics",
        nargs="*",
        default=None,
        help="topics to record (default: every topic of the graph); other topics as "
        "NAME:pkg/msg/Type",
    )
    p.add_argument(
        "--namespace",
        default="/",
        help="namespace the graph's relative topic names resolve in (default /); the bag holds "
        "the fully qualified names",
    )
    p.add_argument(
        "--checkpoint-period-s",
        type=float,
        default=0.5,
        help="wall-clock period of crash-safe checkpoints (s); a SIGKILL loses at most this much",
    )
    p.add_argument(
        "--drain-idle-s",
        type=float,
        default=0.2,
        help="after SIGINT/SIGTERM keep taking queued messages until none came for this long (s)",
    )
    p.add_argument(
        "--drain-max-s",
        type=float,
        default=5.0,
        help="longest drain after a stop signal (s); a second signal stops at once",
    )
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="stop by itself after this wall-clock time (s)",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    args_all = list(sys.argv if argv is None else ["dualarm-record", *argv])
    args = parse_args(remove_ros_args(args_all)[1:])
    try:
        topics = select_topics(args.topics, args.namespace)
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
    from dualarm_msgs_util import lifeline
    from dualarm_msgs_util.runtime import install_stack_dump

    install_stack_dump()
    # Started by dualarm-run: when it dies (SIGKILL included), SIGTERM closes the bag, then
    # SIGKILL.
    lifeline.install(signal.SIGTERM)

    bag = BagWriter(args.out, topics, checkpoint_period_s=args.checkpoint_period_s)
    rec = None
    code = 0
    t0 = time.monotonic()
    try:
        bag.open()
        rec = Recorder(bag)
        print(
            f"dualarm-record: recording {len(topics)} topics to {args.out} "
            f"(log time: {'sim' if rec.sim else 'wall'} time)",
            flush=True,
        )
        deadline = math.inf if args.duration_s is None else t0 + args.duration_s
        next_check = 0.0
        while stop["signal"] is None and rclpy.ok() and time.monotonic() < deadline:
            if not rec.take_all():
                time.sleep(POLL_S)
            bag.maybe_checkpoint()
            if rec.guard is not None and time.monotonic() >= next_check:
                next_check = time.monotonic() + 0.05
                failure = rec.guard.check()
                if failure is not None:
                    print(f"dualarm-record: error: {failure}", file=sys.stderr, flush=True)
                    code = 1
                    break
        if stop["signal"] is not None:
            n_drained = drain(rec, stop, idle_s=args.drain_idle_s, max_s=args.drain_max_s)
            if n_drained:
                print(
                    f"dualarm-record: took {n_drained} queued messages after the stop signal",
                    flush=True,
                )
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
    print(
        f"dualarm-record: wrote {bag.message_count} messages on "
        f"{sum(1 for c in counts.values() if c)} "
        f"topics "
        f"in {wall:.1f} s to {args.out}",
        flush=True,
    )
    if bag.lost:
        print(
            f"dualarm-record: warning: {sum(bag.lost.values())} messages never reached the "
            f"recorder: " + ", ".join(f"{t} {n}" for t, n in bag.lost.items()),
            flush=True,
        )
    return code


if __name__ == "__main__":
    sys.exit(main())
