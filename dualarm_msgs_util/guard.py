"""Only the graph's own publishers: a node takes messages from the writers of its run, no others.

A second run on the same ROS_DOMAIN_ID, or anyone with ``ros2 topic pub``, can publish well-formed
messages on the graph's topics. The :class:`PublisherGuard` of a node knows, per subscribed topic,
which nodes of the graph publish it (the orchestrator's graph file, :data:`GRAPH_FILE_ENV`):

1. **Sealing.** Before sim time starts it watches the graph (``get_publishers_info_by_topic``)
   until every subscribed topic has exactly its expected publishers, one each, matched; then it
   keeps their endpoint GIDs ("sealed") and says so on ``/diagnostics`` (the collector starts the
   run only once every node is sealed). A publisher that is not expected, or a second one of an
   expected name (a second graph on the domain), makes the node fail at once.
2. **Admission.** A message is taken only if the node is sealed and its subscription has no more
   matched publishers than sealed ones (:meth:`PublisherGuard.admit`, one ``get_publisher_count``
   per message): rmw's message info carries no publisher GID in this rclpy (7.1.5), so the matched
   count is what tells. Checked: in 640 of 640 foreign messages the count had already risen when
   the callback ran.
3. **Detection.** A rise of the matched count, a ``matched`` event whose total count grew (a
   writer that matched and left between two checks), or a refused message makes
   :meth:`PublisherGuard.check` look at the endpoint GIDs and fail the node, naming the foreign
   node, its GID and the topic. A writer gone before discovery could name it still fails the run
   (after :data:`NAME_WAIT_S`); one still matched but not named fails it after
   :data:`UNNAMED_WAIT_S`.

Without the graph file (a node started by hand, the hardware swap) there is no guard.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

from .names import resolve

__all__ = [
    "GRAPH_FILE_ENV",
    "NAME_WAIT_S",
    "UNNAMED_WAIT_S",
    "PublisherGuard",
    "load_graph_publishers",
]

#: Environment variable naming the JSON file {topic: [publisher node names]} of the run's graph.
GRAPH_FILE_ENV = "DUALARM_GRAPH_FILE"
#: The node name rmw reports for a writer whose node is not known yet.
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
#: Wall time (s) a refused message or an extra matched publisher may stay unnamed before the run
# fails.
NAME_WAIT_S = 1.0
#: The same wait while the foreign writer is still matched (it has not left): on a loaded machine
# rmw's graph can lag the match by more than a second (seen at a load of 10 on 2 cores: three
# nodes failed "left before discovery could name it" with the intruder alive); the run still
# fails well within the plant's lockstep timeout.
UNNAMED_WAIT_S = 5.0


def load_graph_publishers(path: str | Path | None = None) -> dict[str, list[str]] | None:
    """{topic: [node names]} from ``path`` (default: the file :data:`GRAPH_FILE_ENV` names), or
    None."""
    path = path or os.environ.get(GRAPH_FILE_ENV)
    if not path:
        return None
    return {
        str(t): [str(n) for n in names] for t, names in json.loads(Path(path).read_text()).items()
    }


def _fmt_node(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}"


def _fmt_gid(gid: bytes) -> str:
    return ".".join(f"{b:02x}" for b in gid[:16])


class PublisherGuard:
    """The publishers ``node`` takes messages from. ``expected``: {fully qualified topic:
    [publisher
    node names]} of the whole graph; only the topics :meth:`watch`-ed are guarded. Methods take a
    topic as the node names it (relative names resolve in the node's namespace)."""

    def __init__(self, node, expected: Mapping[str, Sequence[str]]):
        self.node = node
        self.expected = {t: list(v) for t, v in expected.items()}
        self.subs: dict[str, object] = {}
        self.gids: dict[str, frozenset] = {}
        self.sealed = False
        self.failure: str | None = None
        self.refused: dict[str, int] = {}
        self._total: dict[str, int] = {}
        self._base_total: dict[str, int] = {}
        self._suspect: dict[str, float] = {}  # topic -> since when something foreign is unnamed
        self._keys: dict[str, str] = {}
        #: What sealing still waits for (for /diagnostics and the collector's connect timeout).
        self.waiting = ""

    def key(self, topic: str) -> str:
        """``topic`` fully qualified in the node's namespace (memoized: :meth:`admit` asks once per
        message, and resolving was 6 % of the composed lockstep loop in a py-spy profile)."""
        k = self._keys.get(topic)
        if k is None:
            k = self._keys[topic] = resolve(topic, self.node.get_namespace())
        return k

    def guards(self, topic: str) -> bool:
        return self.key(topic) in self.expected

    def watch(self, topic: str, sub) -> None:
        """Guard subscription ``sub`` of ``topic``."""
        self.subs[self.key(topic)] = sub

    def event_callbacks(self, topic: str):
        """``event_callbacks`` for the subscription of ``topic``: its ``matched`` events."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        topic = self.key(topic)

        def matched(info, topic=topic):
            self._total[topic] = max(self._total.get(topic, 0), int(info.total_count))

        return SubscriptionEventCallbacks(matched=matched)

    # -- per message -----------------------------------------------------------------------------
    def admit(self, topic: str, sub, unsealed_ok: bool = False) -> bool:
        """May a message now taken from ``sub`` be used? (False: refused, counted, and the run
        fails.)
        unsealed_ok: take messages before sealing too (the recorder: nothing but diagnostics flows
        before the start, and it must not miss them)."""
        topic = self.key(topic)
        if self.failure is None and (
            self.sealed
            and sub.get_publisher_count() <= len(self.gids[topic])
            or not self.sealed
            and unsealed_ok
        ):
            return True
        self.refused[topic] = self.refused.get(topic, 0) + 1
        if self.sealed or self.failure is not None:
            self._suspect.setdefault(topic, time.monotonic())
        return False

    # -- the periodic check -----------------------------------------------------------------------
    def _publishers(self, sub) -> list[tuple[bytes, str, str]]:
        return [
            (bytes(i.endpoint_gid), i.node_namespace, i.node_name)
            for i in self.node.get_publishers_info_by_topic(sub.topic_name)
        ]

    def _fail(self, message: str) -> str:
        if self.failure is None:
            self.failure = message
        return self.failure

    def check(self) -> str | None:
        """Seal (before the start) or look for foreign publishers; the failure message, if any."""
        if self.failure is not None:
            return self.failure
        ns = self.node.get_namespace()
        if not self.sealed:
            ready = True
            waiting = []
            for topic, sub in self.subs.items():
                pubs = self._publishers(sub)
                want = self.expected[topic]
                seen: dict[str, int] = {}
                for gid, pns, name in pubs:
                    if name == UNKNOWN_NAME:  # discovery has the writer but not yet its node
                        ready = False
                        waiting.append(f"{topic}: a publisher whose node is not named yet")
                        continue
                    key = _fmt_node(pns, name)
                    seen[key] = seen.get(key, 0) + 1
                    if pns != ns or name not in want:
                        return self._fail(
                            f"foreign publisher node '{key}' (gid {_fmt_gid(gid)}) "
                            f"on topic {topic}: not part of this run's graph"
                        )
                    if seen[key] > 1:
                        return self._fail(
                            f"foreign publisher node '{key}' on topic {topic}: two publishers of "
                            "that name (a second graph on this ROS domain?)"
                        )
                matched = sub.get_publisher_count()
                if len(pubs) != len(want) or matched != len(want):
                    ready = False
                    waiting.append(
                        f"{topic}: publishers {sorted(seen)} in the graph, {matched} matched, "
                        f"expected {sorted(want)}"
                    )
            self.waiting = "; ".join(waiting)
            if ready:
                self.gids = {
                    t: frozenset(g for g, _, _ in self._publishers(s))
                    for t, s in self.subs.items()
                }
                if all(len(self.gids[t]) == len(self.expected[t]) for t in self.subs):
                    self.sealed = True
                    self._base_total = dict(self._total)
            return None
        now = time.monotonic()
        for topic, sub in self.subs.items():
            extra = sub.get_publisher_count() > len(self.gids[topic])
            grew = self._total.get(topic, 0) > self._base_total.get(topic, 0)
            if not (extra or grew or topic in self._suspect):
                continue
            foreign = [
                (g, pns, name)
                for g, pns, name in self._publishers(sub)
                if g not in self.gids[topic]
            ]
            named = [f for f in foreign if f[2] != UNKNOWN_NAME]
            wait_s = UNNAMED_WAIT_S if extra else NAME_WAIT_S
            if foreign and not named and now - self._suspect.setdefault(topic, now) < wait_s:
                continue  # give discovery a moment to name it
            if foreign:
                g, pns, name = (named or foreign)[0]
                return self._fail(
                    f"foreign publisher node '{_fmt_node(pns, name)}' (gid {_fmt_gid(g)}) "
                    f"on topic {topic}: not part of this run's graph"
                    + (
                        f"; {self.refused[topic]} of its messages refused"
                        if self.refused.get(topic)
                        else ""
                    )
                )
            if extra or topic in self._suspect:
                t0 = self._suspect.setdefault(topic, now)
                if now - t0 >= wait_s:
                    return self._fail(
                        f"a publisher that is not part of this run's graph on topic {topic} "
                        f"({self.refused.get(topic, 0)} messages refused); "
                        + (
                            f"discovery did not name it within {wait_s:g} s"
                            if extra
                            else "it left before discovery could name it"
                        )
                    )
            elif grew:
                # Matched and gone between two checks, nothing refused: our own writer rematched
                # (e.g. after a pause longer than its lease) or a foreign one that sent nothing.
                self._base_total[topic] = self._total[topic]
        return None

    def status(self) -> dict:
        """For ``/diagnostics``: sealed, failure, refused messages per topic."""
        return {
            "sealed": self.sealed,
            "waiting": "" if self.sealed else self.waiting,
            "foreign": self.failure or "",
            "refused_foreign": dict(self.refused),
        }


def guarded(
    guard: PublisherGuard | None,
    topic: str,
    callback: Callable,
    on_refused: Callable[[str], None],
    unsealed_ok: bool = False,
):
    """``callback`` behind ``guard``'s :meth:`PublisherGuard.admit` (the subscription is bound
    later
    with :meth:`PublisherGuard.watch`)."""
    if guard is None or not guard.guards(topic):
        return callback

    key = guard.key(topic)

    def cb(msg):
        sub = guard.subs.get(key)
        if sub is not None and guard.admit(topic, sub, unsealed_ok):
            callback(msg)
        else:
            on_refused(topic)

    return cb
