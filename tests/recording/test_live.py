"""The live view (``dualarm-live``, ``dualarm-run --live``): its core without ROS, then real graphs
watched by real Foxglove-protocol clients (:mod:`tools.foxglove_client`) whose messages are
decoded from the advertised ``ros2msg`` schemas by an independent CDR decoder (mcap_ros2).

* the address, the rate and the schemas (every graph type's schema decodes a message rosbags
  serialized);
* the throttle hands out each topic's newest message once per period, every event, no bursts;
* a lockstep run watched from the start, joined in the middle and stalled by a client that never
  reads equals the in-process engine to the last bit; what the clients got is the run's own data
  (joint positions equal the time series at their stamps), in sim time, throttled;
* every topic of the Foxglove layout is served, with the fields its panels read;
* the CLI refuses a bad or busy address before anything starts.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util import names
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.conversions import ns_of
from dualarm_recording.bag import graph_topics
from dualarm_recording.live import (
    DISPLAY_RATE_HZ,
    LiveAddress,
    Sampler,
    parse_address,
    schema_text,
)

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from tools.foxglove_client import FoxgloveClient, wait_for_url  # noqa: E402

BIN = Path(sys.executable).parent


# ---- the core ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, host, port",
    [
        ("8765", "127.0.0.1", 8765),
        ("0.0.0.0:9000", "0.0.0.0", 9000),
        ("localhost:0", "localhost", 0),
        ("[::1]:8765", "::1", 8765),
    ],
)
def test_an_address_is_host_and_port_with_loopback_by_default(text, host, port):
    a = parse_address(text)
    assert (a.host, a.port) == (host, port)
    assert a.loopback == (host != "0.0.0.0")
    assert parse_address(str(a)) == a


@pytest.mark.parametrize(
    "text, says",
    [("http", "not a number"), ("70000", "0..65535"), ("::1:80", "brackets"), (":80", "empty")],
)
def test_a_bad_address_is_refused_naming_it(text, says):
    with pytest.raises(ValueError, match=says) as e:
        parse_address(text)
    assert repr(text) in str(e.value)


def test_the_throttle_hands_out_the_newest_message_once_per_period_and_every_event():
    s = Sampler(rate_hz=10.0)  # 0.1 s period
    EV = "/" + names.EVENTS_TOPIC
    for k in range(5):
        s.offer("joint_states", b"q%d" % k, k)
    s.offer(EV, b"grasp", 3)
    s.offer(EV, b"slip", 4)
    assert s.due(0.0) == [
        (EV, b"grasp", 3),
        (EV, b"slip", 4),
        ("joint_states", b"q4", 4),
    ]
    s.offer("joint_states", b"q5", 5)
    s.offer(EV, b"drop", 5)
    assert s.due(0.05) == [(EV, b"drop", 5)]  # events do not wait
    assert s.due(0.1) == [("joint_states", b"q5", 5)]
    s.offer("joint_states", b"q6", 6)
    assert s.due(5.0) == [("joint_states", b"q6", 6)]  # a late loop does not burst
    s.offer("joint_states", b"q7", 7)
    assert s.due(5.05) == [] and s.due(5.1) == [("joint_states", b"q7", 7)]
    assert (s.offered, s.forwarded) == (11, 7)
    with pytest.raises(ValueError, match="rate"):
        Sampler(rate_hz=0.0)


def test_every_graph_type_has_a_schema_an_independent_decoder_reads():
    """The advertised text decodes (mcap_ros2) what rosbags serializes, field for field."""
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    js_type = "sensor_msgs/msg/JointState"
    msg = ts.types[js_type](
        header=ts.types["std_msgs/msg/Header"](
            stamp=ts.types["builtin_interfaces/msg/Time"](sec=2, nanosec=5), frame_id="w"
        ),
        name=["a", "b"],
        position=np.array([1.25, -2.5]),
        velocity=np.array([0.5, 0.0]),
        effort=np.array([3.0, 4.0]),
    )
    dec = generate_dynamic(js_type, schema_text(js_type))[js_type]
    got = dec(bytes(ts.serialize_cdr(msg, js_type)))
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (2, 5, "w")
    assert list(got.name) == ["a", "b"] and list(got.position) == [1.25, -2.5]
    for t in {t.msgtype for t in graph_topics()}:
        assert t in generate_dynamic(t, schema_text(t)), t


# ---- a watched run -----------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Watchers(threading.Thread):
    """Clients of one run: one subscribed from before the start, a stalled one, and one that
    joins once the first has seen sim time ``late_at_s`` (None: no late one)."""

    def __init__(self, address_file: Path, late_at_s: float):
        super().__init__(daemon=True)
        self.address_file, self.late_at_s = address_file, late_at_s
        self.early = self.stalled = self.late = None
        self.late_joined_at_ns = None
        self.error: BaseException | None = None

    def run(self):
        try:
            url = wait_for_url(self.address_file)
            self.early = FoxgloveClient(url)
            self.early.subscribe()
            self.stalled = FoxgloveClient(url, stall=True)
            self.stalled.subscribe()
            if self.late_at_s is None:
                return
            self.late_joined_at_ns = self.early.wait_for_clock(self.late_at_s)
            self.late = FoxgloveClient(url)
            self.late.subscribe()
        except BaseException as exc:  # noqa: BLE001 - re-raised by the test
            self.error = exc

    def close(self):
        for c in (self.early, self.stalled, self.late):
            if c is not None:
                c.close()


@pytest.mark.ros
def test_a_watched_lockstep_run_equals_the_inprocess_engine_and_shows_its_own_data(
    tmp_path, ros_domain
):
    from dualarm_bringup.orchestrator import run_ros_graph
    from dualarm_engine.inprocess import Components, node_overrides, run_inprocess

    files = default_param_files("paper_1khz")
    ov = node_overrides("closed_chain", "pi_pd", 2.3, grip=True)  # through the grasp
    comp = Components.from_files(files, ov, grip=True)
    ref = run_inprocess(comp)
    port = free_port()
    watchers = Watchers(tmp_path / "logs" / "pi_pd_grip" / "live.json", late_at_s=1.0)
    watchers.start()
    t0 = time.monotonic()
    try:
        res = run_ros_graph(
            files,
            "closed_chain",
            "pi_pd",
            tmp_path,
            overrides=ov,
            domain_id=ros_domain,
            record=False,
            progress=False,
            run_name="pi_pd_grip",
            live=LiveAddress("127.0.0.1", port),
        )
        wall_s = time.monotonic() - t0
        watchers.join(timeout=10)
        if watchers.error is not None:
            raise watchers.error
        early, late = watchers.early, watchers.late
        time.sleep(0.3)  # the last frames in flight
    finally:
        watchers.close()

    # the run: unchanged by three clients, one of them stalled
    assert len(res.series["t_s"]) == 2301
    for c, x in ref.series.items():
        assert np.array_equal(np.asarray(res.series[c]), np.asarray(x), equal_nan=True), c

    # every topic the issue names is served and reached the client, decoded from its schema
    served = early.topics()
    assert {t.name for t in graph_topics()} <= set(served)
    wanted = [
        names.CLOCK_TOPIC,
        "/" + names.JOINT_STATES_TOPIC,
        "/" + names.REFERENCE_TOPIC,
        *["/" + names.command_topic(j) for j in names.JOINT_NAMES],
        "/" + names.INTERACTION_TOPIC,
        "/" + names.EVENTS_TOPIC,
        "/" + names.ARM1_TIP_WRENCH_TOPIC,
        "/" + names.ARM2_TIP_WRENCH_TOPIC,
        "/" + names.GRIP_TERMS_TOPIC,
        "/" + names.MARKERS_TOPIC,
    ]
    for topic in wanted:
        got = early.wait_for(topic)
        dec = early.decoder(topic)
        for _t, data in got[:3]:
            dec(data)

    # the joint states are the run's own: positions equal the time series at their stamps
    js = [early.decoder("/joint_states")(d) for _t, d in early.received("/joint_states")]
    dt = comp.task.dt
    for m in js:
        k = round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / dt)
        for j, name in enumerate(m.name):
            assert m.position[j] == ref.series[f"q_{name}"][k], (name, k)
    # in sim time, throttled to the display rate, and /clock and the server's time move with it
    log_times = [t for t, _ in early.received("/joint_states")]
    assert log_times == sorted(log_times) and log_times[-1] <= 2.3e9
    assert 2 <= len(js) <= DISPLAY_RATE_HZ * wall_s + 5 < 2301
    assert early.times and max(early.times) >= 2.0e9
    events = [early.decoder("/plant/events")(d).data for _t, d in early.received("/plant/events")]
    shown = [(json.loads(e)["kind"], json.loads(e)["t_s"]) for e in events]
    assert shown[:-1] == [(e["kind"], e["t_s"]) for e in ref.events] == [("grasp_engaged", 2.0)]
    assert shown[-1] == ("run_complete", pytest.approx(2.3))  # the plant's last word

    # the client that joined mid-run sees the run from there on, the events before it too
    late_js = late.wait_for("/joint_states")
    assert all(t >= watchers.late_joined_at_ns for t, _ in late_js)
    assert len(late.received("/plant/events")) == len(events)  # transient local

    # the layout's panels read fields these messages have
    layout = json.loads((ROOT / "docs" / "foxglove" / "dualarm.json").read_text())
    paths = _layout_paths(layout)
    assert paths
    from dualarm_recording.foxglove import layout_topics

    markers = "/" + names.MARKERS_TOPIC
    assert markers in layout["configById"]["3D!markers"]["topics"]
    assert set(layout_topics()) == {p.partition(".")[0] for p in paths} | {markers}
    for path in paths:
        topic, _, field = path.partition(".")
        assert topic in served, path
        data = early.wait_for(topic)[-1][1]
        _field(early.decoder(topic)(data), field)


class Leaver(threading.Thread):
    """A client on every topic that leaves once it saw sim time ``leave_at_s``, then a second
    one that comes after it (the view drops its subscriptions and makes them again mid-run)."""

    def __init__(self, address_file: Path, leave_at_s: float):
        super().__init__(daemon=True)
        self.address_file, self.leave_at_s = address_file, leave_at_s
        self.first = self.second = None
        self.left_at_ns = None
        self.error: BaseException | None = None

    def run(self):
        try:
            url = wait_for_url(self.address_file)
            self.first = FoxgloveClient(url)
            self.first.subscribe()
            self.left_at_ns = self.first.wait_for_clock(self.leave_at_s)
            self.first.close()
            time.sleep(0.3)  # a few display periods with nobody watching
            self.second = FoxgloveClient(url)
            self.second.subscribe()
        except BaseException as exc:  # noqa: BLE001 - re-raised by the test
            self.error = exc


@pytest.mark.ros
def test_a_watched_composed_run_with_the_manager_equals_the_inprocess_engine(tmp_path, ros_domain):
    """--composed --controllers manager: the collector takes its messages in executor callbacks
    (another path to the view). A client on every topic leaves mid-run and another comes: still
    the same bits, and the manager's effort vectors reach the clients as the run's own."""
    from dualarm_bringup.orchestrator import run_ros_graph
    from dualarm_engine.inprocess import Components, node_overrides, run_inprocess

    files = default_param_files("paper_1khz")
    ov = node_overrides("paper", "pi_pd", 1.5)
    ref = run_inprocess(Components.from_files(files, ov))
    clients = Leaver(tmp_path / "logs" / "pi_pd" / "live.json", leave_at_s=0.4)
    clients.start()
    try:
        res = run_ros_graph(
            files,
            "paper",
            "pi_pd",
            tmp_path,
            overrides=ov,
            domain_id=ros_domain,
            composed=True,
            controllers="manager",
            record=False,
            progress=False,
            live=LiveAddress("127.0.0.1", free_port()),
        )
        clients.join(timeout=10)
        if clients.error is not None:
            raise clients.error
        time.sleep(0.3)
    finally:
        for c in (clients.first, clients.second):
            if c is not None:
                c.close()
    for c, x in ref.series.items():
        assert np.array_equal(np.asarray(res.series[c]), np.asarray(x), equal_nan=True), c
    cmd = "/" + names.EFFORT_COMMANDS_TOPIC
    tip = "/" + names.ARM1_TIP_WRENCH_TOPIC  # one of the view's own subscriptions
    u = np.column_stack([ref.series[f"u_{j}"] for j in names.JOINT_NAMES])
    for client in (clients.first, clients.second):
        for topic in ("/" + names.JOINT_STATES_TOPIC, tip, "/" + names.MARKERS_TOPIC, cmd):
            assert client.received(topic), topic
        # each effort vector shown is one the manager sent: u of some row of the run
        for _t, data in client.received(cmd):
            v = np.asarray(client.decoder(cmd)(data).data)
            assert np.any(np.all(u == v, axis=1)), v
    # the second client's tip wrenches come from the subscription made again after the leave:
    # each newer than the last the first client got. (By stamp: the log time is the last /clock
    # received, so on a loaded machine the first wrench after the leave still had the leave's.)
    dec = clients.first.decoder(tip)

    def stamps(client):
        return [ns_of(dec(data).header.stamp) for _t, data in client.received(tip)]

    assert min(stamps(clients.second)) > max(stamps(clients.first))


def _layout_paths(node) -> list[str]:
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            if k in ("value", "topicPath") and isinstance(v, str) and v.startswith("/"):
                out.append(v)
            else:
                out += _layout_paths(v)
    elif isinstance(node, list):
        for v in node:
            out += _layout_paths(v)
    return out


def _field(msg, path: str):
    """``data[4]`` / ``effort[0]`` / ``header.stamp`` of a decoded message (IndexError or
    AttributeError when the message lacks it)."""
    obj = msg
    for part in filter(None, path.split(".")):
        name, _, idx = part.partition("[")
        obj = getattr(obj, name)
        if idx:
            obj = obj[int(idx.rstrip("]"))]
    return obj


# ---- the CLI -----------------------------------------------------------------------------------


def _run_cli(args, env=None):
    return subprocess.run(
        [str(BIN / "dualarm-run"), *args], capture_output=True, text=True, timeout=60, env=env
    )


@pytest.mark.parametrize(
    "args, says",
    [
        (["--live", "http"], "'http': the port 'http' is not a number"),
        (["--live", "8765", "--engine", "inprocess"], "--engine ros and --engine hardware only"),
        (["--live-rate-hz", "5"], "--live-rate-hz: applies with --live only"),
        (["--live", "8765", "--live-rate-hz", "-1"], "rate = -1.0 Hz"),
    ],
)
def test_cli_refuses_a_bad_live_option_before_starting_anything(tmp_path, args, says):
    p = _run_cli([*args, "--out", str(tmp_path / "run")])
    assert p.returncode == 2, p.stderr
    assert says in p.stderr
    assert not (tmp_path / "run").exists()


def test_cli_refuses_a_busy_live_port_before_starting_anything(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = _run_cli(["--live", str(port), "--out", str(tmp_path / "run")])
    assert p.returncode == 2, p.stderr
    assert f"--live 127.0.0.1:{port}: cannot listen there" in p.stderr
    assert not (tmp_path / "run").exists()


# ---- against a robot ---------------------------------------------------------------------------


@pytest.mark.ros
def test_the_hardware_engine_serves_the_robots_states_live_in_wall_time(
    tmp_path, ros_env, ros_domain, procs
):
    """``--engine hardware --live``: ``dualarm-live`` beside the controller side, against the
    free-running stand-in robot; the client sees the robot's states and the commands sent to it,
    stamped in wall time; the live view is stopped and reaped with the graph."""
    sys.path.insert(0, str(ROOT / "tests" / "hardware"))
    from test_hardware_engine import _robot

    t_end = 1.0
    robot = _robot(tmp_path, ros_env, procs, t_end=t_end)
    port = free_port()
    watchers = Watchers(tmp_path / "run" / "logs" / "pi_pd" / "live.json", late_at_s=None)
    watchers.start()
    t0_ns = time.time_ns()
    try:
        run = subprocess.run(
            [str(BIN / "dualarm-run"), "--engine", "hardware", "--controller", "pi_pd"]
            + ["--scenario", "paper_1khz", "--t-end", repr(t_end), "--no-record"]
            + ["--domain-id", str(ros_domain), "--no-progress", "--no-report"]
            + ["--live", str(port), "--out", str(tmp_path / "run")],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
        robot.communicate(timeout=60)
        watchers.join(timeout=10)
        if watchers.error is not None:
            raise watchers.error
        client = watchers.early
        time.sleep(0.3)
    finally:
        watchers.close()
    hw = "/" + names.HARDWARE_JOINT_STATES_TOPIC
    got = client.wait_for(hw, 3)
    dec = client.decoder(hw)
    assert set(names.JOINT_NAMES) <= set(dec(got[0][1]).name)  # the robot's order, its gripper
    assert all(t0_ns < t < time.time_ns() for t, _ in got)  # wall time, not sim time
    assert len(got) <= DISPLAY_RATE_HZ * (time.time_ns() - t0_ns) * 1e-9 + 5
    cmd = "/" + names.EFFORT_COMMANDS_TOPIC
    assert len(client.decoder(cmd)(client.wait_for(cmd)[-1][1]).data) == 4
    log = (tmp_path / "run" / "logs" / "pi_pd" / "live_view.log").read_text()
    assert "forwarded" in log and "wall time" in log


def test_dualarm_live_refuses_a_bad_or_busy_address_naming_it(tmp_path, ros_env):
    bad = subprocess.run(
        [str(BIN / "dualarm-live"), "--address", "host:port"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "'host:port': the port 'port' is not a number" in bad.stderr
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        busy = subprocess.run(
            [str(BIN / "dualarm-live"), "--address", str(port)],
            env=ros_env,  # it fails before its node exists; on a domain of its own regardless
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert busy.returncode == 2, busy.stderr
    assert f"dualarm-live: cannot listen on 127.0.0.1:{port}" in busy.stderr
