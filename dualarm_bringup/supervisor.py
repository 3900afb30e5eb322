"""Child-process supervision for the orchestrator: start in own process groups, watch, stop, reap.
No rclpy.

Every child is started with ``start_new_session=True``: it leads its own process group (the PyPI
ROS wheels re-exec the interpreter once at start-up, with the same pid, so the group id stays the
pid), it does not get the terminal's Ctrl-C (the orchestrator decides), and a signal to the group
reaches anything the child started. Stopping is a bounded escalation SIGINT -> SIGTERM -> SIGKILL;
a second Ctrl-C during the stop (:class:`SignalCounter`) skips to the next stage instead of cutting
the stop short. When the orchestrator itself dies, even by SIGKILL, its children follow it
(``dualarm_msgs_util.lifeline``: ``PR_SET_PDEATHSIG`` and a watchdog of the parent pid). A
niced orchestrator's children stay as nice, their own sessions notwithstanding
(:func:`keep_niceness`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable, Sequence


@dataclass
class Child:
    """One supervised process: its node name (or role), command, log file."""

    name: str
    cmd: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None  # or a forkserver.ForkedProcess
    log: IO | None = None
    stdout_pipe: bool = False
    #: The module whose ``main()`` the command runs: a fork server may start it (forkserver.py).
    module: str | None = None
    stopped_by_us: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def poll(self) -> int | None:
        return self.proc.poll() if self.proc is not None else None

    def tail(self, n: int = 12) -> str:
        """The last ``n`` lines of the child's log (stderr and, unless piped, stdout)."""
        try:
            if self.log is not None:
                self.log.flush()
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])

    def error_line(self) -> str:
        """The most telling line of the log: the last 'error' line, else the last line."""
        lines = [ln for ln in self.tail(40).splitlines() if ln.strip()]
        for ln in reversed(lines):
            if "error" in ln.lower() or "Error" in ln:
                return ln.strip()
        return lines[-1].strip() if lines else ""


def keep_niceness(pid: int) -> None:
    """Give the session that process ``pid`` leads this process's niceness.

    With Linux's autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``, on by default
    in many distributions) a process that starts a session gets a task group of its own, at nice 0,
    that competes with the rest of the machine as one. A niceness given to the orchestrator
    (``nice dualarm-run``) would then not reach a graph whose children each lead their own session;
    writing it to the child's ``/proc/<pid>/autogroup`` keeps it. Nothing to do at nice 0 or below
    (raising a priority needs privileges), or where the kernel has no autogroups."""
    nice = os.getpriority(os.PRIO_PROCESS, 0)
    if nice <= 0:
        return
    try:
        Path(f"/proc/{pid}/autogroup").write_text(str(nice))
    except OSError:  # no autogroup support, or the process is gone already
        pass


def start(child: Child, env: dict[str, str], cwd: str | Path | None = None, server=None) -> Child:
    """Start ``child`` in its own session; stdout to a pipe (``stdout_pipe``) or its log, stderr
    to its log. With a ``server`` (:class:`~dualarm_bringup.forkserver.ForkServer`), a child that
    names its ``module`` is forked from it instead of exec'd (its pipe one of the server's)."""
    child.log_path.parent.mkdir(parents=True, exist_ok=True)
    if server is not None and child.module:
        child.proc = server.spawn(
            child.cmd, child.module, env, child.log_path, cwd, pipe=child.stdout_pipe
        )
        if child.stdout_pipe:  # the lines of its stdout that are not the protocol's
            child.log = child.log_path.open("a")
        return child
    child.log = child.log_path.open("w")
    child.proc = subprocess.Popen(
        child.cmd,
        env=env,
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE if child.stdout_pipe else child.log,
        stderr=child.log,
        start_new_session=True,
        text=child.stdout_pipe,
        bufsize=1 if child.stdout_pipe else -1,
    )
    keep_niceness(child.proc.pid)
    return child


def cpu_seconds(child: Child) -> float | None:
    """User + system CPU time (s) the child's process has used so far (Linux /proc), None if
    unknown."""
    if child.proc is None:
        return None
    try:
        fields = Path(f"/proc/{child.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _signal_group(child: Child, sig: int) -> None:
    if child.proc is None:
        return
    try:
        os.killpg(child.proc.pid, sig)
    except ProcessLookupError:
        pass
    except PermissionError:  # pragma: no cover - not our group
        try:
            child.proc.send_signal(sig)
        except ProcessLookupError:
            pass


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover
        return True


def dump_stacks(children: Sequence[Child], settle_s: float = 1.0) -> None:
    """Ask every live child to write the Python stacks of all its threads to its log (SIGUSR1,
    which
    every dualarm process hands to ``faulthandler``), then give them ``settle_s`` to do it. Only to
    the process itself, not its group: anything else in the group would die of the default
    action."""
    sent = False
    for c in children:
        if c.proc is not None and c.proc.poll() is None:
            try:
                c.proc.send_signal(signal.SIGUSR1)
                sent = True
            except ProcessLookupError:
                pass
    if sent:
        time.sleep(settle_s)


class SignalCounter:
    """While active (a context manager; main thread only, elsewhere it does nothing), SIGINT,
    SIGTERM and SIGHUP are counted instead of raising: a second Ctrl-C shortens a stop already
    under way instead of cutting it off half-way (which left the recorder running).
    ``on_signal(count)`` is called for each (to say what happens now); calling the counter returns
    the count."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self, on_signal: Callable[[int], None] | None = None):
        self.count = 0
        self.on_signal = on_signal
        self._old: dict = {}

    def _handler(self, _signum, _frame) -> None:
        self.count += 1
        if self.on_signal is not None:
            self.on_signal(self.count)

    def __call__(self) -> int:
        return self.count

    def __enter__(self) -> "SignalCounter":
        try:
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        except ValueError:  # not the main thread: signals stay as they are
            pass
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}


#: How long (s) a child has to end by itself on SIGINT before SIGTERM, as ros2 launch's
#: ``sigterm_timeout``. A node's stop takes 0.2 s idle and 1.2 s at nice 19 beside two busy loops,
#: but its clean-up is bounded at ``runtime.CLEANUP_LIMIT_S`` (4 s) because a destroy call can hang
#: in the middleware (CI: ``destroy_node`` of a controller). This grace is longer, so such a node
#: still ends by itself, its stacks in its log.
INT_TIMEOUT_S = 5.0


def stop(
    children: Sequence[Child],
    int_timeout_s: float = INT_TIMEOUT_S,
    term_timeout_s: float = 2.0,
    hurry: Callable[[], int] | None = None,
) -> dict[str, str]:
    """Stop and reap ``children`` together: SIGINT, then SIGTERM, then SIGKILL to each still-alive
    group, each stage bounded. Returns {name: how it ended} ('exited N', 'SIGTERM', 'SIGKILL').

    hurry: how many times the user asked to hurry (a :class:`SignalCounter`); each new request
    ends the current stage at once, so a second Ctrl-C turns SIGINT into SIGTERM (the recorder then
    closes its bag without draining) and a third one into SIGKILL."""
    how: dict[str, str] = {}
    alive = [c for c in children if c.proc is not None]
    for c in alive:
        if c.proc.poll() is None:
            c.stopped_by_us = True
    level = 0
    for sig, timeout, label in (
        (signal.SIGINT, int_timeout_s, "SIGINT"),
        (signal.SIGTERM, term_timeout_s, "SIGTERM"),
        (signal.SIGKILL, 5.0, "SIGKILL"),
    ):
        running = [c for c in alive if c.proc.poll() is None or _group_alive(c.proc.pid)]
        if not running:
            break
        for c in running:
            _signal_group(c, sig)
            how[c.name] = label
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(c.proc.poll() is not None and not _group_alive(c.proc.pid) for c in running):
                break
            if hurry is not None and sig != signal.SIGKILL and hurry() > level:
                level = hurry()
                break
            time.sleep(0.02)
    for c in alive:
        try:
            code = c.proc.wait(timeout=5.0)
            how.setdefault(c.name, f"exited {code}")
        except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL failed?
            how[c.name] = "unreaped"
        # A reader thread may be blocked on the pipe, holding its lock: close() would wait for the
        # EOF that only comes once every writer (the group) is gone -- never, for an unreaped one.
        if (
            c.proc.stdout is not None
            and how[c.name] != "unreaped"
            and not _group_alive(c.proc.pid)
        ):
            try:
                c.proc.stdout.close()
            except OSError:
                pass
        if c.log is not None:
            c.log.close()
            c.log = None
    return how
