"""Shared fixtures of the tests that start real rclpy processes over DDS.

* ``ros_env``: the environment of an isolated DDS graph -- a ``ROS_DOMAIN_ID`` of the test's own
  (unique within the session, offset by the pid so parallel sessions rarely collide),
  localhost-only discovery, no static peers. ``ros_domain`` is the same id as an int (for
  ``run_ros_graph(domain_id=...)`` and ``dualarm-run --domain-id``).
* ``procs``: processes a test started; at teardown any still running is stopped (SIGINT, wait,
  SIGKILL) and the test fails -- a test must stop what it starts.
* A session-wide check that no process of ours (a dualarm node, the recorder, the collector, the
  composed process, ``dualarm-run``) outlived the session. "Ours" = started by this session: every
  process started from here inherits ``DUALARM_TEST_SESSION=<pytest pid>`` (set below, before any
  test runs), so processes of other runs from the same venv (someone else's ``dualarm-run``) are
  never mistaken for leftovers.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dualarm_msgs_util.dds import TRANSPORT, graph_env

# rclpy contexts inside the pytest process use the graph's transport too (read at participant
# creation).
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
SESSION_VAR = "DUALARM_TEST_SESSION"
SESSION_ID = str(os.getpid())
os.environ[SESSION_VAR] = SESSION_ID  # inherited by every process a test starts

#: What identifies a process of the project in its command line (console scripts and modules).
OUR_PROGRAMS = (
    "plant_node",
    "trajectory_node",
    "fuzzy_controller_node",
    "disturbance_node",
    "effort_bridge_node",
    "stamp_relay_node",
    "dualarm_hardware.stamp_relay_node",
    "dualarm-record",
    "dualarm-run",
    "dualarm_bringup.collector",
    "dualarm_bringup.composed",
    "dualarm_recording.record_node",
    "dualarm_sim.plant_node",
    "dualarm_sim.disturbance_node",
    "dualarm_trajectory.trajectory_node",
    "dualarm_fuzzy_control.fuzzy_controller_node",
    "dualarm_hardware.effort_bridge_node",
    "ros_probe.py",
    "intruder.py",
    "dualarm_bringup.domain_probe",
    "dualarm_bringup.forkserver",  # the fork server, and the nodes forked from it
    "dualarm-sweep",
    "bin/dask ",
    "multiprocessing.spawn",
    "multiprocessing.forkserver",
    "dualarm_hardware.free_running_robot",
    "examples/",  # the example scripts (tests/examples)
)

# ---- domain ids
# --------------------------------------------------------------------------------------
#: Domains 1..99 (the orchestrator's default range is 100..199). Under pytest-xdist the workers
#: take disjoint stripes (worker w of n: the ids with (id - 1) % n == w), and a lock file per id
#: (held until the process exits) keeps two sessions on one machine (a developer's and CI's, say)
#: off each other's ids.
_DOMAIN_LO, _DOMAIN_N = 1, 99
_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp")) / "dualarm-test-domains"
_held: dict[int, object] = {}  # id -> open lock file, for the life of this process
_used: list[int] = []  # ids handed out, oldest first


def _stripe() -> list[int]:
    w = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    n = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    i = int(w[2:]) if w[2:].isdigit() else 0
    ids = [d for d in range(_DOMAIN_LO, _DOMAIN_LO + _DOMAIN_N) if (d - _DOMAIN_LO) % n == i]
    k = (os.getpid() * 7) % len(ids)  # sessions that share no lock dir still rarely collide
    return ids[k:] + ids[:k]


def _lock(d: int) -> bool:
    import fcntl

    if d in _held:
        return True
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    fh = open(_LOCK_DIR / f"{d}.lock", "a")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return False
    _held[d] = fh
    return True


def next_domain_id() -> int:
    """A domain id of this worker's stripe that no other session holds, new to this process while
    there are new ones (then the one handed out longest ago: its test has stopped its graph)."""
    fresh = [d for d in _stripe() if d not in _used]
    for d in fresh + list(_used):
        if _lock(d):
            if d in _used:
                _used.remove(d)
            _used.append(d)
            return d
    raise RuntimeError(
        f"every DDS domain id of this worker is held by another session ({_LOCK_DIR})"
    )


@pytest.fixture
def ros_domain() -> int:
    return next_domain_id()


@pytest.fixture
def ros_env(ros_domain) -> dict:
    """Environment of an isolated DDS graph: a domain id of its own, localhost discovery only."""
    env = graph_env(ros_domain)  # the orchestrator's: domain, localhost discovery, transport
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


def stop_process(p: subprocess.Popen, int_timeout: float = 5.0) -> str:
    """SIGINT (to the process group when it leads one), wait, then SIGKILL. Returns how it
    ended."""
    if p.poll() is not None:
        return f"exited {p.returncode}"
    own_group = False
    try:
        own_group = os.getpgid(p.pid) == p.pid
    except ProcessLookupError:
        pass

    def sig(s):
        try:
            if own_group:
                os.killpg(p.pid, s)
            else:
                p.send_signal(s)
        except ProcessLookupError:
            pass

    sig(signal.SIGINT)
    try:
        p.wait(int_timeout)
        return "SIGINT"
    except subprocess.TimeoutExpired:
        sig(signal.SIGKILL)
        p.wait(5)
        return "SIGKILL"


@pytest.fixture
def procs():
    """Processes started by a test; all are gone (killed if need be) after it, and the test fails
    if one was still running at teardown."""
    started: list[subprocess.Popen] = []
    yield started
    leftovers = []
    for p in started:
        if p.poll() is None:
            leftovers.append((p.pid, p.args, stop_process(p)))
        for fh in (p.stdin, p.stdout, p.stderr):
            if fh is not None:
                try:
                    fh.close()
                except OSError:
                    pass
    assert not leftovers, f"processes left running at teardown: {leftovers}"


# ---- processes of ours, from /proc
# ------------------------------------------------------------------


def _read(path: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return b""


def _state(pid: int) -> str:
    stat = _read(f"/proc/{pid}/stat").decode(errors="replace")
    try:
        return stat.rsplit(")", 1)[1].split()[0]
    except IndexError:
        return ""


def pid_alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    st = _state(pid)
    return bool(st) and st not in ("Z", "X")


def our_processes(session: str | None = SESSION_ID) -> dict[int, str]:
    """{pid: command line} of live (non-zombie) processes of this project started from the venv's
    python, excluding this process; with ``session``, only those carrying this session's marker."""
    me = os.getpid()
    venv_python = str(VENV_BIN / "python")
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == me:
            continue
        pid = int(entry)
        cmd = _read(f"/proc/{pid}/cmdline").replace(b"\0", b" ").decode(errors="replace").strip()
        if not cmd or not any(prog in cmd for prog in OUR_PROGRAMS):
            continue
        if venv_python not in cmd and str(VENV_BIN) not in cmd and ".venv/bin/" not in cmd:
            continue
        if session is not None:
            env = _read(f"/proc/{pid}/environ").split(b"\0")
            if f"{SESSION_VAR}={session}".encode() not in env:
                continue
        if pid_alive(pid):
            out[pid] = cmd
    return out


def graph_processes(domain: int) -> dict[int, str]:
    """Live processes of this session on ``domain`` ({pid: cmdline})."""
    out = {}
    for pid, cmd in our_processes().items():
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in env:
            out[pid] = cmd
    return out


@pytest.fixture(scope="session", autouse=True)
def no_process_left_behind():
    """After the session, no process this session started is alive (they are killed, and the
    session errors)."""
    yield
    deadline = time.monotonic() + 5.0
    left = our_processes()
    while left and time.monotonic() < deadline:  # a process in its bounded shutdown
        time.sleep(0.1)
        left = our_processes()
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not left, "processes of this test session still alive after it: " + "; ".join(
        f"{pid}: {cmd}" for pid, cmd in left.items()
    )


# Reruns, and why. A test that asserts on wall-clock behaviour (marker wallclock) measures a
# non-real-time OS: a scheduler stall of a whole graph (seen: a free-running robot paused 333 ms on
# an idle machine, a bridge's stop past its 4 s) fails it without a fault of the code, so it gets
# two more tries (pytest-rerunfailures); a real bug fails all three. A test of the lockstep stream
# (`make test` runs it at nice 19) is rerun once only when the harness's own wall-clock deadline
# expired (a subprocess or a wait timed out while the stream was starved of CPU); a failed
# assertion there is never rerun. Reruns are listed in the summary ("why tests were rerun").
WALLCLOCK_RERUNS = 2
STARVED_RERUNS = 1
STARVED = [r"TimeoutExpired", r"timed out", r"Timeout"]


#: Test modules that start rclpy processes (every test in them may get the reruns).
PROCESS_MODULES = {
    "test_ros_graph",
    "test_nodes",
    "test_realtime",
    "test_record",
    "test_hardware_swap",
    "test_stamp_relay",
    "test_ament_layout",
}


def pytest_sessionstart(session):
    """The compiled core's machine code on disk before any test: node processes that a test starts
    in parallel then load it instead of each compiling it (a minute each on a busy machine)."""
    # A shell starts a background job (`make test &`) with SIGINT ignored, and every process a
    # test starts would inherit that: the tests that stop a graph or a recorder with SIGINT would
    # then wait for a stop that never comes. The suite's processes get the default, as from a
    # terminal.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    from dualarm_engine.inprocess import warm_up

    warm_up()


#: Modules whose tests assert on wall-clock behaviour (a robot's rate, a recorder's log times, how
#: soon a graph stops, timeouts, realtime periods). Beside other graphs on two cores such tests
#: fail for the load, not the code (seen: a free-running robot's catch-up burst read as 1786 Hz, a
#: SIGINT stop past its 15 s). `make test` (tools/suite.py) runs them one at a time at normal
#: priority (`-m wallclock`), while every other test runs on two xdist workers at nice 19, taking
#: only the CPU these leave.
WALLCLOCK_MODULES = {
    "test_realtime",
    "test_record",
    "test_controller_manager_node",
    "test_hardware_engine",
    "test_free_running",
    "test_hardware_swap",
    "test_stamp_relay",
}
#: Single tests of other modules that do (the rest of their module is deterministic lockstep).
WALLCLOCK_TESTS = {
    # the live view's throttle, checked against the run's wall time (at most 30 states a wall
    # second, and fewer than the run's 2301): at nice 19 on a slow machine the run took 116 s
    "test_a_watched_lockstep_run_equals_the_inprocess_engine_and_shows_its_own_data",
    # the recorder keeps up with a lockstep graph (> 90 % of the tip wrenches in the bag, the
    # rest reported lost): at nice 19 beside the wall-clock tests it lost 21 %
    "test_composed_mujoco_run_equals_the_inprocess_engine_and_records_the_tip_wrenches",
    # the same for the closed chain (the bag complete): at nice 19 its recorder lost 85, and in
    # another run 678, of each controller's 2300 commands, the composed process exec'd or forked
    "test_composed_run_equals_the_inprocess_engine",
    # and for the composed mujoco grip run (the bag complete): at nice 19 its recorder lost 61
    # messages of each of four topics (the closed-chain variant, separate processes, stays)
    "test_lockstep_grip_run_equals_the_inprocess_engine[mujoco-True-0.0]",
    # and for the read_bag example's composed recorded run (the bag's arrays equal the CSV): at
    # nice 19 no column was equal. These are all the composed recorded runs of the suite: a
    # composed process steps fast, and a recorder beside it keeps up only with a core to itself.
    "test_read_bag_records_a_run_and_its_arrays_equal_the_csv",
    # test_faults: how soon a graph stops, and a collector SIGSTOPped while the plant runs
    "test_sigkill_of_dualarm_run_ends_the_whole_graph_and_the_bag_stays_readable",
    "test_two_ctrl_c_shorten_the_stop_and_still_stop_everything_recorder_included",
    "test_a_collector_that_falls_behind_holds_the_plant_and_nothing_is_lost",
    "test_without_the_window_a_collector_that_falls_behind_loses_messages_and_says_so",
    "test_lifeline_survives_the_wheels_reexec_and_ends_the_child_with_its_parent",
    # test_ros_graph
    "test_cli_sigint_mid_run_stops_the_whole_graph",
    "test_cli_sigterm_mid_run_stops_the_whole_graph",
    "test_a_hung_plant_ends_the_run_on_the_stall_timeout_with_every_stack_in_the_logs",
    "test_a_controller_killed_mid_run_is_named_and_every_child_is_reaped",
    "test_realtime_composed_with_the_manager_runs_to_t_end_with_the_watchdog_quiet",
    "test_hardware_stand_in_tracks_the_free_running_robot",
    # a free-running robot beside the live view: beside a graph test its states stalled 50 ms
    "test_the_hardware_engine_serves_the_robots_states_live_in_wall_time",
    # a node alone whose wall-clock timeouts (lockstep_timeout_s, command_timeout_s) are the test
    "test_plant_node_alone_without_trigger_resends_t0_then_times_out_naming_what_is_missing",
    "test_effort_bridge_rejects_and_counts_malformed_commands_and_never_sends_them",
}

#: Tests that do not depend on speed but run in the serial stream all the same (marker serial), to
#: even out the two streams' lengths. Since stops lost their fixed waits the lockstep stream is the
#: longer (371 s against 356 s and 338 s in two fresh-clone runs): its mujoco full lockstep run
#: (13 CPU-s at the machine's fast speed) runs here.
SERIAL_TESTS: set[str] = {"test_lockstep_ros_run_equals_the_inprocess_engine[mujoco-pi_pd]"}


def pytest_collection_modifyitems(config, items):
    # Long fault-injection cases and the soak run only when asked for (`make soak`: -m soak).
    soak = "soak" in (config.option.markexpr or "")
    for item in items:
        if item.get_closest_marker("soak") is not None and not soak:
            item.add_marker(pytest.mark.skip(reason="soak case: make soak"))
        uses_ros = (
            item.get_closest_marker("ros") is not None
            or item.module.__name__.split(".")[-1] in PROCESS_MODULES
            or {"procs", "ros_env", "ros_domain"} & set(getattr(item, "fixturenames", ()))
        )
        module = item.module.__name__.split(".")[-1]
        wallclock = (
            module in WALLCLOCK_MODULES
            or item.originalname in WALLCLOCK_TESTS
            or item.name in WALLCLOCK_TESTS
        )
        if wallclock:
            item.add_marker(pytest.mark.wallclock)
        elif item.originalname in SERIAL_TESTS or item.name in SERIAL_TESTS:
            item.add_marker(pytest.mark.serial)
        if not uses_ros or item.get_closest_marker("flaky") is not None:
            continue
        if wallclock:
            item.add_marker(pytest.mark.flaky(reruns=WALLCLOCK_RERUNS, reruns_delay=1))
        else:
            item.add_marker(
                pytest.mark.flaky(reruns=STARVED_RERUNS, reruns_delay=1, only_rerun=STARVED)
            )


# A failed graph test shows the end of every log its processes wrote (tmp_path/**/*.log): in CI the
# output is all there is, and the orchestrator's stack dumps of a hung run land in those logs.
LOG_TAIL_LINES = 30
LOG_FILES_SHOWN = 12


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed or call.when != "call":
        return
    tmp = getattr(item, "funcargs", {}).get("tmp_path")
    if tmp is None:
        return
    logs = sorted(Path(tmp).rglob("*.log"), key=lambda p: p.stat().st_mtime, reverse=True)[
        :LOG_FILES_SHOWN
    ]
    for path in sorted(logs):
        try:
            lines = path.read_text(errors="replace").splitlines()
        except OSError:
            continue
        if lines:
            report.sections.append(
                (
                    f"log {path.relative_to(tmp)} (last {LOG_TAIL_LINES} lines)",
                    "\n".join(lines[-LOG_TAIL_LINES:]),
                )
            )


# Why a test was rerun, in the summary: a flake that a rerun hides is still worth a look.
_RERUN_REASONS: list[tuple[str, str]] = []


def pytest_runtest_logreport(report):
    if report.outcome == "rerun":
        text = getattr(report, "longreprtext", "") or ""
        lines = [ln for ln in text.splitlines() if ln.startswith("E ")] or text.splitlines()[-3:]
        _RERUN_REASONS.append((report.nodeid, "\n".join(lines[:6])))


def pytest_terminal_summary(terminalreporter):
    if _RERUN_REASONS:
        terminalreporter.section("why tests were rerun")
        for nodeid, why in _RERUN_REASONS:
            terminalreporter.write_line(f"{nodeid}:\n{why}")
