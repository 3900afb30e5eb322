"""A child of ``dualarm-run`` ends when ``dualarm-run`` ends, whatever killed it (SIGKILL too).

Linux gives two means, and a graph process uses both (:func:`install`, called first thing in every
node, collector, composed and recorder ``main``):

* ``PR_SET_PDEATHSIG``: the kernel sends the process a signal when its parent dies. It is set
  here, in the child's own Python code, so it is in place after the interpreter re-exec the PyPI
  ROS wheels do at start-up (``ros_wheels_bootstrapper``: an ``execve`` with the same pid). The
  setting would survive that ``execve`` anyway, as the interpreter is not set-user-ID (checked:
  ``prctl(PR_GET_PDEATHSIG)`` after the re-exec still returns what the parent's ``preexec_fn``
  set). "The parent dies" means the thread that forked the child: the orchestrator starts its
  children from its main thread.
* a watchdog thread that compares ``os.getppid()`` with the supervisor's pid every
  :data:`WATCH_PERIOD_S`: it covers a parent that died before the ``prctl``, and when the signal
  is one the process handles (SIGTERM, the recorder, which then closes its bag), it sends SIGKILL
  :data:`GRACE_S` later if the process is still alive.

The supervisor's pid comes in the environment variable :data:`PARENT_ENV` (set by the orchestrator
for its children only); it is removed on reading, so whatever the child starts in turn is not
bound to the orchestrator. Without it (a node started by hand, ``ros2 run``), :func:`install` does
nothing. No rclpy.
"""

from __future__ import annotations

import ctypes
import os
import signal
import threading
import time

__all__ = ["GRACE_S", "PARENT_ENV", "WATCH_PERIOD_S", "install", "pdeathsig", "set_pdeathsig"]

#: Environment variable holding the pid of the process whose death must end this one.
PARENT_ENV = "DUALARM_PARENT_PID"
#: Period (s) of the watchdog's check of the parent pid.
WATCH_PERIOD_S = 0.25
#: Time (s) a process that handles the death signal gets before the watchdog sends SIGKILL.
GRACE_S = 3.0

_PR_SET_PDEATHSIG = 1
_PR_GET_PDEATHSIG = 2


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def set_pdeathsig(sig: int) -> None:
    """Ask the kernel for ``sig`` when the parent (the thread that forked us) dies (OSError if
    refused)."""
    if _libc().prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG): {os.strerror(err)}")


def pdeathsig() -> int:
    """The parent-death signal set for this process (0: none)."""
    v = ctypes.c_int(0)
    _libc().prctl(_PR_GET_PDEATHSIG, ctypes.byref(v), 0, 0, 0)
    return v.value


def _watch(parent: int, sig: int, grace_s: float, period_s: float) -> None:
    while os.getppid() == parent:
        time.sleep(period_s)
    # The parent is gone. The kernel has sent ``sig`` already (unless the parent died before our
    # prctl); send it ourselves too, then make sure.
    try:
        os.kill(os.getpid(), sig)
    except OSError:  # pragma: no cover
        pass
    time.sleep(grace_s)
    os.kill(os.getpid(), signal.SIGKILL)


def install(
    sig: int = signal.SIGKILL,
    *,
    grace_s: float = GRACE_S,
    period_s: float = WATCH_PERIOD_S,
    watch: bool = True,
) -> int | None:
    """Bind this process's life to the supervisor named by :data:`PARENT_ENV`; returns its pid, or
    None when there is none (nothing is done).

    sig: what the process gets when the supervisor dies: SIGKILL for graph nodes (nothing to
    save), SIGTERM for the recorder (its handler closes the bag; SIGKILL ``grace_s`` later).
    watch: start the watchdog thread; False for a process that forks (the fork server), which
    then has the kernel's signal only.
    """
    value = os.environ.pop(PARENT_ENV, None)
    if not value:
        return None
    try:
        parent = int(value)
    except ValueError:
        return None
    set_pdeathsig(sig)
    if os.getppid() != parent:  # died before the prctl: the kernel will not tell us
        os._exit(1)
    if not watch:
        return parent
    threading.Thread(
        target=_watch, args=(parent, sig, grace_s, period_s), name="lifeline", daemon=True
    ).start()
    return parent
