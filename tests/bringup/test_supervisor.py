"""The supervisor's children keep the orchestrator's niceness although each leads its own session
(``dualarm_bringup.supervisor.keep_niceness``), and a node whose clean-up hangs ends by itself
within the stop's SIGINT grace. No rclpy in the children: a plain ``sleep`` and a plain Python."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from patience import patient

HAS_AUTOGROUP = Path("/proc/self/autogroup").exists()

# Runs at a higher niceness than the test: starts a child the way the orchestrator does, prints the
# child's autogroup line ("/autogroup-123 nice 7") and stops it.
_SUPERVISED = """
import sys, tempfile
from pathlib import Path
from dualarm_bringup.supervisor import Child, start
child = start(Child("sleeper", ["sleep", "30"], Path(tempfile.mkdtemp()) / "sleeper.log"), env={})
print(Path(f"/proc/{child.pid}/autogroup").read_text().strip())
print(Path("/proc/self/autogroup").read_text().strip())
child.proc.kill()
child.proc.wait()
"""


@pytest.mark.skipif(not HAS_AUTOGROUP, reason="the kernel has no autogroup scheduling")
def test_a_child_in_its_own_session_keeps_the_orchestrators_niceness():
    want = min(os.getpriority(os.PRIO_PROCESS, 0) + 3, 19)
    out = subprocess.run(
        [sys.executable, "-c", _SUPERVISED],
        preexec_fn=lambda: os.nice(3),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    child_group, own_group = out.stdout.split("\n")[:2]
    assert child_group != own_group  # the child leads a session, so a task group, of its own
    assert child_group.endswith(f" nice {want}"), (child_group, want)


# A node's clean-up as runtime.main_for bounds it: on SIGINT, faulthandler's exit timer, then a
# call that never returns (as destroy_node once hung in the middleware on CI).
_HANGS_IN_CLEANUP = """
import faulthandler, signal, sys, time
limit_s = float(sys.argv[1])
def on_int(*_):
    faulthandler.dump_traceback_later(limit_s, exit=True)
    while True:
        time.sleep(60)
signal.signal(signal.SIGINT, on_int)
print("ready", flush=True)
while True:
    time.sleep(60)
"""


def test_a_node_whose_cleanup_hangs_ends_by_itself_within_the_sigint_grace(tmp_path):
    from dualarm_bringup.supervisor import INT_TIMEOUT_S, Child, start, stop
    from dualarm_msgs_util.runtime import CLEANUP_LIMIT_S

    assert INT_TIMEOUT_S >= CLEANUP_LIMIT_S + 0.5, (INT_TIMEOUT_S, CLEANUP_LIMIT_S)
    cmd = [sys.executable, "-c", _HANGS_IN_CLEANUP, str(CLEANUP_LIMIT_S)]
    child = start(
        Child("node", cmd, tmp_path / "node.log", stdout_pipe=True), env=dict(os.environ)
    )
    assert child.proc.stdout.readline().strip() == "ready"
    # the grace stretched by the session's patience only: at nice 19 the child's faulthandler
    # thread may wait for a CPU past the bound (the bound and the grace are compared above)
    how = stop([child], int_timeout_s=patient(INT_TIMEOUT_S))
    assert how == {"node": "SIGINT"}, how  # no SIGTERM was needed
    assert child.proc.returncode == 1  # faulthandler's exit: the hang is not hidden
    log = (tmp_path / "node.log").read_text()
    assert f"Timeout (0:00:0{CLEANUP_LIMIT_S:.0f})!" in log, log
