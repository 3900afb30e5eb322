"""A child for the fork-server tests (tests/bringup/test_forkserver.py): ``main()`` writes what a
forked process sees -- its argv, an environment variable, its ids, whether numba was loaded before
it ran, what the server primed (a kernel's compiled signatures, JointState's type support,
``inspect``'s module map), its autogroup -- as one JSON line on stdout (its log), then sleeps
``argv[2]`` s and exits with code ``argv[1]``."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from dualarm_msgs_util.lifeline import PARENT_ENV


def _primed() -> dict:
    """What the server loaded for its children, looked up without loading anything."""
    kernels = sys.modules.get("dualarm_sim.kernels")
    js = sys.modules.get("sensor_msgs.msg._joint_state")
    inspect = sys.modules.get("inspect")
    return {
        "kernel_signatures": len(kernels.free_integrate.signatures) if kernels else 0,
        "joint_state_type_support": js is not None
        and js.Metaclass_JointState._TYPE_SUPPORT is not None,
        "inspect_files": len(inspect.modulesbyfile) if inspect else 0,
    }


def main() -> int:
    group = Path("/proc/self/autogroup")
    doc = {
        "primed": _primed(),
        "argv": sys.argv,
        "probe": os.environ.get("FORKED_PROBE"),
        "parent_env": os.environ.get(PARENT_ENV),
        "pid": os.getpid(),
        "ppid": os.getppid(),
        "sid": os.getsid(0),
        "pgid": os.getpgid(0),
        "numba_loaded": "numba" in sys.modules,
        "autogroup": group.read_text().strip() if group.exists() else None,
        "cwd": os.getcwd(),
    }
    print(json.dumps(doc), flush=True)
    time.sleep(float(sys.argv[2]))
    return int(sys.argv[1])
