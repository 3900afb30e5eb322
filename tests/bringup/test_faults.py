"""Fault injection against ``dualarm-run`` (issue 11): each fault ends with a clear error or with
results equal to a clean run, never with a wrong exit 0 or a process left behind.

* bad options and unusable run directories: exit 2 and one line naming option, key and value,
  before anything starts (in-process calls of ``run.main``, nothing is started);
* the orchestrator SIGKILLed, or interrupted twice: every process of its graph ends (<= 5 s);
* a second run, or any other participant, on the run's domain: refused before the start, and the
  run that was there stays bit-identical; a second graph's node that no lock or probe kept out
  (another tool's): a running graph fails naming it, and so does a graph started beside it;
* foreign publishers of well-formed commands and states (stamped now, ahead, behind, past t_end):
  the run fails (exit 1) naming the foreign node and topic.

Long cases (every garbage mode, the soak) carry the ``soak`` marker: ``make soak`` (README).
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util import lifeline
from dualarm_bringup import run as run_cli
from dualarm_bringup.preflight import DOMAIN_MAX, fastdds_ports, probe_domain
from dualarm_bringup.supervisor import keep_niceness

from conftest import stop_process
from patience import patient

BIN = Path(sys.executable).parent
TESTS = Path(__file__).resolve().parents[1]
INTRUDER = TESTS / "intruder.py"
_PROGRESS = re.compile(r"(\d+\.\d\d)/\d+\.\d\d s sim")


def graph_processes(domain: int) -> dict[int, str]:
    from conftest import graph_processes as live

    return live(domain)


def kill_all(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def wait_gone(domain: int, limit_s: float) -> tuple[float, dict]:
    t0 = time.monotonic()
    left = graph_processes(domain)
    while left and time.monotonic() - t0 < limit_s:
        time.sleep(0.05)
        left = graph_processes(domain)
    return time.monotonic() - t0, left


class Run:
    """``dualarm-run`` as a subprocess whose stderr is read (progress bar included)."""

    def __init__(self, procs, env, *args):
        self.p = subprocess.Popen(
            [str(BIN / "dualarm-run"), *args],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        keep_niceness(self.p.pid)  # its own session: keep the suite's nice (tools/suite.py)
        procs.append(self.p)
        self.err: list[str] = []
        self.progressed = threading.Event()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self):  # tqdm redraws with \r: characters, not lines
        buf = ""
        while ch := self.p.stderr.read(1):
            buf += ch
            self.err.append(ch)
            m = _PROGRESS.findall(buf[-200:])
            if m and float(m[-1]) > 0.0:
                self.progressed.set()

    def wait(self, timeout: float = 180.0) -> tuple[int, str]:
        code = self.p.wait(timeout)
        self._t.join(5.0)
        return code, "".join(self.err)


def cli(domain: int, out: Path, *extra: str) -> list[str]:
    return [
        "--plant",
        "paper",
        "--out",
        str(out),
        "--no-report",
        "--domain-id",
        str(domain),
        *extra,
    ]


# ---- before anything starts -----------------------------------------------------------------


def run_main(argv) -> int:
    """``dualarm-run`` in this process; the signal handlers it installs are put back after."""
    old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        return run_cli.main(list(argv))
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main_code(capsys, *argv) -> tuple[int, str]:
    code = run_main(argv)
    return code, capsys.readouterr().err


@pytest.fixture
def far_params(tmp_path) -> Path:
    f = tmp_path / "far.yaml"
    f.write_text("/**:\n  ros__parameters:\n    load_final_m: [-0.3, 2.5]\n")
    return f


def _bad_cases(tmp: Path, far: Path):
    (tmp / "afile").write_text("x")
    (tmp / "notarun").mkdir()
    (tmp / "notarun" / "thesis.tex").write_text("x")
    (tmp / "earlier").mkdir()
    (tmp / "earlier" / "metrics.json").write_text("{}")
    o = str(tmp / "new")
    return [
        (["--out", str(tmp / "afile")], ["--out", "afile", "is a file"]),
        (["--out", str(tmp / "afile" / "sub")], ["--out", "afile is a file"]),
        (["--out", str(tmp / "notarun"), "--overwrite"], ["not a dualarm run directory"]),
        (["--out", str(tmp / "earlier")], ["holds an earlier run", "metrics.json", "--overwrite"]),
        (["--out", "/sys/dualarm-test"], ["--out /sys/dualarm-test", "cannot write"]),
        (["--out", o, "--real-time-factor", "-1"], ["--real-time-factor -1.0", "> 0"]),
        (["--out", o, "--timing", "realtime", "--real-time-factor", "nan"], ["nan"]),
        (["--out", o, "--real-time-factor", "2"], ["--timing realtime only"]),
        (["--out", o, "--domain-id", "999"], ["--domain-id 999", f"0..{DOMAIN_MAX}", "65535"]),
        (["--out", o, "--domain-id", "-5"], ["--domain-id -5"]),
        (["--out", o, "--t-end", "-1"], ["--t-end -1.0"]),
        (["--out", o, "--t-end", "inf"], ["--t-end inf"]),
        (["--out", o, "--engine", "inprocess", "--composed"], ["--composed", "--engine ros"]),
        (
            ["--out", o, "--params", str(far)],
            ["out of reach", "load_final_m = [-0.3, 2.5]", "far.yaml", "link_length_m"],
        ),
    ]


def test_bad_options_and_unusable_out_dirs_exit_2_with_one_line_before_anything(
    tmp_path, capsys, far_params
):
    for argv, needles in _bad_cases(tmp_path, far_params):
        code, err = main_code(capsys, "--no-progress", *argv)
        assert code == 2, (argv, err)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("dualarm-run: error: "), (argv, err)
        for n in needles:
            assert n in lines[0], (argv, n, lines[0])
    assert not (tmp_path / "new").exists()  # nothing was created
    assert (tmp_path / "notarun" / "thesis.tex").exists()  # nothing was cleared


def test_no_space_on_the_out_file_system_exits_2(tmp_path, capsys):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], check=False)
    if r.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (not root?)")
    try:
        code, err = main_code(capsys, "--no-progress", "--out", str(mnt / "run"))
        assert code == 2 and "MiB free" in err and "needs about" in err, err
        assert not (mnt / "run").exists()
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_domain_ports_are_those_of_fast_dds():
    assert fastdds_ports(0)["discovery multicast"] == 7400
    assert fastdds_ports(DOMAIN_MAX)["user unicast"] + 2 * 60 <= 65535
    assert fastdds_ports(DOMAIN_MAX + 1)["discovery multicast"] > 65535 - 250


def test_an_earlier_run_is_replaced_only_with_overwrite_and_nothing_of_it_stays(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--engine", "inprocess", "--plant", "paper", "--controller", "pd", "--t-end", "0.05"]
    args += ["--out", str(out), "--no-report", "--no-progress"]
    code, err = main_code(capsys, *args)
    assert code == 0, err
    # t_end < t_grasp: a documented warning, and the run goes on
    assert "warning: --t-end = 0.05 s ends before the grasp (t_grasp_s = 2 s)" in err
    (out / "timeseries_pi_pd.csv").write_text("left from an earlier run\n")
    first = (out / "timeseries_pd.csv").read_bytes()
    code, err = main_code(capsys, *args)
    assert code == 2 and "holds an earlier run" in err, err
    code, err = main_code(capsys, *args, "--overwrite")
    assert code == 0, err
    assert not (out / "timeseries_pi_pd.csv").exists()
    assert (out / "timeseries_pd.csv").read_bytes() == first
    assert json.loads((out / "run.json").read_text())["argv"][-1] == "--overwrite"


# ---- the orchestrator dies or is interrupted ------------------------------------------------


def test_lifeline_survives_the_wheels_reexec_and_ends_the_child_with_its_parent(tmp_path):
    """A parent (not the test) starts a child with the lifeline; SIGKILL of the parent ends it."""
    child = (
        "import os, signal, sys, time\n"
        "from dualarm_msgs_util import lifeline\n"
        "lifeline.install(signal.SIGKILL)\n"
        "boot = os.environ.get('_ROS_WHEELS_BOOTSTRAP_COMPLETE')\n"
        "print(os.getpid(), lifeline.pdeathsig(), boot, flush=True)\n"
        "time.sleep(60)\n"
    )
    parent = (
        "import os, subprocess, sys, time\n"
        f"env = dict(os.environ, {lifeline.PARENT_ENV}=str(os.getpid()))\n"
        "env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)\n"
        f"subprocess.Popen([sys.executable, '-c', {child!r}], env=env, start_new_session=True)\n"
        "time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    try:
        pid, sig, boot = p.stdout.readline().split()
        assert int(sig) == signal.SIGKILL  # set, and in place after the ROS wheels' re-exec
        assert boot == "1"
        p.kill()
        p.wait(5)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5 and Path(f"/proc/{pid}").exists():
            st = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            if st == "Z":
                break
            time.sleep(0.02)
        assert time.monotonic() - t0 < 2.0, "the child outlived its parent"
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.ros
def test_sigkill_of_dualarm_run_ends_the_whole_graph_and_the_bag_stays_readable(
    tmp_path, ros_env, ros_domain, procs
):
    run = Run(procs, ros_env, *cli(ros_domain, tmp_path / "run", "--controller", "pd"))
    assert run.progressed.wait(patient(60.0)), "".join(run.err)[-2000:]
    seen = graph_processes(ros_domain)
    assert len(seen) >= 9, seen  # dualarm-run, the collector, seven nodes, the recorder
    os.kill(run.p.pid, signal.SIGKILL)
    took, left = wait_gone(ros_domain, 10.0)
    kill_all(left)
    run.wait(10)
    assert not left, f"orphans {took:.1f} s after SIGKILL: {left}"
    assert took <= 5.0
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "run" / "bag" / "pd") as r:  # the recorder closed it on SIGTERM
        assert r.message_count > 0


@pytest.mark.ros
def test_two_ctrl_c_shorten_the_stop_and_still_stop_everything_recorder_included(
    tmp_path, ros_env, ros_domain, procs
):
    run = Run(procs, ros_env, *cli(ros_domain, tmp_path / "run", "--controller", "pd"))
    assert run.progressed.wait(patient(60.0)), "".join(run.err)[-2000:]
    t0 = time.monotonic()
    os.kill(run.p.pid, signal.SIGINT)
    time.sleep(0.3)
    os.kill(run.p.pid, signal.SIGINT)
    code, err = run.wait(30)
    took = time.monotonic() - t0
    left = graph_processes(ros_domain)
    kill_all(left)
    assert code == 130, err[-2000:]
    assert "interrupted again: stopping now, the recorder closes its bag" in err
    assert not left, left
    assert took < 10.0
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "run" / "bag" / "pd") as r:
        assert r.message_count > 0


# ---- one graph per domain -------------------------------------------------------------------


def _inprocess_csv(tmp_path, controller: str, t_end: str) -> bytes:
    return _inprocess_csv_path(tmp_path, controller, t_end).read_bytes()


def _inprocess_csv_path(tmp_path, controller: str, t_end: str) -> Path:
    out = tmp_path / f"ref_{controller}"
    code = run_main(
        [
            "--engine",
            "inprocess",
            "--plant",
            "paper",
            "--controller",
            controller,
            "--t-end",
            t_end,
            "--out",
            str(out),
            "--no-report",
            "--no-progress",
        ]
    )
    assert code == 0
    return out / f"timeseries_{controller}.csv"


#: Sim time (s) of the paused-collector runs: 2,000 steps at the default 0.5 ms, twice the data
#: topics' 1000-sample history and four times the collector window.
PAUSED_RUN_T_END = 1.0
#: Longest pause (s, wall) of the collector in the run without the window.
PAUSE_MAX_S = 6.0


def _paused_collector_run(tmp_path, ros_domain, window: int | None, **kw):
    """A lockstep run (separate processes, 1 s of the default scenario: 2,000 steps) whose
    collector is SIGSTOPped once sim time runs; ``window``: the plant's collector_window_steps
    (None: what dualarm-run sets). With the window the pause lasts 3 s, and the plant waits up
    to 30 s for the resumed collector (its lockstep_timeout_s): what the collector's socket
    dropped while it was stopped comes back by reliable repair, in rounds of the writers'
    heartbeats, which on a loaded machine took past the default 10 s once. Without the window
    the pause lasts until the plant has published its last step, at most PAUSE_MAX_S (under the
    run's stall timeout, 8 s of no progress, which a pause past it would end on instead): the
    collector then has more to take than the data topics' 1000-sample history (a 3 s pause on a
    slow machine let the graph make fewer steps than that, and nothing was lost)."""
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_engine.inprocess import node_overrides
    from dualarm_bringup.orchestrator import run_ros_graph

    paused = {}
    plant_log = tmp_path / "run" / "logs" / "pd" / "plant.log"

    def plant_done() -> bool:
        return plant_log.exists() and "run complete" in plant_log.read_text(errors="replace")

    def on_started(children):
        def pause():
            time.sleep(0.3)
            pid = children["collector"].pid
            os.kill(pid, signal.SIGSTOP)
            paused["t"] = time.monotonic()
            if window is None or window > 0:
                time.sleep(3.0)
            else:
                deadline = time.monotonic() + PAUSE_MAX_S
                while not plant_done() and time.monotonic() < deadline:
                    time.sleep(0.05)
            os.kill(pid, signal.SIGCONT)

        threading.Thread(target=pause, daemon=True).start()

    ov = node_overrides("paper", "pd", PAUSED_RUN_T_END)
    if window is not None:
        ov.setdefault("plant", {})["collector_window_steps"] = window
    if window is None or window > 0:
        ov.setdefault("plant", {})["lockstep_timeout_s"] = 30.0
    res = run_ros_graph(
        default_param_files("paper"),
        "paper",
        "pd",
        tmp_path / "run",
        overrides=ov,
        domain_id=ros_domain,
        record=False,
        progress=False,
        on_started=on_started,
        **kw,
    )
    assert "t" in paused
    return res


@pytest.mark.ros
def test_a_collector_that_falls_behind_holds_the_plant_and_nothing_is_lost(
    tmp_path, ros_env, ros_domain, procs
):
    """The collector stopped for 3 s: the plant holds its state once it is 500 steps ahead
    (collector_window_steps) instead of running on past the data topics' 1000-sample history,
    and the run ends bit-identical to the in-process engine. (Without the window the collector
    lost a step's messages and the run failed: the next test.)"""
    from dualarm_engine.timeseries import read_csv

    res = _paused_collector_run(tmp_path, ros_domain, None)
    ref = read_csv(_inprocess_csv_path(tmp_path, "pd", repr(PAUSED_RUN_T_END)))
    assert all(np.array_equal(res.series[c], ref[c], equal_nan=True) for c in ref)
    assert res.info["ros"]["lockstep_held_for_collector"] >= 1, res.info["ros"]


@pytest.mark.ros
def test_without_the_window_a_collector_that_falls_behind_loses_messages_and_says_so(
    tmp_path, ros_env, ros_domain, procs
):
    """Without the window the run fails: mostly naming the row and the messages it lost (what the
    soak saw); once in the suite the resumed collector got nothing more and the run ended on the
    stall timeout (shortened here) instead."""
    from dualarm_bringup.orchestrator import GraphError

    with pytest.raises(GraphError, match="never completed: missing|no progress for"):
        _paused_collector_run(tmp_path, ros_domain, 0, stall_timeout_s=8.0)


def _probes_on(domain: int) -> list[int]:
    """Live domain-probe processes of ``domain``."""
    from conftest import pid_alive

    out = []
    for e in os.listdir("/proc"):
        try:
            cmd = Path(f"/proc/{e}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"dualarm_bringup.domain_probe" in cmd and str(domain).encode() in cmd:
            if pid_alive(int(e)):
                out.append(int(e))
    return out


@pytest.mark.ros
def test_the_probe_listens_while_the_files_are_checked_and_their_errors_come_first(
    tmp_path, ros_env, ros_domain, procs
):
    """dualarm-run starts the domain's probe before it reads its files: a bad file is still
    reported first (exit 2, before the domain's own error), and its probe is stopped."""
    from dualarm_bringup.preflight import PendingClaim

    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  ros__parameters:\n    substepz: 4\n")
    run = Run(procs, ros_env, *cli(ros_domain, tmp_path / "run", "--params", str(bad)))
    code, err = run.wait(60)
    assert code == 2 and "plant.substepz = 4" in err and "domain" not in err, err
    assert not (tmp_path / "run").exists()
    assert _probes_on(ros_domain) == []
    # the domain held by another run (this test's claim): the file's error still comes first,
    # and with a good file the domain's
    claim = PendingClaim(ros_domain, lambda d: ros_env, wait_s=0.1).finish()
    try:
        assert claim.domain == ros_domain
        code, err = Run(
            procs, ros_env, *cli(ros_domain, tmp_path / "a", "--params", str(bad))
        ).wait(60)
        assert code == 2 and "plant.substepz = 4" in err and "in use by another" not in err, err
        code, err = Run(procs, ros_env, *cli(ros_domain, tmp_path / "b")).wait(60)
        assert code == 2 and f"--domain-id {ros_domain}: in use by another dualarm-run" in err, err
    finally:
        claim.release()
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.ros
def test_a_second_run_on_a_busy_domain_is_refused_and_the_first_stays_bit_identical(
    tmp_path, ros_env, ros_domain, procs
):
    a = Run(
        procs,
        ros_env,
        *cli(ros_domain, tmp_path / "a", "--controller", "pi_pd", "--t-end", "1.0", "--no-record"),
    )
    assert a.progressed.wait(patient(60.0)), "".join(a.err)[-2000:]
    b = Run(
        procs,
        ros_env,
        *cli(ros_domain, tmp_path / "b", "--controller", "pd", "--t-end", "1.0", "--no-record"),
    )
    code_b, err_b = b.wait(60)
    assert code_b == 2, err_b
    assert f"--domain-id {ros_domain}: in use by another dualarm-run" in err_b
    assert not (tmp_path / "b").exists()
    code_a, err_a = a.wait(120)
    assert code_a == 0, err_a[-2000:]
    ref = _inprocess_csv(tmp_path, "pi_pd", "1.0")
    assert (tmp_path / "a" / "timeseries_pi_pd.csv").read_bytes() == ref


@pytest.mark.ros
def test_a_domain_with_another_participant_is_refused(tmp_path, ros_env, ros_domain, procs):
    other = subprocess.Popen(
        [sys.executable, str(INTRUDER), "cmd_now", "--count", "0", "--timeout-s", "30"],
        env=ros_env,
        stdout=subprocess.PIPE,
        text=True,
    )
    procs.append(other)
    # its participant must exist before the run probes the domain (a fixed sleep raced on a
    # loaded machine: the probe found the domain empty and the run started)
    ready, _, _ = select.select([other.stdout], [], [], 30.0)
    assert ready and other.stdout.readline().strip() == "ready", (
        "the other participant never came up"
    )
    # The run's probe returns at the first node it sees: a long wait costs nothing here and
    # keeps a loaded machine's slow discovery (two xdist workers' graphs) from missing the node.
    env = dict(ros_env, DUALARM_DOMAIN_PROBE_WAIT_S="10")
    run = Run(procs, env, *cli(ros_domain, tmp_path / "run", "--controller", "pd"))
    code, err = run.wait(60)
    other.kill()
    other.wait(5)
    assert code == 2, err
    assert f"--domain-id {ros_domain}: not free" in err and "/intruder" in err, err
    assert not (tmp_path / "run").exists()


def _foreign_trajectory(procs, env) -> subprocess.Popen:
    """A second graph's first node: the graph's own trajectory node, same name, same params, on
    the same domain -- what two independent tools on one domain would start. It stays up (it only
    answers states) until the test stops it, so the meeting is certain, not a race."""
    from dualarm_msgs_util.param_files import default_param_files

    cmd = [str(BIN / "trajectory_node"), "--ros-args"]
    for f in default_param_files("paper"):
        cmd += ["--params-file", str(f)]
    p = subprocess.Popen(
        cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    procs.append(p)
    return p


@pytest.mark.ros
def test_a_running_graph_that_meets_another_graphs_node_fails_naming_it(
    tmp_path, ros_env, ros_domain, procs
):
    """No lock, no probe can stop a second tool that starts nodes on a running graph's domain:
    the guards do. A node of a second graph (named like the run's own: the guards tell publishers
    apart by GID, not by name) joins while the run steps, and the run fails, naming it."""
    a = Run(
        procs,
        ros_env,
        # 8 s of sim time (about 12 s of wall time): certainly still stepping when the foreign node
        # is up (1-3 s); the guards end the run at once, so the horizon costs nothing
        *cli(ros_domain, tmp_path / "a", "--controller", "pd", "--t-end", "8.0", "--no-record"),
    )
    assert a.progressed.wait(patient(60.0)), "".join(a.err)[-2000:]
    other = _foreign_trajectory(procs, ros_env)
    code, err = a.wait(120)
    stop_process(other)
    assert code == 1, err[-2000:]
    assert "foreign publisher node '/trajectory'" in err, err[-2000:]
    assert not (tmp_path / "a" / "metrics.json").exists()


@pytest.mark.ros
def test_a_graph_started_beside_another_graphs_node_fails_naming_it(
    tmp_path, ros_env, ros_domain, procs
):
    """run_ros_graph directly (no lock, no probe, as an independent tool would): a graph whose
    domain already holds another graph's node fails before a result is written, naming it."""
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_engine.inprocess import node_overrides
    from dualarm_bringup.orchestrator import GraphError, run_ros_graph

    other = _foreign_trajectory(procs, ros_env)
    assert "/trajectory" in probe_domain(ros_domain, ros_env, wait_s=30.0)  # returns at a node
    try:
        with pytest.raises(GraphError, match="foreign publisher node '/trajectory'"):
            run_ros_graph(
                default_param_files("paper"),
                "paper",
                "pd",
                tmp_path / "b",
                overrides=node_overrides("paper", "pd", 1.0),
                domain_id=ros_domain,
                record=False,
                progress=False,
            )
    finally:
        stop_process(other)
    assert not (tmp_path / "b" / "metrics.json").exists()


# ---- foreign publishers ---------------------------------------------------------------------

# One command and one state mode in `make test`, the rest in `make soak`. (state_future was out
# for a while: a "hang" in a loaded suite that was the intruder, not the run -- see _garbage.)
FAST_GARBAGE = ("cmd_now", "state_future")
ALL_GARBAGE = ("cmd_now", "cmd_future", "cmd_past", "state_future", "state_far")


def _garbage(tmp_path, ros_env, ros_domain, procs, mode: str, composed: bool = False):
    # 8 s of sim time (about 12 s of wall time): the run certainly still steps when the intruder
    # is up and publishing (1-3 s after it starts), so it must fail; the guards end it at once, so
    # the horizon costs nothing.
    extra = ["--controller", "pd", "--t-end", "8.0", "--no-record"]
    if composed:
        extra.append("--composed")
    run = Run(procs, ros_env, *cli(ros_domain, tmp_path / "run", *extra))
    assert run.progressed.wait(patient(60.0)), "".join(run.err)[-2000:]
    bad = subprocess.Popen(
        [sys.executable, str(INTRUDER), mode, "--t-end", "8.0", "--count", "200"],
        env=ros_env,
        stdout=subprocess.PIPE,
        text=True,
    )
    procs.append(bad)
    code, err = run.wait(120)
    # The run is over: the intruder has nothing left to do, so stop it rather than wait for it.
    # It may still be waiting for its first state -- the guards fail the run as soon as discovery
    # shows its publisher, often before any state reached it -- and would wait its --timeout-s
    # (120 s) for a graph that is gone.
    bad.kill()
    bad.wait(5)
    topic = "/joint_states" if mode.startswith("state") else "/fuzzy/arm1_joint1/command"
    assert code == 1, err[-2000:]
    assert "foreign publisher node '/intruder'" in err and f"on topic {topic}" in err, err[-2000:]
    assert not (tmp_path / "run" / "metrics.json").exists()


@pytest.mark.ros
@pytest.mark.parametrize("mode", FAST_GARBAGE)
def test_a_foreign_publisher_fails_the_run_naming_it(tmp_path, ros_env, ros_domain, procs, mode):
    _garbage(tmp_path, ros_env, ros_domain, procs, mode)


@pytest.mark.ros
@pytest.mark.soak
@pytest.mark.parametrize("composed", (False, True), ids=("separate", "composed"))
@pytest.mark.parametrize("mode", ALL_GARBAGE)
def test_every_garbage_mode_fails_the_run_naming_it(
    tmp_path, ros_env, ros_domain, procs, mode, composed
):
    _garbage(tmp_path, ros_env, ros_domain, procs, mode, composed)
