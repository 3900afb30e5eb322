"""The supervisor's children keep the orchestrator's niceness although each leads its own session
(``dualarm_bringup.supervisor.keep_niceness``). No rclpy: the child is a plain ``sleep``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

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
