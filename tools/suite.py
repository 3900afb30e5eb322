"""``make test``: the suite as two streams that run at the same time.

* **wall-clock**: the tests marked ``wallclock`` (tests/conftest.py says which and why: they assert
  on a robot's rate, a recorder's log times, how soon a graph stops, timeouts, realtime periods),
  one at a time, at normal priority, and with them the few marked ``serial`` (deterministic, run
  here to even out the two streams' lengths);
* **lockstep**: every other test, on ``--jobs`` pytest-xdist workers at ``nice`` 19. Their results
  do not depend on how fast they run (lockstep graphs, in-process numerics), so they take the CPU
  the wall-clock stream leaves: the kernel's scheduler gives a nice-0 process about 68 times the
  share of a nice-19 one, so the wall-clock tests see an almost idle machine.

A test of the lockstep stream waits 3 times as long for an event (a graph's endpoints matched, a
first progress line) before it calls it missing (tests/patience.py): at nice 19 on a busy machine
its graphs may be starved for minutes. The last lines name each stream's failed tests again, since
a CI page may show only the end of a long log.

The two pytest sessions never share a DDS domain: each holds a lock file per domain id it uses
(tests/conftest.py). Their output is interleaved line by line, each line tagged with its stream;
the summary at the end gives each stream's exit code and wall time. The exit code is the first
non-zero of the lockstep, then the wall-clock session (pytest's: 1 failed, 2 interrupted, 5 no
tests collected), 0 when both passed.

    python -m tools.suite [--jobs N] [pytest args for both sessions...]

Ctrl-C reaches both sessions (they are in the terminal's process group); SIGTERM to this process
is passed on to them; if this process is killed outright, both get SIGTERM from the kernel
(``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

from dualarm_msgs_util.lifeline import set_pdeathsig

#: The environment variable with a session's factor on its tests' event waits (tests/patience.py).
PATIENCE_ENV = "DUALARM_TEST_PATIENCE"

#: The two sessions: (tag, niceness, marker expression, uses the xdist workers, verbosity,
#: patience). The wall-clock stream prints a line per test (its tests take seconds each), the
#: other a dot. The nice-19 stream waits 3 times as long for an event before it calls it missing:
#: it may get little CPU for minutes.
STREAMS = (
    ("lockstep ", 19, "not wallclock and not serial", True, "-q", 3),
    ("wallclock", 0, "wallclock or serial", False, "-v", 1),
)

_lock = threading.Lock()

#: The lines of pytest's short summary that name a test that did not pass, per stream: printed
#: again at the very end, so that the last lines of a long log (all a CI page may show) say which.
_PROBLEM = ("FAILED ", "ERROR ")
_problems: dict[str, list[str]] = {}


def _relay(tag: str, pipe) -> None:
    for line in iter(pipe.readline, ""):
        with _lock:
            sys.stdout.write(f"{tag} | {line}")
            sys.stdout.flush()
            if line.startswith(_PROBLEM):
                _problems.setdefault(tag, []).append(line.rstrip("\n")[:400])
    pipe.close()


def _start(tag, nice, marks, xdist, verbosity, patience, jobs: int, extra: list[str]):
    cmd = [sys.executable, "-m", "pytest", verbosity, "-m", marks, *extra]
    if xdist:  # worksteal: a worker that runs dry takes tests queued for the other
        cmd[3:3] = ["-n", str(jobs), "--dist", "worksteal"]

    def child_setup():
        set_pdeathsig(signal.SIGTERM)
        if nice:
            os.nice(nice)

    env = dict(os.environ, PYTHONUNBUFFERED="1", **{PATIENCE_ENV: str(patience)})
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
        env=env,
        preexec_fn=child_setup,
    )
    t = threading.Thread(target=_relay, args=(tag, p.stdout), daemon=True)
    t.start()
    return p, t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="xdist workers of the lockstep stream")
    args, extra = ap.parse_known_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs {args.jobs}: must be >= 1")
    t0 = time.monotonic()
    running = [(s[0], *_start(*s, args.jobs, extra)) for s in STREAMS]

    def on_term(signum, _frame):
        for _tag, p, _t in running:
            if p.poll() is None:
                p.send_signal(signum)

    signal.signal(signal.SIGTERM, on_term)
    ended: dict[str, tuple[int, float]] = {}
    try:
        while len(ended) < len(running):
            for tag, p, t in running:
                if tag not in ended and p.poll() is not None:
                    t.join(10.0)
                    ended[tag] = (p.returncode, time.monotonic() - t0)
            time.sleep(0.2)
    except KeyboardInterrupt:  # the sessions got the same SIGINT: let them end and report
        for tag, p, t in running:
            try:
                p.wait(60.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            t.join(10.0)
            ended.setdefault(tag, (p.returncode, time.monotonic() - t0))
    for tag, (code, took) in ended.items():
        print(f"suite: {tag.strip()} stream exit {code} after {took:.0f} s", flush=True)
        for line in _problems.get(tag, []):
            print(f"suite: {tag.strip()}: {line}", flush=True)
    print(f"suite: {time.monotonic() - t0:.0f} s in all", flush=True)
    codes = [ended[tag][0] for tag, *_ in STREAMS]
    return next((c for c in codes if c != 0), 0)


if __name__ == "__main__":
    sys.exit(main())
