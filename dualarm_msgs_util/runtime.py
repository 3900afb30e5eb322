"""What every dualarm node process shares: the node base class, the spin loop, signals, exit codes.

* :class:`GraphNode` declares the node's full schema (core + node-only parameters) from its own ROS
  arguments, validates it (``ros_params``), keeps the counters of rejected messages and publishes
  them on ``/diagnostics``. Nodes are purely callback driven (no blocking waits), so several of
  them
  can share one executor (``dualarm_bringup.composed``).
* :func:`run_nodes` spins nodes on one ``EventsExecutor`` with ``spin_once`` and a short timeout:
  a process blocked in ``EventsExecutor.spin()`` ignores SIGINT/SIGTERM (measured, ROS-NOTES), so
  the loop checks a flag set by our own handlers. On a signal, or when a node asks to stop, every
  publisher waits (bounded) until its reliable subscribers have acknowledged everything, then the
  nodes are destroyed and the context shut down.

Exit codes: 0 normal (also after SIGINT/SIGTERM), 2 bad parameters, 3 run-time failure of the run
(e.g. a lockstep timeout), 1 an unexpected exception (with its traceback).
"""

from __future__ import annotations

import copy
import ctypes
import faulthandler
import os
import signal
import sys
import time
from collections import Counter
from typing import Any, Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from . import lifeline
from .conversions import MessageError, diagnostic_msg
from .guard import PublisherGuard, guarded, load_graph_publishers
from .names import CLOCK_TOPIC, DIAGNOSTICS_TOPIC
from .params import (
    ParamError,
    ParamSpec,
    overrides_from_args,
    params_files_from_args,
    resolve_node_params,
)
from .qos import DIAGNOSTICS_QOS
from .ros_params import EXIT_BAD_PARAMS, declare_from_schema, fail, ros_args_of

_PARAM_TYPES = {
    "double": Parameter.Type.DOUBLE,
    "int": Parameter.Type.INTEGER,
    "bool": Parameter.Type.BOOL,
    "string": Parameter.Type.STRING,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "int_array": Parameter.Type.INTEGER_ARRAY,
    "bool_array": Parameter.Type.BOOL_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}

#: Wall time the clean-up of a node process may take before it is cut short (s).
CLEANUP_LIMIT_S = 4.0
#: Period (s, wall time) of the check of a node's writers' matched-subscriber counts.
MATCH_WATCH_S = 0.05
#: Period (s, wall time) of the publisher guard's check (sealing, foreign publishers).
GUARD_WATCH_S = 0.05

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_RUN_FAILED = 3


def node_name_from_args(ros_args: Sequence[str], default: str) -> str:
    """The node name a ``-r __node:=NAME`` (or ``--remap``) in ``ros_args`` gives, else
    ``default``."""
    args = list(ros_args)
    name = default
    for i, a in enumerate(args[:-1]):
        if a in ("-r", "--remap") and args[i + 1].startswith("__node:="):
            name = args[i + 1].split(":=", 1)[1]
    return name


def precheck(
    ros_args: Sequence[str], node_name: str, schema: Sequence[ParamSpec]
) -> dict[str, Any]:
    """Resolve the node's params files and ``-p`` overrides before rclpy reads them (ParamError
    naming file, key and value); returns ``{name: value}`` for every parameter of ``schema``."""
    known = {s.name for s in schema}
    own = {k: v for k, v in overrides_from_args(ros_args).items() if k in known}
    return resolve_node_params(params_files_from_args(ros_args), node_name, schema, own).values


def typed_parameters(schema: Sequence[ParamSpec], values: dict[str, Any]) -> list[Parameter]:
    """``values`` as rclpy Parameters of the schema's declared types (an empty list stays
    typed)."""
    return [
        Parameter(s.name, _PARAM_TYPES[s.kind], values[s.name]) for s in schema if s.name in values
    ]


class StateResponder:
    """Mixin of the nodes that answer each state s_k exactly once (the controllers, the
    disturbance, the grip controller): lockstep answers are idempotent by stamp. A state at or
    before the last one answered is never stepped again: seen again (the plant resends it) it gets
    the same answer (``reanswered``), an older one is counted as ``stale``. The node defines
    ``counts`` (with ``answered``, ``stale``, ``reanswered``) and ``_publish(k, *out)``."""

    last_k: int = -1  # the last state answered
    _last_out: tuple | None = None  # (k, *out) of that answer

    def answered_before(self, k: int) -> bool:
        """True when state ``k`` was answered already (answered again, or counted as stale)."""
        if k > self.last_k:
            return False
        if self._last_out is not None and k == self._last_out[0]:
            self.counts["reanswered"] += 1
            self._publish(*self._last_out)
        else:
            self.counts["stale"] += 1
        return True

    def answer(self, k: int, *out) -> None:
        """Answer state ``k``: publish ``out`` and keep it for a resend."""
        self.last_k = k
        self.counts["answered"] += 1
        self._last_out = (k, *out)
        self._publish(*self._last_out)


class GraphNode(Node):
    """Base of the graph's nodes. Subclasses set ``SCHEMA`` (their full parameter schema, defined
    in their own package's ``params``), ``ROLE`` and ``DEFAULT_NAME``.

    ``ros_args`` are this node's ROS arguments (``['--ros-args', '-r', '__node:=plant',
    '--params-file', F, ...]``); they are passed as the node's own ``cli_args``, so several nodes
    in
    one process can have different files and overrides.
    """

    SCHEMA: tuple[ParamSpec, ...] = ()
    ROLE = ""
    DEFAULT_NAME = ""

    def __init__(self, ros_args: Sequence[str] = (), *, context: Context | None = None):
        ros_args = list(ros_args)
        if ros_args and ros_args[0] != "--ros-args":
            ros_args = ["--ros-args"] + ros_args
        name = node_name_from_args(ros_args, self.DEFAULT_NAME)
        # Started by dualarm-run: messages only from the graph's own publishers (guard.py). Made
        # before rclpy's Node, whose TimeSource already subscribes (create_subscription below).
        pubs = load_graph_publishers()
        self.guard: PublisherGuard | None = (
            PublisherGuard(self, pubs) if pubs is not None else None
        )
        self.schema = type(self).SCHEMA
        resolved = precheck(ros_args, name, self.schema)
        # Our resolution (files in order, ``/**`` then the node's section, then ``-p``) is the one
        # the in-process engine uses; rcl orders sections by first appearance across files, so a
        # ``-p`` override loses against a node section that follows an earlier ``/**`` section.
        # Passing the resolved values as overrides makes the node see exactly what was checked.
        super().__init__(
            name,
            context=context,
            cli_args=ros_args or None,
            use_global_arguments=False,
            parameter_overrides=typed_parameters(self.schema, resolved),
        )
        self.values = declare_from_schema(self, self.schema, ros_args)
        #: Set by the node when its process should stop: (exit code, message).
        self.exit_request: tuple[int, str] | None = None
        #: Rejected messages by "topic: reason".
        self.rejected: Counter = Counter()
        self._resolved: dict[str, str] = {}
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._last_reject_log = 0.0
        self._ready_pubs: set = set()
        # publisher -> message copies waiting for its subscribers to match
        self._pending: dict = {}
        self._pending_t0: dict = {}  # publisher -> when its first message was queued (monotonic s)
        self._pending_timer = None
        self._wanted_t: dict = {}  # publisher -> when wanted() last asked the graph (monotonic s)
        # Our writers' matched-subscriber counts go out on /diagnostics whenever they change (until
        # the final diagnostics): how the orchestrator's collector knows, before sim time starts,
        # that every writer has matched every reader the run needs -- the graph it sees itself
        # does not tell what the writers of other processes have matched.
        self._matched_sent: dict | None = None
        self._final_sent = False
        self._match_watch = self.create_timer(
            MATCH_WATCH_S, self._watch_matches, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        if self.guard is not None:
            self._guard_timer = self.create_timer(
                GUARD_WATCH_S, self._watch_guard, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    # -- only the graph's own publishers -------------------------------------------------------
    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """rclpy's, behind the node's :class:`~dualarm_msgs_util.guard.PublisherGuard` when the
        process was started by dualarm-run (the graph file in its environment)."""
        g = getattr(self, "guard", None)
        # /clock: rclpy's TimeSource; no node uses ROS time for its numerics
        if g is None or topic == CLOCK_TOPIC or not g.guards(topic):
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        if kwargs.get("event_callbacks") is None:
            kwargs["event_callbacks"] = g.event_callbacks(topic)
        cb = guarded(g, topic, callback, self._refused)
        sub = super().create_subscription(msg_type, topic, cb, qos_profile, **kwargs)
        g.watch(topic, sub)
        return sub

    def _refused(self, topic: str) -> None:
        why = "not from a publisher of this run's graph"
        if not self.guard.sealed:
            why = "before the graph's publishers were sealed"
        self.reject(topic, MessageError("foreign", why))

    def _watch_guard(self) -> None:
        g = self.guard
        was = g.sealed
        failure = g.check()
        if failure is not None and self.exit_request is None:
            self.publish_diagnostics(message=failure, final=True)
            self.request_exit(EXIT_RUN_FAILED, failure)
        elif g.sealed != was:
            self.publish_diagnostics(message="sealed")

    # -- publishing before everything is matched
    # ------------------------------------------------------
    #: Wall time a first message waits for its subscribers to match before it is sent anyway (s).
    MATCH_WAIT_S = 2.0

    def _matched(self, pub) -> bool:
        # Discovery of a remote reader updates the graph and the writer's matching separately; a
        # volatile sample written in between is lost for that reader. So: every subscriber this
        # node sees must be matched (and at least one).
        return pub.get_subscription_count() >= max(1, self.count_subscribers(pub.topic_name))

    #: How long (s) :meth:`wanted` trusts a graph query that found no subscriber.
    WANTED_RECHECK_S = 0.05

    def wanted(self, pub) -> bool:
        """Does anyone subscribe to ``pub``? Matched subscribers, or (before the first send) one
        the graph shows that is still matching; the graph is asked at most every
        ``WANTED_RECHECK_S``. For topics published on demand (a message nobody reads is not
        built)."""
        if pub.get_subscription_count() > 0:
            return True
        if pub in self._ready_pubs or pub in self._pending:
            return pub in self._pending
        now = time.monotonic()
        checked = self._wanted_t.get(pub)
        if checked is not None and now - checked < self.WANTED_RECHECK_S:
            return False
        self._wanted_t[pub] = now
        return self.count_subscribers(pub.topic_name) > 0

    def send(self, pub, msg) -> None:
        """Publish ``msg`` once ``pub``'s subscribers are matched (checked until the first time
        they
        are, then never again); until then that publisher's messages are queued in order, copied.
        Each publisher waits for its own subscribers only: a topic nobody listens to (the terms
        without a recorder) does not hold back another (the commands)."""
        if pub in self._ready_pubs:
            pub.publish(msg)
            return
        queue = self._pending.get(pub)
        if queue is None and self._matched(pub):
            self._ready_pubs.add(pub)
            pub.publish(msg)
            return
        if queue is None:
            queue = self._pending[pub] = []
            self._pending_t0[pub] = time.monotonic()
        queue.append(copy.deepcopy(msg))
        if self._pending_timer is None:
            self._pending_timer = self.create_timer(
                0.001, self._flush_pending, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def _flush_pending(self) -> None:
        now = time.monotonic()
        for pub in list(self._pending):
            if not self._matched(pub):
                if now - self._pending_t0[pub] <= self.MATCH_WAIT_S:
                    continue
                if self.count_subscribers(pub.topic_name) > pub.get_subscription_count():
                    self.get_logger().warning(
                        f"{pub.topic_name}: {pub.get_subscription_count()} of "
                        f"{self.count_subscribers(pub.topic_name)} subscribers matched after "
                        f"{self.MATCH_WAIT_S:g} s; publishing anyway (the unmatched ones miss "
                        f"the first messages)"
                    )
            self._ready_pubs.add(pub)
            for msg in self._pending.pop(pub):
                pub.publish(msg)
            del self._pending_t0[pub]
        if not self._pending:
            self._pending_timer.cancel()
            self.destroy_timer(self._pending_timer)
            self._pending_timer = None

    # -- rejected messages
    # ---------------------------------------------------------------------------
    def reject(self, topic: str, exc: Exception) -> None:
        """Count a message that is not used, and log it (the first of each kind, then at most
        1/s)."""
        reason = exc.reason if isinstance(exc, MessageError) else type(exc).__name__
        # Counted under the fully qualified name (namespace and remaps applied), as a user sees it.
        topic = self._resolved.get(topic) or self._resolved.setdefault(
            topic, self.resolve_topic_name(topic)
        )
        key = f"{topic}: {reason}"
        self.rejected[key] += 1
        now = time.monotonic()
        if self.rejected[key] == 1 or now - self._last_reject_log > 1.0:
            self._last_reject_log = now
            self.get_logger().warning(
                f"rejected a message on {topic} ({reason}, {self.rejected[key]} so far): {exc}"
            )

    def diagnostics(self) -> dict:
        """Key values of this node's status (subclasses add theirs)."""
        d = {
            "rejected": dict(self.rejected),
            "rejected_total": int(sum(self.rejected.values())),
        }
        if self.guard is not None:
            d.update(self.guard.status())
        return d

    def matched_counts(self) -> dict[str, int]:
        """{topic: subscriptions matched} of this node's publishers (ROS's own topics left out)."""
        return {
            p.topic_name: p.get_subscription_count()
            for p in self.publishers
            if p.topic_name not in ("/rosout", "/parameter_events")
        }

    def _watch_matches(self) -> None:
        if self._final_sent:
            self._match_watch.cancel()
            return
        if self.matched_counts() != self._matched_sent:
            self.publish_diagnostics(message="matched")

    def publish_diagnostics(self, ns: int = 0, message: str = "", final: bool = False) -> None:
        values = self.diagnostics()
        values["final"] = bool(final)
        values["matched"] = self._matched_sent = self.matched_counts()
        self._final_sent = self._final_sent or bool(final)
        level = 1 if values.get("rejected_total") else 0
        self._diag_pub.publish(
            diagnostic_msg(self.get_name(), values, ns=ns, level=level, message=message)
        )

    def request_exit(self, code: int, message: str = "") -> None:
        """Ask the spin loop to stop this process with ``code``; an error message is logged."""
        if self.exit_request is None:
            if code != EXIT_OK and message:
                self.get_logger().error(message)
            self.exit_request = (code, message)
            fut = getattr(self, "_exit_future", None)
            if fut is not None and not fut.done():
                fut.set_result(code)

    def drain(self, timeout_s: float = 1.0) -> None:
        """Wait (bounded) until every reliable subscriber acknowledged what this node published."""
        deadline = time.monotonic() + timeout_s
        for pub in list(self.publishers):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass


def install_stack_dump() -> None:
    """SIGUSR1 writes the stacks of every thread to stderr (the process's log) and the process goes
    on: how the orchestrator shows where a hung run is stuck. faulthandler's handler is C code, so
    it answers even while a middleware call holds the GIL."""
    faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True, chain=False)


class StopFlag:
    """SIGINT/SIGTERM set a flag the spin loop checks (instead of rclpy's handler that shuts the
    context down before the publishers could drain)."""

    def __init__(self):
        self.signal: int | None = None

    def install(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handler)
        install_stack_dump()
        # Started by dualarm-run: die with it, even when it was SIGKILLed (nothing here to save).
        lifeline.install(signal.SIGKILL)

    def _handler(self, signum, _frame):
        if self.signal is not None:  # second signal: leave at once
            raise KeyboardInterrupt
        self.signal = signum


def make_executor(context: Context | None = None):
    """The fastest executor available (EventsExecutor, ROS-NOTES), else SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


def run_nodes(
    nodes: Sequence[Node],
    executor,
    stop: StopFlag | None = None,
    done: Callable[[], bool] | None = None,
    poll_s: float = 0.1,
) -> int:
    """Spin ``nodes`` until a signal, a node's exit request or ``done()``; returns the exit code
    (the first non-zero request wins).

    The executor runs its own loop (``spin_until_future_complete``) and comes back to Python every
    ``poll_s`` or at once when a node calls :meth:`GraphNode.request_exit`: ``spin()`` would never
    come back (it holds the GIL, so no signal handler could run), and ``spin_once`` per event costs
    Python overhead on every message.
    """
    from rclpy.task import Future

    wake = Future()
    for n in nodes:
        n._exit_future = wake
    code = EXIT_OK
    try:
        while rclpy.ok():
            executor.spin_until_future_complete(wake, timeout_sec=poll_s)
            if stop is not None and stop.signal is not None:
                break
            reqs = [n.exit_request for n in nodes if getattr(n, "exit_request", None) is not None]
            if reqs:
                bad = [r for r in reqs if r[0] != EXIT_OK]
                code = bad[0][0] if bad else EXIT_OK
                break
            if done is not None and done():
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return code


def shutdown_nodes(nodes: Sequence[Node], executor, drain_s: float = 1.0) -> None:
    """Run the nodes' ``before_shutdown`` hooks and drain what those nodes sent (bounded, in
    total), shut the executor down, then destroy the nodes.

    Only a node with a hook drains: its last message (the effort bridge's and the controller
    manager's safe command) goes to a reader that outlives the graph, the robot. The others' last
    messages went to nodes that stop with them, or to a recorder that took them before the stop
    (the orchestrator's catch-up). A drain ends early only once the writer has heard every
    reader's acknowledgement, and Fast DDS's readers send it in answer to the writer's heartbeat,
    every 3 s: a live reader of 100 messages was acknowledged after 2.8-2.9 s. So a drain of every
    node waited its whole second in nearly every node of every stop.

    The nodes go last, as in ros2/examples: a node destroyed while the executor still held its
    entities has them destroyed by the executor's shutdown instead, and once that hung in a
    QoS event handler's exit (``rclpy/event_handler.py``) until the clean-up limit cut it short."""
    deadline = time.monotonic() + drain_s
    hooked = []
    for n in nodes:  # e.g. the effort bridge's safe command, before the publishers drain
        hook = getattr(n, "before_shutdown", None)
        if hook is not None:
            hooked.append(n)
            try:
                hook()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
    for n in hooked:
        if isinstance(n, GraphNode):
            try:
                n.drain(max(0.0, deadline - time.monotonic()))
            except Exception:  # noqa: BLE001
                pass
    for n in nodes:
        try:
            executor.remove_node(n)
        except Exception:  # noqa: BLE001
            pass
    try:
        executor.shutdown()
    except Exception:  # noqa: BLE001
        pass
    for n in nodes:
        try:
            n.destroy_node()
        except Exception:  # noqa: BLE001
            pass


def main_for(node_cls: type[GraphNode], argv: Sequence[str] | None = None) -> int:
    """``main()`` of a node module: parse ROS args, check params, spin, exit cleanly on signals.

    A bad parameter prints one line ``<node>: error: <file>: <node>.<key> = <value>: <why>`` on
    stderr and returns 2 (no traceback). Once the node ran, the process exits with the code right
    after its bounded clean-up (``os._exit``), without the interpreter's own teardown.
    """
    argv = list(sys.argv if argv is None else argv)
    ros_args = ros_args_of(argv[1:])
    name = node_name_from_args(ros_args, node_cls.DEFAULT_NAME)
    try:
        precheck(ros_args, name, node_cls.SCHEMA)
    except ParamError as exc:
        return fail(name, exc)
    stop = StopFlag()
    stop.install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    code = EXIT_OK
    try:
        try:
            node = node_cls(ros_args)
        except ParamError as exc:
            return fail(name, exc)
        except (ValueError, RuntimeError) as exc:  # e.g. a task the trajectory refuses
            return fail(name, exc, code=EXIT_BAD_PARAMS)
        executor = make_executor()
        executor.add_node(node)
        code = run_nodes([node], executor, stop)
    except KeyboardInterrupt:
        code = EXIT_OK
    finally:
        # Cleanup is bounded: should the middleware hang in a destroy call (seen once, after the
        # node had drained and logged its end), the traceback goes to the log and the process
        # exits with 1 instead of waiting for the supervisor's SIGKILL. A C thread, so it fires
        # even when the hung call holds the GIL.
        faulthandler.dump_traceback_later(CLEANUP_LIMIT_S, exit=True)
        if node is not None and executor is not None:
            shutdown_nodes([node], executor)
        elif node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    exit_now(code)


def exit_now(code: int) -> None:
    """End the process with ``code`` once its node is cleaned up, after flushing Python's and C's
    stdio, without the interpreter's own exit: tearing down modules and running the shared
    libraries' C destructors (numba's LLVM: ~0.3 s of CPU, seconds of wall time on a loaded
    machine, past a supervisor's SIGINT grace period) serves nothing there."""
    sys.stdout.flush()
    sys.stderr.flush()
    ctypes.CDLL(None).fflush(None)  # C stdio too (rcutils logging)
    os._exit(code)
