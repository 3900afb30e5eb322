"""The launch's fork server (``dualarm_bringup.forkserver``), with real processes and its real
preload (numba, the node modules) but no rclpy context: a forked child is a process of its own
(session, group, log, argv, environment, niceness), bound to the server, its exit code (and a
signal's) reported as ``Popen.returncode`` is, and nothing outlives :meth:`ForkServer.close`.
The graphs that fork their nodes are tested end to end in test_ros_graph and test_faults."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dualarm_bringup.forkserver import ForkServer, enabled

HERE = Path(__file__).resolve().parents[1]


def _env(**extra) -> dict:
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    )
    env.update(extra)
    return env


def _report(log: Path, timeout: float = 30.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = log.read_text() if log.exists() else ""
        if text.endswith("\n"):
            return json.loads(text.splitlines()[0])
        time.sleep(0.02)
    raise AssertionError(f"{log}: no report: {log.read_text() if log.exists() else '(none)'}")


@pytest.fixture
def server(tmp_path):
    s = ForkServer(_env(FORKED_PROBE="server's"), tmp_path / "forkserver.log").start()
    yield s
    s.close()
    assert s.proc.returncode == 0, (tmp_path / "forkserver.log").read_text()


def test_a_forked_child_is_a_process_of_its_own_with_the_preload_in_place(server, tmp_path):
    log = tmp_path / "child.log"
    p = server.spawn(
        ["forked_child", "3", "0"], "forked_child", _env(FORKED_PROBE="child's"), log, cwd=tmp_path
    )
    assert p.wait(30) == 3 and p.returncode == 3 and p.poll() == 3
    doc = _report(log)
    assert doc["argv"] == ["forked_child", "3", "0"] and doc["probe"] == "child's"
    assert doc["pid"] == p.pid == doc["sid"] == doc["pgid"]  # its own session and group
    assert doc["ppid"] == server.proc.pid == int(doc["parent_env"])  # bound to the server
    assert doc["numba_loaded"] is True  # loaded by the server, not by the child
    # and what each node would fill at its start (forkserver.prime): the compiled kernels, the
    # message type supports, inspect's file-to-module map that rclpy's logger reads
    primed = doc["primed"]
    assert primed["kernel_signatures"] >= 1 and primed["joint_state_type_support"], primed
    assert primed["inspect_files"] > 500, primed
    assert doc["cwd"] == str(tmp_path)
    assert not Path(f"/proc/{p.pid}").exists()  # reaped by the server


@pytest.mark.skipif(not Path("/proc/self/autogroup").exists(), reason="no autogroups")
def test_a_forked_child_keeps_the_niceness_in_its_own_session(tmp_path):
    want = min(os.getpriority(os.PRIO_PROCESS, 0) + 2, 19)
    code = (
        "import os, sys; from pathlib import Path\n"
        "from dualarm_bringup.forkserver import ForkServer\n"
        f"os.nice(2); d = Path({str(tmp_path)!r})\n"
        "env = dict(os.environ)\n"
        "with ForkServer(env, d / 'fs.log', preload=[]) as s:\n"
        "    p = s.spawn(['forked_child', '0', '0'], 'forked_child', env, d / 'c.log')\n"
        "    sys.exit(p.wait(30))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr
    doc = _report(tmp_path / "c.log")
    assert doc["autogroup"].endswith(f" nice {want}"), (doc["autogroup"], want)


def test_signals_end_a_child_as_they_end_a_popen(server, tmp_path):
    p = server.spawn(["forked_child", "0", "30"], "forked_child", _env(), tmp_path / "c.log")
    _report(tmp_path / "c.log")
    with pytest.raises(subprocess.TimeoutExpired):
        p.wait(0.2)
    assert p.poll() is None
    os.killpg(p.pid, signal.SIGTERM)  # the supervisor signals the group
    assert p.wait(10) == -signal.SIGTERM


def test_close_kills_and_reaps_what_is_left(tmp_path):
    s = ForkServer(_env(), tmp_path / "fs.log", preload=[]).start()
    p = s.spawn(["forked_child", "0", "60"], "forked_child", _env(), tmp_path / "c.log")
    _report(tmp_path / "c.log")
    s.close()
    assert p.poll() == -signal.SIGKILL
    assert not Path(f"/proc/{p.pid}").exists() and s.proc.returncode == 0


def test_a_child_whose_module_fails_exits_1_with_the_traceback_in_its_log(server, tmp_path):
    p = server.spawn(["x"], "no_such_module_here", _env(), tmp_path / "c.log")
    assert p.wait(30) == 1
    assert (
        "ModuleNotFoundError: No module named 'no_such_module_here'"
        in (tmp_path / "c.log").read_text()
    )


def test_the_switch():
    assert enabled({}) and enabled({"DUALARM_FORK_SERVER": "1"})
    assert not enabled({"DUALARM_FORK_SERVER": "0"})


def test_a_piped_childs_stdout_reaches_its_handle_and_ends_with_it_alone(tmp_path):
    """Two piped children (the collector's and the composed process's case): each one's stdout
    comes through its own handle, its stderr to its log, and its pipe reads EOF as soon as it
    ends, while a sibling forked before it and one forked after it still run (neither holds its
    pipe open). ``python -m module ARGS`` runs as ``sys.argv = [module, ARGS]``."""
    server = ForkServer(_env(), tmp_path / "forkserver.log", pipes=2).start()
    try:
        sibling = server.spawn(["forked_child", "0", "30"], "forked_child", _env(), tmp_path / "s")
        a = server.spawn(
            [sys.executable, "-m", "forked_child", "0", "0.2"],
            "forked_child",
            _env(),
            tmp_path / "a.log",
            pipe=True,
        )
        b = server.spawn(
            ["forked_child", "4", "30"], "forked_child", _env(), tmp_path / "b.log", pipe=True
        )
        t0 = time.monotonic()
        lines = a.stdout.readlines()  # to EOF: a has ended, b and the sibling still run
        assert time.monotonic() - t0 < 20
        assert a.wait(10) == 0 and b.poll() is None and sibling.poll() is None
        assert json.loads(lines[0])["argv"] == ["forked_child", "0", "0.2"]
        assert (tmp_path / "a.log").read_text() == ""  # its stdout went to the pipe
        assert json.loads(b.stdout.readline())["argv"] == ["forked_child", "4", "30"]
        with pytest.raises(Exception, match="no pipe left"):
            server.spawn(
                ["forked_child", "0", "0"], "forked_child", _env(), tmp_path / "c", pipe=True
            )
        b.kill()
        assert b.wait(10) == -signal.SIGKILL and b.stdout.read() == ""
    finally:
        server.close()
    assert sibling.wait(10) == -signal.SIGKILL  # close() kills what is left
