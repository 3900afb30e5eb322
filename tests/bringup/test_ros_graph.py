"""The whole ROS graph (``run_ros_graph`` and ``dualarm-run --engine ros``) over real DDS.

* lockstep ROS run == in-process engine, to the last bit: metrics, events and the full time series,
  for both plant models and both controllers;
* a node that dies mid-run is named (GraphError.node) and every child is stopped and reaped, as
after
  a normal run;
* the CLI writes its run directory, refuses a bad params file before anything starts (exit 2), and
  stops the whole graph on SIGINT / SIGTERM.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.param_files import default_param_files
from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.metrics import build_metrics, compare_metrics, run_metrics
from dualarm_bringup import supervisor
from dualarm_engine.timeseries import COLUMNS, read_csv
from patience import patient

BIN = Path(sys.executable).parent
# The 1 kHz scenario: the same step count as before the default went to 0.5 ms (issue 9), so the
# graph tests keep their length; the default scenario goes through the graph in the --t-end tests.
FILES = default_param_files("paper_1khz")


def metrics_doc(res, comp, plant, controller, engine):
    runs = {controller: run_metrics(res.series, res.events, comp.task)}
    return build_metrics(
        runs, scenario="paper", plant_model=plant, engine=engine, robot=comp.robot, task=comp.task
    )


def assert_series_equal(a: dict, b: dict, tol: float = 1e-12) -> None:
    assert list(a) == list(b) == list(COLUMNS)
    for c in COLUMNS:
        x, y = np.asarray(a[c]), np.asarray(b[c])
        assert x.shape == y.shape, (c, x.shape, y.shape)
        nx, ny = np.isnan(x), np.isnan(y)
        assert np.array_equal(nx, ny), f"{c}: NaN at different rows"
        fx, fy = x[~nx], y[~ny]
        inf = np.isinf(fx) | np.isinf(fy)
        assert np.array_equal(fx[inf], fy[inf]), f"{c}: infinities differ"
        diff = np.abs(fx[~inf] - fy[~inf])
        assert diff.size == 0 or diff.max() <= tol, (
            f"{c}: max abs diff {diff.max():.3g} at row {int(diff.argmax())}"
        )


def assert_reaped(pids: dict[str, int]) -> None:
    """Every child process (and its process group) is gone: no live process, no zombie."""
    for name, pid in pids.items():
        assert not Path(f"/proc/{pid}").exists(), (
            f"{name} (pid {pid}) still exists: state {_state(pid)}"
        )
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            pass
        else:
            raise AssertionError(f"process group of {name} (pgid {pid}) still has members")


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"


def graph_processes(domain: int) -> dict[int, str]:
    from conftest import graph_processes as live

    return live(domain)


# ---- lockstep ROS == in-process
# ----------------------------------------------------------------------


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(
    "plant,controller",
    [
        ("paper", "pi_pd"),
        ("paper", "pd"),
        ("closed_chain", "pi_pd"),
        ("closed_chain", "pd"),
        ("mujoco", "pi_pd"),
    ],
)
def test_lockstep_ros_run_equals_the_inprocess_engine(tmp_path, ros_domain, plant, controller):
    """The full 4 s scenario through seven node processes gives the in-process engine's metrics (to
    1e-12), its events and its time series (max abs diff <= 1e-12, NaN in the same places); every
    child ends by itself on the stop request, leaves its log and is reaped afterwards."""
    from dualarm_bringup.orchestrator import run_ros_graph

    ov = node_overrides(plant, controller, None)
    comp = Components.from_files(FILES, ov)
    ref = run_inprocess(comp)
    pids: dict[str, int] = {}
    res = run_ros_graph(
        FILES,
        plant,
        controller,
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        record=False,
        progress=False,
        on_started=lambda ch: pids.update({n: c.pid for n, c in ch.items()}),
        # ending by itself is the property, not how fast: at nice 19 a node's clean-up waits for
        # the CPU the wall-clock stream leaves
        stop_timeout_s=patient(supervisor.INT_TIMEOUT_S),
    )
    assert set(pids) == {
        "collector",
        "plant",
        "trajectory",
        "disturbance",
        "arm1_joint1_controller",
        "arm1_joint2_controller",
        "arm2_joint1_controller",
        "arm2_joint2_controller",
    }
    assert_reaped(pids)
    assert graph_processes(ros_domain) == {}
    # every node ended by itself on the stop request (no SIGKILL needed), and each wrote its log
    assert all(how in ("SIGINT", "exited 0") for how in res.info["ros"]["stopped"].values()), (
        res.info["ros"]["stopped"]
    )
    logs = {p.stem for p in (tmp_path / "logs" / controller).glob("*.log")}
    assert logs >= set(pids) | {"forkserver"}  # the nodes were forked (forkserver.py)
    assert (
        res.info["ros"]["domain_id"] == ros_domain and res.info["ros"]["timing_mode"] == "lockstep"
    )

    assert len(res.series["t_s"]) == comp.task.n_steps + 1 == 4001
    assert_series_equal(res.series, ref.series)
    a = metrics_doc(res, comp, plant, controller, "ros")
    b = metrics_doc(ref, comp, plant, controller, "inprocess")
    assert compare_metrics(a, b, tol=1e-12) == []
    plain = lambda evs: json.loads(json.dumps(evs, default=lambda o: o.tolist()))  # noqa: E731
    assert plain(res.events) == plain(ref.events)
    assert res.info["ros"]["rejected_messages"] == {}
    # the comparison is not vacuous: the run moved, and the two controllers differ
    assert a["runs"][controller]["max_abs_torque_Nm"][0] > 1.0


@pytest.mark.ros
def test_saturated_commands_are_bit_identical_and_counted_alike_in_both_engines(
    tmp_path, ros_domain
):
    """An effort limit low enough to bind (anti-windup active): the lockstep graph still equals
    the in-process engine, and both report the same saturation counters."""
    from dualarm_bringup.orchestrator import run_ros_graph

    ov = node_overrides("paper", "pi_pd", 0.4)
    for n in ("arm1_joint2_controller", "arm2_joint2_controller"):
        ov[n] = {**ov.get(n, {}), "effort_limit_N_m": 15.0}  # binds: paper_1khz peaks at 25 N m
    ref = run_inprocess(Components.from_files(FILES, ov))
    res = run_ros_graph(
        FILES,
        "paper",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=True,
        record=False,
        progress=False,
    )
    assert_series_equal(res.series, ref.series)
    sat = ref.info["saturation"]
    assert res.info["saturation"] == sat
    assert sat["effort_limit_N_m"] == [2000.0, 15.0, 2000.0, 15.0]
    assert sat["saturated_samples"][1] > 0 and sat["windup_held_samples"][1] > 0
    assert np.abs(ref.series["u_arm1_joint2"]).max() == 15.0


@pytest.mark.ros
def test_composed_run_equals_the_inprocess_engine(tmp_path, ros_domain):
    """--composed: every node and the collector in one process on one executor, the same rows;
    recorded, with the markers of every friction state the run goes through."""
    from dualarm_bringup.orchestrator import run_ros_graph

    ov = node_overrides("closed_chain", "pi_pd", 2.3)  # through the grasp and the slip
    ref = run_inprocess(Components.from_files(FILES, ov))
    pids: dict[str, int] = {}
    res = run_ros_graph(
        FILES,
        "closed_chain",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=True,
        record=True,
        progress=False,
        on_started=lambda ch: pids.update({n: c.pid for n, c in ch.items()}),
    )
    assert set(pids) == {"composed", "recorder"} and res.info["ros"]["composed"] is True
    assert_reaped(pids)
    assert len(res.series["t_s"]) == 2301
    assert_series_equal(res.series, ref.series)
    plain = lambda evs: json.loads(json.dumps(evs, default=lambda o: o.tolist()))  # noqa: E731
    assert plain(res.events) == plain(ref.events) and any(e["kind"] == "slip" for e in ref.events)
    # the markers through the grasp and the slip (recorded; the bag is complete)
    assert res.info["ros"]["bag_lost_messages"] == {}
    (mcap_file,) = (tmp_path / "bag" / "pi_pd").glob("*.mcap")
    check_markers(mcap_file, res.series, {"free", "slipping"})


# ---- failures and reaping
# ---------------------------------------------------------------------------------


@pytest.mark.ros
def test_a_controller_killed_mid_run_is_named_and_every_child_is_reaped(tmp_path, ros_domain):
    """Recording on: the bag of the failed run still opens (independent reader) with what came
    in."""
    from dualarm_bringup.orchestrator import GraphError, run_ros_graph

    victim = "arm1_joint2_controller"
    pids: dict[str, int] = {}
    killed = threading.Event()

    def on_started(children):
        pids.update({n: c.pid for n, c in children.items()})

        def kill():
            # Mid-run: once the collector has streamed 300 rows of the 4,001 to its .part file (1 s
            # after the start once left only 61 states in the bag, where the test wants over 100).
            csv, deadline = tmp_path / "timeseries_pi_pd.csv.part", time.monotonic() + 60.0
            while time.monotonic() < deadline:
                if csv.exists() and csv.read_bytes().count(b"\n") > 300:
                    break
                time.sleep(0.02)
            os.killpg(children[victim].pid, signal.SIGKILL)
            killed.set()

        threading.Thread(target=kill, daemon=True).start()

    t0 = time.monotonic()
    with pytest.raises(GraphError) as err:
        run_ros_graph(
            FILES,
            "paper",
            "pi_pd",
            tmp_path,
            overrides=node_overrides("paper", "pi_pd", None),
            domain_id=ros_domain,
            record=True,
            progress=False,
            on_started=on_started,
        )
    assert killed.is_set()
    assert err.value.node == victim, str(err.value)
    assert "-9" in str(err.value) or "SIGKILL" in str(err.value), str(err.value)
    assert_reaped(pids)
    assert graph_processes(ros_domain) == {}
    # it ended on the death, not on the plant's lockstep timeout (10 s) or the end of the run
    assert time.monotonic() - t0 < 60.0
    # the bag: closed by the orchestrator's stop, readable by the mcap package, a run cut short
    from mcap.reader import make_reader
    import yaml

    bag = tmp_path / "bag" / "pi_pd"
    (mcap_file,) = bag.glob("*.mcap")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    steps: dict[str, list[int]] = {}
    with mcap_file.open("rb") as fh:
        counts: dict[str, int] = {}
        for schema, channel, msg in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema.name == "sensor_msgs/msg/JointState":
                m = ts.deserialize_cdr(msg.data, schema.name)
                steps.setdefault(channel.topic, []).append(
                    round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6)
                )
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == sum(counts.values())
    n_states = counts.get("/joint_states", 0)
    assert 100 < n_states < 4001, counts  # sim time ran, and the run did not finish
    # what it holds is what the recorder got: no sequence gap on any topic. (Counts across topics
    # are not compared: the graph is stopped at once after a failure, and the tail a lagging
    # recorder had not received yet goes with the publishers.)
    from dualarm_recording.bag import bag_lost

    assert bag_lost(bag) == {}
    # every stamped topic from step 0 on, without a hole (a state may come twice: a resend)
    for topic, ks in steps.items():
        assert sorted(set(ks)) == list(range(len(set(ks)))), (topic, ks[:5])


@pytest.mark.ros
def test_a_hung_plant_ends_the_run_on_the_stall_timeout_with_every_stack_in_the_logs(
    tmp_path, ros_domain
):
    """A process that hangs outright (SIGSTOP: not even its own lockstep timeout can fire) must not
    hang the orchestrator: no progress for stall_timeout_s -> GraphError('orchestrator'), the other
    processes write their stacks to their logs, every child (the stopped one too) is reaped."""
    from dualarm_bringup.orchestrator import GraphError, run_ros_graph

    pids: dict[str, int] = {}

    def on_started(children):
        pids.update({n: c.pid for n, c in children.items()})
        threading.Timer(0.5, lambda: os.kill(children["plant"].pid, signal.SIGSTOP)).start()

    t0 = time.monotonic()
    with pytest.raises(GraphError) as err:
        run_ros_graph(
            FILES,
            "paper",
            "pd",
            tmp_path,
            overrides=node_overrides("paper", "pd", None),
            domain_id=ros_domain,
            record=False,
            progress=False,
            stall_timeout_s=4.0,
            # the stopped plant cannot take SIGINT: SIGTERM, then SIGKILL, is the path tested
            stop_timeout_s=1.0,
            on_started=on_started,
        )
    took = time.monotonic() - t0
    assert err.value.node == "orchestrator", str(err.value)
    assert "no progress for 4 s" in str(err.value), str(err.value)
    assert took < 60.0, took  # start-up + 0.5 s + 4 s stall + the bounded stop
    assert_reaped(pids)
    assert graph_processes(ros_domain) == {}
    logs = tmp_path / "logs" / "pd"
    for name in ("arm1_joint1_controller", "trajectory", "collector"):
        text = (logs / f"{name}.log").read_text(errors="replace")
        assert "most recent call first" in text, (
            f"{name}: no stack dump in its log:\n{text[-2000:]}"
        )


def check_markers(mcap_file: Path, series, states: set[str]) -> None:
    """visualization/markers of a recorded run, decoded by ``mcap_ros2`` from the ros2msg schemas
    the bag holds: one MarkerArray every 20 steps and at step N, each with the namespaces and ids
    of ``dualarm_model.scene.NAMESPACES`` in frame ``world`` stamped t_k; the fingertips are the
    series' tips, the load is at the series' load centre in the colour of its friction state
    (``states`` are those the run must show), the force arrows appear with the grasp, the path
    so far grows by one point per frame."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from dualarm_model.scene import NAMESPACES, STATE_COLOR, friction_state, marker_steps

    n = len(series["t_s"]) - 1
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        arrays = [
            (schema.name, msg)
            for schema, _c, _m, msg in reader.iter_decoded_messages(
                topics=["/visualization/markers"]
            )
        ]
    ks = marker_steps(n, 20)
    assert len(arrays) == len(ks) > 10
    seen = set()
    for i, ((schema, arr), k) in enumerate(zip(arrays, ks)):
        assert schema == "visualization_msgs/msg/MarkerArray"
        assert [(m.ns, m.id) for m in arr.markers] == [
            (ns, j) for ns, c in NAMESPACES.items() for j in range(c)
        ]
        for m in arr.markers:
            assert m.header.frame_id == "world"
            assert (m.header.stamp.sec, m.header.stamp.nanosec) == divmod(k * 1_000_000, 10**9)
        mk = {(m.ns, m.id): m for m in arr.markers}
        tips = [(p.x, p.y) for p in mk["fingertips", 0].points]
        assert tips == [
            (series["tip1_x_m"][k], series["tip1_y_m"][k]),
            (series["tip2_x_m"][k], series["tip2_y_m"][k]),
        ], k
        load = mk["load", 0]
        assert (load.pose.position.x, load.pose.position.y) == (
            series["load_x_m"][k],
            series["load_y_m"][k],
        )
        band = 0.1 * 1.5 * 9.81 / 2.0
        state = friction_state(
            series["friction_margin_N"][k], bool(series["grasped"][k]), False, band
        )
        seen.add(state)
        c = load.color
        assert (c.r, c.g, c.b, c.a) == pytest.approx(STATE_COLOR[state], abs=1e-7), (k, state)
        grasped = bool(series["grasped"][k])
        assert [mk["contact_forces", j].action for j in (0, 1)] == [0 if grasped else 2] * 2, k
        assert len(mk["load_path", 0].points) == max(2, i + 1)
        assert len(mk["load_reference", 0].points) == 101
    assert states <= seen, seen  # the run went through these (more are fine: e.g. held)


@pytest.mark.ros
def test_a_recorded_run_bag_holds_every_step_with_the_time_series_values(tmp_path, ros_domain):
    """Read back with the ``mcap`` package (decoded with the rosbags type store, not our code):
    every data topic holds steps 0..N, the values equal the time series, and the run reports the
    bag complete (the orchestrator lets the recorder take the tail before stopping the
    publishers); the markers too (decoded a second way: ``check_markers``)."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    from dualarm_msgs_util.names import JOINT_NAMES
    from dualarm_bringup.orchestrator import recorded_counts, run_ros_graph
    from dualarm_recording.bag import bag_lost

    res = run_ros_graph(
        FILES,
        "paper",
        "pi_pd",
        tmp_path,
        overrides=node_overrides("paper", "pi_pd", 0.3),
        domain_id=ros_domain,
        record=True,
        progress=False,
    )
    n = len(res.series["t_s"]) - 1
    assert n == 300
    assert (
        res.info["ros"]["bag_lost_messages"] == {} and bag_lost(tmp_path / "bag" / "pi_pd") == {}
    )
    ts = get_typestore(Stores.ROS2_JAZZY)
    by_topic: dict[str, list] = {}
    (mcap_file,) = (tmp_path / "bag" / "pi_pd").glob("*.mcap")
    with mcap_file.open("rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages():
            by_topic.setdefault(channel.topic, []).append(
                ts.deserialize_cdr(msg.data, schema.name)
            )
    for topic, want in recorded_counts("lockstep", n).items():
        assert len(by_topic.get(topic, [])) >= want == n + 1, topic
    check_markers(mcap_file, res.series, {"free"})

    def step(m):
        return round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6)

    states = {step(m): m for m in by_topic["/joint_states"]}
    assert sorted(states) == list(range(n + 1))
    for k in (0, 1, 150, n):
        for i, j in enumerate(JOINT_NAMES):
            assert states[k].position[i] == res.series[f"q_{j}"][k], (k, j)
            assert states[k].velocity[i] == res.series[f"dq_{j}"][k], (k, j)
    cmds = {step(m): m.effort[0] for m in by_topic["/fuzzy/arm2_joint1/command"]}
    assert [cmds[k] for k in range(n + 1)] == list(res.series["u_arm2_joint1"])
    assert any(c != 0.0 for c in cmds.values())


@pytest.mark.ros
def test_a_namespaced_run_equals_the_inprocess_engine_and_its_bag_holds_namespaced_topics(
    tmp_path, ros_domain
):
    """``namespace="/cell1"`` (``dualarm-run --namespace``) moves every node: the lockstep run
    still
    equals the in-process engine, and the bag names every graph topic under /cell1 (but /clock and
    /diagnostics, global by ROS convention); the report reads it back."""
    from mcap.reader import make_reader

    from dualarm_recording.bag import graph_topics
    from dualarm_bringup.orchestrator import run_ros_graph
    from dualarm_recording.reader import series_from_bag

    ov = node_overrides("closed_chain", "pi_pd", 0.25)
    comp = Components.from_files(FILES, ov)
    ref = run_inprocess(comp)
    res = run_ros_graph(
        FILES,
        "closed_chain",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        record=True,
        progress=False,
        namespace="/cell1",
    )
    assert_series_equal(res.series, ref.series, tol=0.0)
    (mcap_file,) = (tmp_path / "bag" / "pi_pd").glob("*.mcap")
    with mcap_file.open("rb") as fh:
        topics = {ch.topic for ch in make_reader(fh).get_summary().channels.values()}
    assert "/cell1/joint_states" in topics and "/cell1/fuzzy/arm1_joint1/command" in topics
    assert "/joint_states" not in topics
    assert {t for t in topics if not t.startswith("/cell1/")} <= {"/clock", "/diagnostics"}
    assert topics <= {t.name for t in graph_topics("/cell1")}
    series, _events = series_from_bag(tmp_path / "bag" / "pi_pd", comp.robot, comp.task)
    assert np.array_equal(series["q_arm1_joint1"], ref.series["q_arm1_joint1"])


# ---- the CLI
# --------------------------------------------------------------------------------------------


def dualarm_run(procs, env, *args, **kw) -> subprocess.Popen:
    p = subprocess.Popen(
        [str(BIN / "dualarm-run"), *args],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )
    procs.append(p)
    return p


@pytest.mark.ros
def test_cli_ros_run_writes_the_run_directory(tmp_path, ros_env, ros_domain, procs):
    out = tmp_path / "run"
    p = dualarm_run(
        procs,
        {**ros_env, "DUALARM_FORK_SERVER": "0"},  # every node its own interpreter, as by hand
        "--engine",
        "ros",
        "--plant",
        "paper",
        "--controller",
        "pd",
        "--t-end",
        "0.3",
        "--out",
        str(out),
        "--no-record",
        "--no-report",
        "--no-progress",
        "--domain-id",
        str(ros_domain),
    )
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    for f in ("metrics.json", "timeseries_pd.csv", "events_pd.json"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["engine"] == "ros" and doc["plant_model"] == "paper" and doc["t_end"] == 0.3
    assert doc["dt"] == 0.0005  # the default scenario (issue 9: 2 kHz)
    assert doc["runs"]["pd"]["n_rows"] == 601
    assert doc["runs"]["pd"]["ros"]["domain_id"] == ros_domain
    assert json.loads((out / "events_pd.json").read_text()) == []  # no grasp before 2 s
    # the same rows as the in-process engine
    default = default_param_files("paper")
    ref = run_inprocess(Components.from_files(default, node_overrides("paper", "pd", 0.3)))
    assert_series_equal(read_csv(out / "timeseries_pd.csv"), ref.series)
    assert "results:" in stdout
    assert not (out / "logs" / "pd" / "forkserver.log").exists()


@pytest.mark.ros
@pytest.mark.parametrize(
    "text,needles",
    [
        (
            "arm1_joint1_controller:\n  ros__parameters:\n    pd_sf_u_N_m: -3.0\n",
            ["arm1_joint1_controller.pd_sf_u_N_m = -3.0", "must be >= 0"],
        ),
        (
            "plant:\n  ros__parameters:\n    substepz: 4\n",
            ["plant.substepz = 4", "unknown parameter"],
        ),
        ("/**:\n  ros__parameters:\n    dt_s: 0.5\n", ["/**.dt_s = 0.5", "<= 0.1"]),
    ],
    ids=["out-of-range", "unknown-key", "wildcard-out-of-range"],
)
def test_cli_refuses_a_bad_params_file_before_starting_anything(
    tmp_path, ros_env, ros_domain, procs, text, needles
):
    bad = tmp_path / "BAD.yaml"
    bad.write_text(text)
    out = tmp_path / "run"
    p = dualarm_run(
        procs,
        {**ros_env, "DUALARM_FORK_SERVER": "0"},  # every node its own interpreter, as by hand
        "--engine",
        "ros",
        "--plant",
        "paper",
        "--controller",
        "pd",
        "--params",
        str(bad),
        "--out",
        str(out),
        "--no-record",
        "--no-report",
        "--no-progress",
        "--domain-id",
        str(ros_domain),
    )
    _stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 2, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("dualarm-run: error: "), stderr
    assert str(bad) in lines[0], lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()  # no run directory, so no logs: nothing was started
    assert graph_processes(ros_domain) == {}


_PROGRESS = re.compile(r"(\d+\.\d\d)/\d+\.\d\d s sim")


def _interrupt_mid_run(
    tmp_path, ros_env, ros_domain, procs, sig, forked: bool
) -> tuple[int, str, dict]:
    """Start a full ROS run, wait until sim time advances (progress bar), send ``sig``; returns the
    exit code, stderr, and the graph's processes seen before the signal. forked: the nodes forked
    from the launch's fork server (the default), else every node its own interpreter, as by
    hand."""
    out = tmp_path / "run"
    p = dualarm_run(
        procs,
        {**ros_env, "DUALARM_FORK_SERVER": "1" if forked else "0"},
        "--engine",
        "ros",
        "--plant",
        "paper",
        "--controller",
        "pd",
        "--out",
        str(out),
        "--no-record",
        "--no-report",
        "--domain-id",
        str(ros_domain),
        start_new_session=True,
    )
    err_text: list[str] = []
    progressed = threading.Event()

    def read_err():  # tqdm redraws with \r: read characters, not lines
        buf = ""
        while True:
            ch = p.stderr.read(1)
            if not ch:
                break
            buf += ch
            err_text.append(ch)
            m = _PROGRESS.findall(buf[-200:])
            if m and float(m[-1]) > 0.0:
                progressed.set()

    t = threading.Thread(target=read_err, daemon=True)
    t.start()
    progressed.wait(30.0)
    assert p.poll() is None, "".join(err_text)
    seen = graph_processes(ros_domain)
    assert len(seen) >= 9, seen  # dualarm-run, the collector and the seven nodes (and the server)
    assert any("dualarm_bringup.forkserver" in cmd for cmd in seen.values()) == forked, seen
    os.kill(p.pid, sig)
    t_sig = time.monotonic()
    try:
        code = p.wait(15.0)
    except subprocess.TimeoutExpired:
        code = None
    waited = time.monotonic() - t_sig
    t.join(5.0)
    left = graph_processes(ros_domain)
    for pid in left:  # do not let a failure here leak processes into other tests
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    if code is None:
        p.kill()
        p.wait(5)
    assert code is not None, f"dualarm-run still running {waited:.1f} s after the signal"
    assert left == {}, f"processes of the graph alive after dualarm-run exited: {left}"
    assert progressed.is_set(), "".join(err_text)[-2000:]
    assert not (out / "metrics.json").exists()  # interrupted: no results pretending to be complete
    return code, "".join(err_text), seen


@pytest.mark.ros
def test_cli_sigint_mid_run_stops_the_whole_graph(tmp_path, ros_env, ros_domain, procs):
    """Ctrl-C of a run whose nodes are forked (what ``make run`` does); SIGTERM below stops one
    whose nodes are interpreters of their own."""
    code, err, _seen = _interrupt_mid_run(
        tmp_path, ros_env, ros_domain, procs, signal.SIGINT, forked=True
    )
    assert code == 130, err[-2000:]
    assert "interrupted" in err


@pytest.mark.ros
def test_cli_sigterm_mid_run_stops_the_whole_graph(tmp_path, ros_env, ros_domain, procs):
    code, err, _seen = _interrupt_mid_run(
        tmp_path, ros_env, ros_domain, procs, signal.SIGTERM, forked=False
    )
    assert code != 0, err[-2000:]
