"""A graph's fork server: the node processes of one launch are forked from one process that has
already loaded what every node loads, instead of each starting a new interpreter. No rclpy init.

Why: a node process spends about 1.0 of the 1.2 CPU-s it takes to start on numba (its import,
0.2 s; scipy.linalg, 0.24 s, which numba imports to check for BLAS; the target context's
registries, 0.45 s, before the first cached kernel loads). Six of a graph's nine processes load it.
The server pays that once per launch (about 1.5 CPU-s), and fills the caches a node fills at its
start (:func:`prime`); each forked node then starts in about 0.13 CPU-s (0.22 without the
priming). docs/results.md ("Running time") gives the measurements.

What a forked node is: a process of its own, in a session and process group of its own, with its
log on stdout and stderr, the graph's environment and its own ``sys.argv`` -- the command line
:class:`~dualarm_bringup.supervisor.Child` would have run -- running the same ``main()`` the
console script runs. Nothing in the node knows the difference. It is the fork server's child, so:

* its lifeline (``dualarm_msgs_util.lifeline``) binds it to the server (``PR_SET_PDEATHSIG`` and
  the pid watchdog), and the server is bound to the orchestrator the same way: when the
  orchestrator dies, even by SIGKILL, the server dies and takes its children with it;
* the server reaps it and reports its exit code; :class:`ForkedProcess` is the orchestrator's
  handle on it, with the ``subprocess.Popen`` methods the supervisor uses (``poll``, ``wait``,
  ``send_signal``, ``kill``, ``returncode``);
* a niced orchestrator's niceness reaches it (its own session's autogroup gets the server's nice,
  as :func:`~dualarm_bringup.supervisor.keep_niceness` does for a started child).

Nothing is forked after ``rclpy.init``: the server imports rclpy but creates no context, so no
middleware thread exists when it forks. The server has no thread of its own.

A child whose stdout the orchestrator reads (the collector, the composed process and the hardware
monitor speak the ``@@`` protocol there, ``launch.py``) gets a pipe made before the server
started: the server holds the write end of each (``--pipe-fds``), hands it to that child as its
stdout and closes its own copy, and every other child closes the ones that are not its own, so
that the orchestrator reads EOF when the child ends.

The protocol, one JSON object per line. To the server (stdin): ``{"id", "argv", "module", "env",
"cwd", "log", "stdout_fd"}`` (``stdout_fd``: one of the pipe ends, or null). From it (stdout):
``{"ready": pid}`` once loaded, ``{"id", "pid"}`` or ``{"id", "error"}`` per request, ``{"exit":
pid, "code": c}`` when a child ends (``code`` as ``Popen.returncode``: negative for a signal).
At EOF on stdin the server kills what is left of its children (SIGKILL to each group), reaps them
and exits.

``DUALARM_FORK_SERVER=0`` in the orchestrator's environment starts every node as its own
interpreter instead (:func:`enabled`).

    python -m dualarm_bringup.forkserver [--preload MODULE ...]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Mapping, Sequence

from dualarm_msgs_util import lifeline

from .supervisor import keep_niceness

#: Environment variable that turns the fork server off (``0``); on by default.
ENABLE_ENV = "DUALARM_FORK_SERVER"
#: What the server loads before it forks: the modules of every process the launch forks.
NODE_MODULES = (
    "dualarm_sim.plant_node",
    "dualarm_sim.disturbance_node",
    "dualarm_trajectory.trajectory_node",
    "dualarm_fuzzy_control.fuzzy_controller_node",
    "dualarm_fuzzy_control.grip_controller_node",
    "dualarm_hardware.controller_manager_node",
    "dualarm_hardware.effort_bridge_node",
    "dualarm_hardware.stamp_relay_node",
    "dualarm_recording.record_node",
    "dualarm_recording.live_node",
    "dualarm_bringup.collector",
    "dualarm_bringup.composed",
    "dualarm_bringup.hardware_monitor",
)
#: Period (s) of the server's check for ended children while it waits for requests.
REAP_PERIOD_S = 0.02
#: Wall time (s) the orchestrator waits for the server to load and answer.
READY_TIMEOUT_S = 120.0


def enabled(env: Mapping[str, str] | None = None) -> bool:
    """Whether launches fork their nodes (``DUALARM_FORK_SERVER`` is not ``0``)."""
    return (os.environ if env is None else env).get(ENABLE_ENV, "1") != "0"


# ---- the server
# --------------------------------------------------------------------------------------


def warm(modules: Sequence[str]) -> None:
    """Import ``modules`` and fill what their nodes fill at start (:func:`prime`), so that a
    forked child finds both in place."""
    for m in modules:
        importlib.import_module(m)
    prime()


def prime() -> None:
    """Fill, once here, the caches that every node would otherwise fill for itself after the fork:

    * when the preload loaded numba: numba's target context and the compiled core's kernels,
      loaded from its cache (``warm_up``): the plant and every controller load them at
      construction;
    * the type support of every message and service type loaded: rclpy imports it at the first
      publisher, subscription or service of a type;
    * :mod:`inspect`'s map from source file to module: rclpy's logger looks up its caller's
      module through it at every call, and its first call maps every loaded module's file
      (about 1,000 ``realpath`` calls with this preload).
    """
    import inspect
    import re

    if "numba" in sys.modules:
        from dualarm_engine.inprocess import warm_up

        warm_up()
    for name, mod in list(sys.modules.items()):
        if not re.search(r"\.(msg|srv|action)\._", name):
            continue
        for value in vars(mod).values():
            meta = type(value)
            if (
                isinstance(value, type)
                and hasattr(meta, "__import_type_support__")
                and getattr(meta, "_TYPE_SUPPORT", True) is None
            ):
                try:
                    meta.__import_type_support__()
                except Exception:  # noqa: BLE001 - the node that uses the type fails, as before
                    continue
    inspect.getmodule(compile("", "<fork server>", "exec"))


def _child(req: dict, protocol_fd: int, pipe_fds: Sequence[int]) -> None:
    """In the forked child: become the node's process, run its main, never return."""
    code = 1
    try:
        os.close(protocol_fd)  # the server's replies: its end alone (EOF when it ends)
        own = req.get("stdout_fd")
        for fd in pipe_fds:  # another child's pipe held open here would hide its EOF
            if fd != own:
                os.close(fd)
        os.setsid()
        keep_niceness(os.getpid())  # the new session's autogroup starts at nice 0
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD, signal.SIGPIPE, signal.SIGUSR1):
            signal.signal(s, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        devnull = os.open(os.devnull, os.O_RDONLY)
        # appended: the orchestrator adds a piped child's stray stdout lines to the same log
        log = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        os.dup2(devnull, 0)
        os.dup2(log if own is None else own, 1)
        os.dup2(log, 2)
        os.close(devnull)
        os.close(log)
        if own is not None:
            os.close(own)
        sys.stdin = open(0, closefd=False)
        sys.stdout = open(1, "w", buffering=1, closefd=False)
        sys.stderr = open(2, "w", buffering=1, closefd=False)
        os.environ.clear()
        os.environ.update(req["env"])
        if req.get("cwd"):
            os.chdir(req["cwd"])
        sys.argv = list(req["argv"])
        main = importlib.import_module(req["module"]).main
        code = main()
        code = 0 if code is None else int(code)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except KeyboardInterrupt:
        code = 130
    except BaseException:  # noqa: BLE001 - the traceback goes to the node's log
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        from dualarm_msgs_util.runtime import exit_now  # rclpy: loaded by every forked node

        exit_now(code)


class _Server:
    def __init__(self, out, pipe_fds: Sequence[int] = ()) -> None:
        self.out = out
        self.children: set[int] = set()
        self.pipe_fds = list(pipe_fds)  # write ends not handed to their child yet

    def send(self, doc: dict) -> None:
        self.out.write(json.dumps(doc) + "\n")
        self.out.flush()

    def spawn(self, req: dict) -> None:
        env = dict(req["env"])
        env[lifeline.PARENT_ENV] = str(os.getpid())  # the child's lifeline: this server
        req = {**req, "env": env}
        own = req.get("stdout_fd")
        if own is not None and own not in self.pipe_fds:
            self.send({"id": req["id"], "error": f"stdout_fd {own}: not a pipe of this server"})
            return
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            pid = os.fork()
        except OSError as exc:
            self.send({"id": req["id"], "error": f"fork: {exc}"})
            return
        if pid == 0:
            _child(req, self.out.fileno(), self.pipe_fds)
        if own is not None:  # the child's now: EOF reaches the orchestrator when it ends
            os.close(own)
            self.pipe_fds.remove(own)
        self.children.add(pid)
        self.send({"id": req["id"], "pid": pid})

    def reap(self) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            self.children.discard(pid)
            self.send({"exit": pid, "code": os.waitstatus_to_exitcode(status)})

    def shutdown(self) -> None:
        for pid in list(self.children):
            for kill in (os.killpg, os.kill):
                try:
                    kill(pid, signal.SIGKILL)
                    break
                except (ProcessLookupError, PermissionError):
                    continue
        deadline = time.monotonic() + 5.0
        while self.children and time.monotonic() < deadline:
            self.reap()
            time.sleep(REAP_PERIOD_S)

    def serve(self, fd: int) -> None:
        buf = b""
        while True:
            ready, _, _ = select.select([fd], [], [], REAP_PERIOD_S)
            if ready:
                data = os.read(fd, 65536)
                if not data:
                    break
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    if line.strip():
                        self.spawn(json.loads(line))
            self.reap()
        self.shutdown()


def serve(preload: Sequence[str], pipe_fds: Sequence[int] = ()) -> int:
    """The server's main loop (stdin: requests, stdout: replies); returns at EOF on stdin.
    pipe_fds: write ends of the pipes of the children whose stdout the orchestrator reads."""
    lifeline.install(signal.SIGKILL, watch=False)  # no thread in a process that forks
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the orchestrator decides when this ends
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # what the loaded modules print goes to the server's log, not the protocol
    warm(preload)
    server = _Server(out, pipe_fds)
    server.send({"ready": os.getpid()})
    server.serve(0)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dualarm_bringup.forkserver")
    ap.add_argument(
        "--preload", nargs="*", default=list(NODE_MODULES), help="modules loaded before forking"
    )
    ap.add_argument(
        "--pipe-fds", nargs="*", type=int, default=[], help="write ends of the children's pipes"
    )
    args = ap.parse_args(argv)
    return serve(args.preload, args.pipe_fds)


# ---- the orchestrator's side
# -------------------------------------------------------------------------


class ForkServerError(RuntimeError):
    """The fork server did not start, or could not fork a child."""


class ForkedProcess:
    """The orchestrator's handle on a forked child: the ``subprocess.Popen`` methods the
    supervisor uses. The exit code comes from the server, which reaps the child."""

    stdin = stdout = stderr = None

    def __init__(self, server: "ForkServer", pid: int, args: list[str]):
        self._server, self.pid, self.args = server, pid, args
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._server.exit_code(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._server.cond:
            while self.poll() is None:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise subprocess.TimeoutExpired(self.args, timeout)
                self._server.cond.wait(None if left is None else min(left, 0.5))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """One launch's fork server: :meth:`start` it, :meth:`spawn` children, :meth:`close` it after
    they are stopped (a context manager does both ends)."""

    def __init__(
        self,
        env: Mapping[str, str],
        log_path: Path,
        preload: Sequence[str] = NODE_MODULES,
        pipes: int = 0,
    ):
        """pipes: how many children will have their stdout read (:meth:`spawn` with ``pipe``)."""
        self.env, self.log_path, self.preload = dict(env), Path(log_path), list(preload)
        self.n_pipes = int(pipes)
        self._pipes: list[tuple[int, int]] = []  # (read end here, write end in the server)
        self.proc: subprocess.Popen | None = None
        self.cond = threading.Condition()
        self._codes: dict[int, int] = {}
        self._replies: dict[int, dict] = {}
        self._ready: int | None = None
        self._gone = False
        self._next_id = 0
        self._lock = threading.Lock()  # one request at a time on the pipe

    def start(self) -> "ForkServer":
        """Start the server (its own session, the orchestrator's niceness, bound to us)."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        env = dict(self.env)
        env[lifeline.PARENT_ENV] = str(os.getpid())
        self._pipes = [os.pipe() for _ in range(self.n_pipes)]
        ends = [w for _r, w in self._pipes]
        cmd = [sys.executable, "-m", "dualarm_bringup.forkserver", "--preload", *self.preload]
        try:
            with self.log_path.open("w") as log:
                self.proc = subprocess.Popen(
                    cmd + (["--pipe-fds", *map(str, ends)] if ends else []),
                    env=env,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    stderr=log,
                    start_new_session=True,
                    pass_fds=ends,
                )
        finally:
            for w in ends:  # the server's and then the child's alone
                os.close(w)
        keep_niceness(self.proc.pid)
        threading.Thread(target=self._read, name="forkserver", daemon=True).start()
        return self

    def _read(self) -> None:
        for raw in self.proc.stdout:
            try:
                doc = json.loads(raw)
            except ValueError:
                continue
            with self.cond:
                if "ready" in doc:
                    self._ready = int(doc["ready"])
                elif "exit" in doc:
                    self._codes[int(doc["exit"])] = int(doc["code"])
                elif "id" in doc:
                    self._replies[int(doc["id"])] = doc
                self.cond.notify_all()
        with self.cond:
            self._gone = True
            self.cond.notify_all()

    def exit_code(self, pid: int) -> int | None:
        """The child's exit code once the server reported it (SIGKILL's when the server is gone
        and so is the child, which then died with it)."""
        with self.cond:
            code = self._codes.get(pid)
            if code is None and self._gone and not Path(f"/proc/{pid}").exists():
                code = self._codes[pid] = -signal.SIGKILL
            return code

    def spawn(
        self,
        argv: Sequence[str],
        module: str,
        env: Mapping[str, str],
        log_path: Path,
        cwd: str | Path | None = None,
        pipe: bool = False,
    ) -> ForkedProcess:
        """Fork a child that runs ``module.main()`` with ``sys.argv = argv`` (``python -m module
        ARGS`` becomes ``[module, ARGS]``), ``env`` and its log at ``log_path``. pipe: its stdout
        is one of the server's pipes, read through the handle's ``stdout`` (text, by line)."""
        argv = list(argv)
        if argv[1:2] == ["-m"]:
            argv = argv[2:]
        with self._lock:
            if pipe and not self._pipes:
                raise ForkServerError(f"no pipe left for {module} (the server has {self.n_pipes})")
            read_end, write_end = self._pipes.pop(0) if pipe else (None, None)
            req = {
                "argv": argv,
                "module": module,
                "env": dict(env),
                "cwd": str(cwd) if cwd else None,
                "log": str(log_path),
                "stdout_fd": write_end,
            }
            try:
                pid = self._request(req)
            except ForkServerError:
                if read_end is not None:
                    os.close(read_end)
                raise
        proc = ForkedProcess(self, pid, argv)
        if read_end is not None:
            proc.stdout = open(read_end, encoding="utf-8", errors="replace")
        return proc

    def _request(self, req: dict) -> int:
        """Send one fork request and wait for its answer: the child's pid."""
        self._next_id += 1
        rid = req["id"] = self._next_id
        try:
            self.proc.stdin.write((json.dumps(req) + "\n").encode())
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise ForkServerError(f"the fork server is gone ({exc}); log: {self.log_path}")
        deadline = time.monotonic() + READY_TIMEOUT_S
        with self.cond:
            while rid not in self._replies:
                if self._gone:
                    raise ForkServerError(f"the fork server ended; log: {self.log_path}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ForkServerError(
                        f"the fork server did not answer within {READY_TIMEOUT_S:.0f} s; "
                        f"log: {self.log_path}"
                    )
                self.cond.wait(min(left, 0.5))
            reply = self._replies.pop(rid)
        if "error" in reply:
            raise ForkServerError(f"{reply['error']} (log: {self.log_path})")
        return int(reply["pid"])

    def close(self, timeout_s: float = 10.0) -> None:
        """End the server (EOF on its stdin: it kills what is left of its children) and reap
        it."""
        for r, _w in self._pipes:  # never handed to a child
            os.close(r)
        self._pipes = []
        if self.proc is None:
            return
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5.0)
        self.proc.stdout.close()

    def __enter__(self) -> "ForkServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


if __name__ == "__main__":
    code = main()
    from dualarm_msgs_util.runtime import exit_now  # rclpy: loaded by every node's module

    # Without the interpreter's teardown of a thousand modules (numba's, rclpy's): 0.5 s of every
    # launch's stop. Its children are reaped and nothing else is left to save but the log.
    exit_now(code)
