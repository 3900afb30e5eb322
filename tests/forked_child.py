"""A child for the fork-server tests (tests/bringup/test_forkserver.py): ``main()`` writes what a
forked process sees -- its argv, an environment variable, its ids, whether numba was loaded before
it ran, its autogroup -- as one JSON line on stdout (its log), then sleeps ``argv[2]`` s and exits
with code ``argv[1]``."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from dualarm_msgs_util.lifeline import PARENT_ENV


def main() -> int:
    group = Path("/proc/self/autogroup")
    doc = {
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
