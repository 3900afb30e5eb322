"""The launch of a graph, shared by both graphs of ``dualarm-run`` (the simulation graph,
:mod:`.orchestrator`, and the controller side against a robot, :mod:`.hardware`). No rclpy.

The children: the command of a node's process (:func:`executable`, :func:`ros_args`, and
:func:`overrides_yaml` for the controller manager's params file), the protocol child
(:func:`protocol_child`: the collector, the hardware monitor or a composed process), the recorder
(:func:`recorder_child`), the live view (:func:`live_child`, ``dualarm-live``), the environment
(:func:`child_env`, on the run's domain, :func:`default_domain_id`).

The loop (:func:`launch_graph`): start every child in its own process group (:mod:`.supervisor`),
read the protocol child's ``@@`` lines (:mod:`dualarm_msgs_util.progress`; other lines go to its
log, :class:`Lines`), move the progress bar, watch every child (:func:`poll_children`) and the
timeouts (:class:`Timeouts`) until ``@@done``; then -- on success, failure or Ctrl-C -- take the
CPU times, let the recorder catch up (on success), stop and reap the graph and, last, the
observers: the live view and the recorder. It returns a :class:`LaunchOutcome`, or raises
:class:`GraphError` (after the stop).
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from dualarm_hardware.controller_manager import MANAGER_NODE
from dualarm_msgs_util.dds import graph_env
from dualarm_msgs_util.names import CONTROLLER_NODES, TRAJECTORY_NODE
from dualarm_msgs_util.params import WILDCARD, yaml_text
from dualarm_msgs_util.progress import DONE, FAILED, PROGRESS, STARTED, Bar, eof_line
from dualarm_msgs_util.progress import is_protocol, parse
from dualarm_recording.live import DISPLAY_RATE_HZ, LiveAddress

from . import supervisor
from .forkserver import ForkServer, ForkServerError
from .forkserver import enabled as forkserver_enabled

RECORDER_NODE = "recorder"
LIVE_NODE = "live_view"
#: Fewest children a launch forks (forkserver.py); below, each is its own interpreter. The
#: server's own start (about 1.5 CPU-s) pays for itself over a graph's seven nodes, not over a
#: composed process: a 10-step composed run alone took 1.8-2.1 CPU-s forked against 1.6 exec'd,
#: with the recorder 2.4-2.6 against 2.6-2.9.
MIN_FORKED = 3
#: Children that watch the graph and are stopped after it (the recorder takes the tail).
OBSERVERS = (RECORDER_NODE, LIVE_NODE)
# : Default range of per-run domain ids (Fast DDS: 0..232; 0 is everyone's default, stay away from
# it).
DOMAIN_RANGE = (100, 200)


class GraphError(RuntimeError):
    """The ROS run failed. ``node`` names the node (or 'collector' / 'orchestrator')."""

    def __init__(self, node: str, message: str):
        super().__init__(f"node '{node}': {message}")
        self.node = node


def default_domain_id() -> int:
    """A domain id for this run, derived from the pid (so parallel runs rarely collide)."""
    lo, hi = DOMAIN_RANGE
    return lo + os.getpid() % (hi - lo)


def child_env(domain: int) -> dict[str, str]:
    """The children's environment: the graph's DDS settings on ``domain``, unbuffered, no
    colours."""
    env = graph_env(domain)
    env.update({"PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0"})
    return env


def executable(script: str, module: str) -> list[str]:
    """The console script next to this interpreter, else ``python -m module``."""
    exe = Path(sys.executable).parent / script
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", module]


def ros_args(
    node: str, files: Sequence[Path], params: Mapping[str, Any], namespace: str = "/"
) -> list[str]:
    """``--ros-args``: the node's name (and namespace), its params files and ``-p`` values."""
    args = ["--ros-args", "-r", f"__node:={node}"]
    if namespace != "/":
        args += ["-r", f"__ns:={namespace}"]
    for f in files:
        args += ["--params-file", str(f)]
    for k, v in params.items():
        args += ["-p", f"{k}:={yaml_text(v)}"]
    return args


def overrides_yaml(overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """The overrides the controller manager reads, as a ROS 2 params file: it takes the four
    controllers' and the trajectory's sections from its files, so their overrides go in one --
    the cores' keys of those sections (the per-joint nodes' own, e.g. ``state_policy``, are how
    those nodes run), its own section and ``/**``."""
    from dualarm_fuzzy_control.params import CONTROLLER_SCHEMA
    from dualarm_hardware.controller_manager import CONTROLLER_MANAGER_NODE_SCHEMA
    from dualarm_trajectory.params import TRAJECTORY_SCHEMA

    keys = {n: {p.name for p in CONTROLLER_SCHEMA} for n in CONTROLLER_NODES}
    keys[TRAJECTORY_NODE] = {p.name for p in TRAJECTORY_SCHEMA}
    keys[MANAGER_NODE] = {p.name for p in CONTROLLER_MANAGER_NODE_SCHEMA}
    lines = ["# dualarm-run's overrides of this run (written by dualarm_bringup.hardware)"]
    for node, values in overrides.items():
        if node != WILDCARD:
            values = {k: v for k, v in values.items() if k in keys.get(node, ())}
        if not values:
            continue
        lines += [f"{node}:" if node != WILDCARD else '"/**":', "  ros__parameters:"]
        lines += [f"    {k}: {yaml_text(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def protocol_child(name: str, module: str, cfg_path: Path, log_path: Path) -> supervisor.Child:
    """The child that speaks the ``@@`` protocol on its stdout: ``python -m module CONFIG``."""
    return supervisor.Child(
        name,
        [sys.executable, "-m", module, str(cfg_path)],
        log_path,
        stdout_pipe=True,
        module=module,
    )


def recorder_child(
    bag_dir: Path, log_dir: Path, *, sim_time: bool, namespace: str | None = None
) -> supervisor.Child:
    """``dualarm-record`` into ``bag_dir``; in ``namespace`` (``-r __ns:=``) when given."""
    cmd = executable("dualarm-record", "dualarm_recording.record_node")
    cmd += ["--out", str(bag_dir), "--namespace", namespace or "/"]
    cmd += ["--ros-args", "-r", f"__node:={RECORDER_NODE}"]
    if namespace is not None:
        cmd += ["-r", f"__ns:={namespace}"]
    cmd += ["-p", f"use_sim_time:={'true' if sim_time else 'false'}"]
    return supervisor.Child(
        RECORDER_NODE,
        cmd,
        log_dir / f"{RECORDER_NODE}.log",
        module="dualarm_recording.record_node",
    )


def check_live_address(address: LiveAddress) -> None:
    """ValueError naming the address when the live view could not listen there (a busy port, a
    host not of this machine): checked before anything starts."""
    import socket

    if address.port == 0:
        return
    family = socket.AF_INET6 if ":" in address.host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            s.bind((address.host, address.port))
        except OSError as exc:
            raise ValueError(
                f"--live {address}: cannot listen there: {exc.strerror or exc}"
            ) from None


def live_config(address: LiveAddress, rate_hz: float, log_dir: Path) -> dict[str, Any]:
    """The ``live`` entry of a simulated graph's collector configuration: the collector serves
    the live view itself and writes the address it listens on to ``log_dir/live.json``."""
    return {
        "address": str(address),
        "rate_hz": float(rate_hz),
        "address_file": str(log_dir / "live.json"),
    }


def live_child(
    address: LiveAddress,
    log_dir: Path,
    *,
    sim_time: bool,
    rate_hz: float = DISPLAY_RATE_HZ,
    namespace: str | None = None,
) -> supervisor.Child:
    """``dualarm-live`` on ``address`` (in ``namespace`` when given); it writes the address it
    listens on to ``log_dir/live.json``."""
    cmd = executable("dualarm-live", "dualarm_recording.live_node")
    cmd += ["--address", str(address), "--rate-hz", repr(float(rate_hz))]
    cmd += ["--namespace", namespace or "/", "--address-file", str(log_dir / "live.json")]
    cmd += ["--ros-args", "-r", f"__node:={LIVE_NODE}"]
    if namespace is not None:
        cmd += ["-r", f"__ns:={namespace}"]
    cmd += ["-p", f"use_sim_time:={'true' if sim_time else 'false'}"]
    return supervisor.Child(
        LIVE_NODE, cmd, log_dir / f"{LIVE_NODE}.log", module="dualarm_recording.live_node"
    )


class Lines(threading.Thread):
    """Reads protocol lines (``@@...``) of a child's stdout into a queue; other lines go to its
    log."""

    def __init__(self, child: supervisor.Child, q: queue.Queue):
        super().__init__(daemon=True)
        self.child, self.q = child, q

    def run(self):
        for line in self.child.proc.stdout:
            line = line.rstrip("\n")
            if is_protocol(line):
                self.q.put((self.child.name, line))
            elif self.child.log is not None:
                try:
                    self.child.log.write(line + "\n")
                except ValueError:
                    break
        self.q.put((self.child.name, eof_line()))


def poll_children(
    children: Mapping[str, supervisor.Child], protocol: str, result_path: Path
) -> Path | None:
    """The result file once the ``protocol`` child (collector or composed process) has exited 0
    having written it; None while every child runs. Any other exit: GraphError naming the child,
    its last error line and its log."""
    for c in children.values():
        code = c.poll()
        if code is None:
            continue
        if c.name == protocol and code == 0 and result_path.exists():
            return result_path
        detail = c.error_line()
        raise GraphError(
            c.name,
            f"exited with code {code} before the end of the run"
            + (f": {detail}" if detail else "")
            + f" (log: {c.log_path})",
        )
    return None


@dataclass(frozen=True)
class Timeouts:
    """Wall-time limits of a launch (s; None: none). ``start_s``: from the launch to
    ``@@started``; ``stall_s``: from the last ``@@started`` / ``@@progress`` line (the stacks of
    every child are dumped to their logs first); ``run_s``: from the launch to the end;
    ``t_end_s``: from ``@@started`` to the end; ``stop_s``: each graph child's time to end by
    itself on SIGINT, before SIGTERM (supervisor.stop)."""

    start_s: float | None = None
    stall_s: float | None = None
    run_s: float | None = None
    t_end_s: float | None = None
    stop_s: float = supervisor.INT_TIMEOUT_S


@dataclass(frozen=True)
class LaunchOutcome:
    """A launch that reached ``@@done``: the result file, its wall times (monotonic s), each
    child's CPU time (s; None when unknown) and how each child ended (``supervisor.stop``)."""

    done_path: Path
    t_launch: float
    t_started: float | None
    t_end_loop: float
    cpu_s: dict[str, float | None]
    stopped: dict[str, str]

    @property
    def startup_wall_s(self) -> float | None:
        return (self.t_started - self.t_launch) if self.t_started else None

    @property
    def total_wall_s(self) -> float:
        return self.t_end_loop - self.t_launch

    def cpu_rounded(self) -> dict[str, float | None]:
        return {n: (round(v, 3) if v is not None else None) for n, v in self.cpu_s.items()}


def launch_graph(
    children: Mapping[str, supervisor.Child],
    protocol: str,
    env: Mapping[str, str],
    result_path: Path,
    bar: Bar,
    *,
    timeouts: Timeouts = Timeouts(),
    first: Sequence[str] = (),
    on_started: Callable[[Mapping[str, supervisor.Child]], None] | None = None,
    log_dir: Path | None = None,
    catch_up: Callable[[supervisor.SignalCounter], None] | None = None,
) -> LaunchOutcome:
    """Run the graph of ``children`` to ``@@done`` of the ``protocol`` child; see the module doc.

    env: the children's environment. result_path: where the protocol child writes its result.
    bar: the run's progress bar (moved by ``@@progress``, closed at the end). first: names
    started before the others (else in the order of ``children``). on_started: called with the
    children at ``@@started``. log_dir: named in the stall message. catch_up: called (with the
    Ctrl-C counter) before the stop of a complete run while the recorder runs: let it take the
    tail.

    Raises GraphError (a child failed, or a timeout; every child stopped) and KeyboardInterrupt
    (after stopping every child; a Ctrl-C during the stop hurries it)."""
    loop = _Launch(children, protocol, result_path, bar, timeouts, on_started, log_dir)
    return loop.run(env, first, catch_up)


def _hurried(count: int) -> None:
    what = "killing what is left" if count > 1 else "stopping now, the recorder closes its bag"
    print(f"dualarm-run: interrupted again: {what}", file=sys.stderr, flush=True)


class _Launch:
    """The state of one :func:`launch_graph`."""

    def __init__(self, children, protocol, result_path, bar, timeouts, on_started, log_dir):
        self.children, self.protocol, self.result_path = children, protocol, result_path
        self.bar, self.timeouts, self.on_started, self.log_dir = bar, timeouts, on_started, log_dir
        self.lines: queue.Queue = queue.Queue()
        self.t_launch = time.monotonic()
        self.t_started: float | None = None
        self.t_moved: float | None = None  # wall time (monotonic) of the last start/progress line
        self.t_sim_last = 0.0

    def run(self, env, first, catch_up) -> LaunchOutcome:
        done_path: Path | None = None
        failure: GraphError | None = None
        self.t_launch = time.monotonic()
        server = None
        try:
            server = self._fork_server(env)
            for n in sorted(self.children, key=lambda n: n not in first):
                supervisor.start(self.children[n], env, server=server)
            Lines(self.children[self.protocol], self.lines).start()
            done_path = self._follow()
        except ForkServerError as exc:
            failure = GraphError("orchestrator", str(exc))
        except GraphError as exc:
            failure = exc
        finally:
            # A Ctrl-C (or SIGTERM/SIGHUP) from here on shortens the stop instead of cutting it
            # off.
            with supervisor.SignalCounter(_hurried) as sigs:
                t_end_loop = time.monotonic()
                cpu = {n: supervisor.cpu_seconds(c) for n, c in self.children.items()}
                complete = failure is None and done_path is not None
                stopped = self._stop(sigs, catch_up if complete else None)
                if server is not None:
                    server.close()
                self.bar.close()
            if sigs.count and failure is None:
                raise KeyboardInterrupt
        if failure is not None:
            raise failure
        return LaunchOutcome(done_path, self.t_launch, self.t_started, t_end_loop, cpu, stopped)

    def _fork_server(self, env) -> ForkServer | None:
        """The launch's fork server (forkserver.py), when it is on and has MIN_FORKED children
        to fork."""
        forked = [c for c in self.children.values() if c.module]
        if not forkserver_enabled(env) or len(forked) < MIN_FORKED:
            return None
        log_dir = self.log_dir or next(iter(self.children.values())).log_path.parent
        pipes = sum(c.stdout_pipe for c in forked)
        return ForkServer(env, Path(log_dir) / "forkserver.log", pipes=pipes).start()

    def _follow(self) -> Path:
        """Protocol lines, children and timeouts until the result is there."""
        while True:
            try:
                _name, line = self.lines.get(timeout=0.05)
            except queue.Empty:
                line = None
            msg = parse(line) if line is not None else None
            if msg is not None:
                done_path = self._on_line(msg)
                if done_path is not None:
                    return done_path
            done_path = poll_children(self.children, self.protocol, self.result_path)
            self._check_timeouts()
            if done_path is not None:
                return done_path

    def _on_line(self, msg) -> Path | None:
        if msg.kind == PROGRESS:
            self.t_moved = time.monotonic()
            self.t_sim_last = round(min(msg.t_s, self.bar.total), 6)
            self.bar.update_to(self.t_sim_last)
        elif msg.kind == STARTED:
            self.t_started = self.t_moved = time.monotonic()
            if self.on_started is not None:
                self.on_started(self.children)
        elif msg.kind == DONE:
            return Path(msg.path)
        elif msg.kind == FAILED:
            raise GraphError(msg.who, msg.message)
        return None

    def _check_timeouts(self) -> None:
        t = self.timeouts
        if t.start_s is not None and self.t_started is None:
            if time.monotonic() - self.t_launch > t.start_s:
                raise GraphError(
                    "orchestrator", f"the graph did not start within {t.start_s:.0f} s"
                )
        if t.stall_s is not None and self.t_moved is not None:
            if time.monotonic() - self.t_moved > t.stall_s:
                supervisor.dump_stacks(self.children.values())
                raise GraphError(
                    "orchestrator",
                    f"no progress for {t.stall_s:.0f} s of wall time (sim time at "
                    f"{self.t_sim_last:g} s); the stacks of every process are at the end of its "
                    f"log ({self.log_dir})",
                )
        if t.run_s is not None and time.monotonic() - self.t_launch > t.run_s:
            raise GraphError(
                "orchestrator", f"the run did not finish within {t.run_s:.0f} s of wall time"
            )
        if t.t_end_s is not None and self.t_started is not None:
            if time.monotonic() - self.t_started > t.t_end_s:
                raise GraphError(
                    "orchestrator", f"the run did not reach t_end within {t.t_end_s:.0f} s"
                )

    def _stop(self, sigs: supervisor.SignalCounter, catch_up) -> dict[str, str]:
        """Stop and reap the graph, then the live view, then the recorder (which closes its
        bag)."""
        recorder = self.children.get(RECORDER_NODE)
        if catch_up is not None and recorder is not None and recorder.poll() is None:
            # The publishers' queues go with them: let a lagging recorder take the tail first.
            catch_up(sigs)
        graph = [c for n, c in self.children.items() if n not in OBSERVERS]
        grace = self.timeouts.stop_s
        how = supervisor.stop(graph, int_timeout_s=grace, hurry=sigs)
        if LIVE_NODE in self.children:
            how.update(
                supervisor.stop([self.children[LIVE_NODE]], int_timeout_s=grace, hurry=sigs)
            )
        if recorder is not None:
            how.update(
                supervisor.stop([recorder], int_timeout_s=20.0, term_timeout_s=5.0, hurry=sigs)
            )
        return how
