"""Each node of the graph alone, as its console script, over real DDS (no mocks).

A probe process (``tests/ros_probe.py``) plays the rest of the graph: it publishes hand-made
messages and reports what the node under test publishes. Expected values come from the same core
classes the node wraps, run in this process, so every numeric check is exact (``==``).

Also: a bad params file (wrong type, out of range, unknown key) stops each node with exit code 2
and one stderr line naming file, key and value; malformed messages sent to a controller are
rejected, counted on /diagnostics, and never answered.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_msgs_util.names import CONTROLLER_NODES, JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files

from ros_probe import Probe, joint_state, stamp_k

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "params"
BIN = Path(sys.executable).parent
DT = 0.001  # the dt of params/scenarios/paper_1khz.yaml, the scenario of these tests
JS = "sensor_msgs/msg/JointState"
F64 = "std_msgs/msg/Float64MultiArray"

#: node -> (console script, its own params file)
NODES = {
    "plant": ("plant_node", "plant.yaml"),
    "trajectory": ("trajectory_node", "trajectory.yaml"),
    "disturbance": ("disturbance_node", "disturbances.yaml"),
    **{n: ("fuzzy_controller_node", "controllers.yaml") for n in CONTROLLER_NODES},
}


def node_cmd(node: str, *extra_files: Path, params: dict | None = None) -> list[str]:
    """The node's command line as its module docstring gives it (robot, own file, scenario)."""
    exe, own = NODES[node]
    cmd = [str(BIN / exe), "--ros-args"]
    if node in CONTROLLER_NODES:
        cmd += ["-r", f"__node:={node}"]
    for f in (
        PARAMS / "robot.yaml",
        PARAMS / own,
        PARAMS / "scenarios" / "paper_1khz.yaml",
        *extra_files,
    ):
        cmd += ["--params-file", str(f)]
    params = dict(params or {})
    if node in CONTROLLER_NODES:
        params.setdefault("joint", node.removesuffix("_controller"))
    for k, v in params.items():
        cmd += ["-p", f"{k}:={v}"]
    return cmd


def start_node(
    procs, env, node: str, *extra_files: Path, params: dict | None = None
) -> subprocess.Popen:
    p = subprocess.Popen(
        node_cmd(node, *extra_files, params=params),
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(p)
    return p


def stop_node(p: subprocess.Popen, timeout: float = 10.0) -> tuple[int, str]:
    """SIGINT, then the exit code and stderr (nodes exit 0 on SIGINT)."""
    import signal

    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        _out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        _out, err = p.communicate()
        raise AssertionError(
            f"{p.args[0]} did not exit within {timeout} s of SIGINT: {err[-2000:]}"
        )
    return p.returncode, err


@pytest.fixture(scope="module")
def comp():
    """The core components of the paper scenario (the nodes' values come from the same files)."""
    from dualarm_engine.inprocess import Components

    return Components.from_files(default_param_files("paper_1khz"))


# ---- trajectory
# ------------------------------------------------------------------------------------


@pytest.mark.ros
def test_trajectory_node_answers_a_state_with_the_references_ahead(ros_env, procs, comp):
    """On the state of step k it sends the references of k .. k+lookahead (50), exactly the core
    generator's samples; a later state inside the window sends the next batch only."""
    from dualarm_trajectory.reference import TrajectoryGenerator

    probe = Probe(
        procs, ros_env, subs=[("/reference/joint_states", JS)], pubs=[("/joint_states", JS)]
    )
    node = start_node(procs, ros_env, "trajectory")
    probe.wait_matched(pubs={"/joint_states": 1}, subs={"/reference/joint_states": 1})
    q0 = comp.task.q0
    probe.publish("/joint_states", joint_state(0, JOINT_NAMES, q0, [0.0] * 4, [0.0] * 4))
    refs = probe.wait_for("/reference/joint_states", 51)
    time.sleep(0.3)  # nothing else may come for one state (not a speed check: it asserts absence)
    refs = probe.messages("/reference/joint_states")
    assert [stamp_k(m) for m in refs] == list(range(51))
    gen = TrajectoryGenerator(comp.robot, comp.task, comp.trajectory_params)
    for k, m in enumerate(refs):
        r = gen.sample(k * DT)
        assert m["name"] == list(JOINT_NAMES)
        assert (
            m["position"] == r.q.tolist()
            and m["velocity"] == r.dq.tolist()
            and m["effort"] == r.tau_ff.tolist()
        ), k
    # state 30: 50 - 30 = 20 <= 25 steps left ahead -> the batch 51 .. 80
    probe.publish("/joint_states", joint_state(30, JOINT_NAMES, q0, [0.0] * 4, [0.0] * 4))
    refs = probe.wait_for("/reference/joint_states", 81)
    assert [stamp_k(m) for m in refs] == list(range(81))
    assert refs[80]["position"] == gen.sample(80 * DT).q.tolist()
    assert probe.close() == 0
    code, err = stop_node(node)
    assert code == 0, err


# ---- controllers
# ----------------------------------------------------------------------------------


def _ref_values(k: int):
    """A reference near the initial posture (rad, rad/s, N m) that differs per step and joint."""
    q0 = np.array([0.0, 0.9 * math.pi, math.pi, -0.9 * math.pi])
    qr = q0 + 0.01 * (k + 1) * np.array([1.0, -2.0, 3.0, -4.0])
    dqr = 0.1 * np.array([1.0, 2.0, -1.0, -2.0]) * (k + 1)
    ff = np.array([1.5, -2.5, 3.5, -4.5])
    return q0, qr, dqr, ff


@pytest.mark.ros
def test_each_controller_answers_a_state_and_reference_pair_stamped_like_the_state(ros_env, procs):
    """All four controller processes at once: for each (state k, reference k) pair each publishes
    one
    command named [joint], stamped t_k, with the core controller's torque (and the terms)."""
    from dualarm_fuzzy_control.controller import FuzzyJointController
    from dualarm_fuzzy_control.params import ControllerParams

    files = [
        PARAMS / "robot.yaml",
        PARAMS / "controllers.yaml",
        PARAMS / "scenarios" / "paper_1khz.yaml",
    ]
    subs = [(f"/fuzzy/{j}/command", JS) for j in JOINT_NAMES] + [
        (f"/fuzzy/{j}/terms", F64) for j in JOINT_NAMES
    ]
    probe = Probe(
        procs, ros_env, subs=subs, pubs=[("/joint_states", JS), ("/reference/joint_states", JS)]
    )
    nodes = {n: start_node(procs, ros_env, n) for n in CONTROLLER_NODES}
    probe.wait_matched(
        pubs={"/joint_states": 4, "/reference/joint_states": 4}, subs={t: 1 for t, _ in subs}
    )
    ctrls = [
        FuzzyJointController(ControllerParams.from_files(files, node=n)) for n in CONTROLLER_NODES
    ]
    for c in ctrls:
        c.reset()
    expected = {j: [] for j in JOINT_NAMES}
    dq = np.array([0.05, -0.05, 0.02, -0.02])
    for k in range(3):
        q, qr, dqr, ff = _ref_values(k)
        q = q + 0.001 * k
        # the reference first for k = 0, the state first afterwards: matching is by stamp
        msgs = [
            ("/reference/joint_states", joint_state(k, JOINT_NAMES, qr, dqr, ff)),
            ("/joint_states", joint_state(k, JOINT_NAMES, q, dq, [0.0] * 4)),
        ]
        for topic, m in msgs if k == 0 else msgs[::-1]:
            probe.publish(topic, m)
        for j, c in zip(JOINT_NAMES, ctrls):
            i = JOINT_NAMES.index(j)
            expected[j].append(c.step(float(qr[i] - q[i]), float(dqr[i] - dq[i]), float(ff[i])))
        for j in JOINT_NAMES:  # answered before the next state goes out
            probe.wait_for(f"/fuzzy/{j}/command", k + 1)
    for j in JOINT_NAMES:
        cmds = probe.wait_for(f"/fuzzy/{j}/command", 3)
        assert [stamp_k(m) for m in cmds] == [0.0, 1.0, 2.0], j
        assert all(m["name"] == [j] and m["position"] == [] and m["velocity"] == [] for m in cmds)
        assert [m["effort"] for m in cmds] == [[o.u] for o in expected[j]], j
        terms = probe.wait_for(f"/fuzzy/{j}/terms", 3)
        assert [m["data"][:4] for m in terms] == [
            [k * DT, o.u_pd, o.u_pi, o.u_ff] for k, o in enumerate(expected[j])
        ]
        assert terms[0]["layout"]["dim"][0]["label"].startswith("stamp_s,")
    # pi_pd: the PI part integrates, so the same error would not give the same torque twice
    assert all(o.u_pi != 0.0 for o in expected["arm1_joint1"][1:])
    assert probe.close() == 0
    for n, p in nodes.items():
        code, err = stop_node(p)
        assert code == 0, (n, err)


@pytest.mark.ros
def test_controller_rejects_and_counts_malformed_messages_and_never_answers_them(ros_env, procs):
    """3 joint names, a NaN position, an off-grid stamp, a NaN reference: each is counted by reason
    (final /diagnostics), none produces a command; the valid steps around them are answered."""
    from dualarm_fuzzy_control.controller import FuzzyJointController
    from dualarm_fuzzy_control.params import ControllerParams

    node_name, joint = "arm1_joint1_controller", "arm1_joint1"
    cmd_topic = f"/fuzzy/{joint}/command"
    probe = Probe(
        procs,
        ros_env,
        subs=[(cmd_topic, JS), ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")],
        pubs=[("/joint_states", JS), ("/reference/joint_states", JS)],
    )
    # t_end 3 ms: step 3 is the last, after which the node publishes its final diagnostics
    node = start_node(procs, ros_env, node_name, params={"t_end_s": 0.003})
    probe.wait_matched(
        pubs={"/joint_states": 1, "/reference/joint_states": 1},
        subs={cmd_topic: 1, "/diagnostics": 1},
    )
    files = [
        PARAMS / "robot.yaml",
        PARAMS / "controllers.yaml",
        PARAMS / "scenarios" / "paper_1khz.yaml",
    ]
    ctrl = FuzzyJointController(ControllerParams.from_files(files, node=node_name))
    ctrl.reset()
    dq = [0.0] * 4

    def valid(k):
        q, qr, dqr, ff = _ref_values(k)
        probe.publish("/reference/joint_states", joint_state(k, JOINT_NAMES, qr, dqr, ff))
        probe.publish("/joint_states", joint_state(k, JOINT_NAMES, q, dq, [0.0] * 4))
        return ctrl.step(float(qr[0] - q[0]), float(dqr[0] - dq[0]), float(ff[0]))

    outs = {0: valid(0)}
    probe.wait_for(cmd_topic, 1)
    q, qr, dqr, ff = _ref_values(1)
    bad_nan = list(q)
    bad_nan[2] = float("nan")
    off_grid = joint_state(1, JOINT_NAMES, q, dq, [0.0] * 4)
    off_grid["header"]["stamp"] = {"sec": 0, "nanosec": 1_500_000}  # 1.5 ms: not on the 1 ms grid
    nan_ref = list(qr)
    nan_ref[0] = float("nan")
    probe.publish("/joint_states", joint_state(1, JOINT_NAMES[:3], q[:3], dq[:3], [0.0] * 3))
    probe.publish("/joint_states", joint_state(1, JOINT_NAMES, bad_nan, dq, [0.0] * 4))
    probe.publish("/joint_states", off_grid)
    probe.publish("/reference/joint_states", joint_state(1, JOINT_NAMES, nan_ref, dqr, ff))
    # step 1 never gets a valid state: steps 2 and 3 are answered, from the controller state after
    # step 0
    outs[2] = valid(2)
    outs[3] = valid(3)
    cmds = probe.wait_for(cmd_topic, 3)
    diag = probe.wait_for(
        "/diagnostics",
        1,
        where=lambda m: (
            m["status"][0]["name"] == node_name and m["status"][0]["message"] == "run complete"
        ),
    )
    time.sleep(0.2)  # asserts absence of further commands below, not a speed
    cmds = probe.messages(cmd_topic)
    assert [stamp_k(m) for m in cmds] == [0.0, 2.0, 3.0]
    assert [m["effort"] for m in cmds] == [[outs[k].u] for k in (0, 2, 3)]
    import json

    st = diag[-1]["status"][0]
    values = {kv["key"]: json.loads(kv["value"]) for kv in st["values"]}
    assert values["final"] is True and st["message"] == "run complete"
    assert values["rejected"] == {
        "/joint_states: names": 1,
        "/joint_states: non_finite": 1,
        "/joint_states: stamp": 1,
        "/reference/joint_states: non_finite": 1,
    }, values
    assert values["rejected_total"] == 4 and values["answered"] == 3 and values["last_step"] == 3
    assert st["level"] == [1]  # WARN: messages were rejected
    assert probe.close() == 0
    code, err = stop_node(node)
    assert code == 0, err
    assert "rejected a message on /joint_states (names" in err


# ---- disturbance
# ---------------------------------------------------------------------------------


@pytest.mark.ros
def test_disturbance_node_answers_each_state_with_the_core_torques(ros_env, procs, comp):
    from dualarm_sim.disturbances import DisturbanceGenerator

    probe = Probe(
        procs,
        ros_env,
        subs=[("/disturbance/torques", JS), ("/disturbance/components", F64)],
        pubs=[("/joint_states", JS)],
    )
    node = start_node(procs, ros_env, "disturbance")
    probe.wait_matched(
        pubs={"/joint_states": 1}, subs={"/disturbance/torques": 1, "/disturbance/components": 1}
    )
    gen = DisturbanceGenerator(comp.robot, comp.task, comp.disturbance_params)
    gen.reset()
    q = comp.task.q0.copy()
    dq = np.array([0.1, -0.2, 0.3, -0.4])
    expected = []
    steps = (0, 1, 2300, 2301)  # 2300 > onset 2.2 s: the elastic element pulls
    for i, k in enumerate(steps):
        qk = q + 0.01 * i
        probe.publish("/joint_states", joint_state(k, JOINT_NAMES, qk, dq, [0.0] * 4))
        expected.append(gen.step(k, qk, dq))
        probe.wait_for("/disturbance/torques", i + 1)
    torques = probe.messages("/disturbance/torques")
    assert [stamp_k(m) for m in torques] == list(steps)
    assert [m["effort"] for m in torques] == [d.total.tolist() for d in expected]
    assert all(m["name"] == list(JOINT_NAMES) for m in torques)
    comps = probe.wait_for("/disturbance/components", len(steps))
    assert [m["data"] for m in comps] == [
        [k * DT, *d.noise.tolist(), *d.elastic.tolist()] for k, d in zip(steps, expected)
    ]
    assert np.any(expected[-1].elastic != 0.0) and np.all(expected[0].elastic == 0.0)
    assert probe.close() == 0
    code, err = stop_node(node)
    assert code == 0, err


# ---- plant --------------------------------------------------------------------------------------


@pytest.mark.ros
def test_plant_node_publishes_t0_on_the_trigger_and_steps_on_the_answers(ros_env, procs, comp):
    """Lockstep: after /plant/start it publishes /clock and /joint_states at t = 0 (the initial
    posture at rest), waits; the four commands and the disturbance stamped 0 give row 0's
    interaction and the state at t = dt, both exactly the core plant's."""
    from dualarm_sim.plants import make_plant

    cmd_topics = [f"/fuzzy/{j}/command" for j in JOINT_NAMES]
    probe = Probe(
        procs,
        ros_env,
        subs=[
            ("/clock", "rosgraph_msgs/msg/Clock"),
            ("/joint_states", JS),
            ("/plant/interaction", F64),
        ],
        pubs=[("/plant/start", "std_msgs/msg/Empty"), ("/disturbance/torques", JS)]
        + [(t, JS) for t in cmd_topics],
    )
    node = start_node(procs, ros_env, "plant", params={"lockstep_timeout_s": 60.0})
    probe.wait_matched(
        pubs={t: 1 for t in cmd_topics + ["/disturbance/torques", "/plant/start"]},
        subs={"/clock": 1, "/joint_states": 1, "/plant/interaction": 1},
    )
    time.sleep(0.3)
    assert probe.messages("/joint_states") == []  # nothing before the trigger
    probe.publish("/plant/start", {})
    s0 = probe.wait_for("/joint_states", 1)[0]
    clock0 = probe.wait_for("/clock", 1)[0]
    assert clock0["clock"] == {"sec": 0, "nanosec": 0}
    plant = make_plant(comp.robot, comp.task, comp.plant_params)
    st = plant.reset()
    assert stamp_k(s0) == 0.0 and s0["name"] == list(JOINT_NAMES)
    assert s0["position"] == st.q.tolist() == comp.task.q0.tolist()
    assert s0["velocity"] == [0.0] * 4 and s0["effort"] == [0.0] * 4
    u = np.array([10.0, -5.0, 2.5, -1.25])
    d = np.array([0.5, -0.25, 0.125, 0.0])
    for j, t in zip(JOINT_NAMES, cmd_topics):
        probe.publish(t, joint_state(0, [j], effort=[u[JOINT_NAMES.index(j)]]))
    time.sleep(0.2)
    assert len(probe.messages("/joint_states")) == 1  # still waiting: the disturbance is missing
    probe.publish("/disturbance/torques", joint_state(0, JOINT_NAMES, effort=d))
    s1 = probe.wait_for("/joint_states", 2)[1]
    inter = probe.wait_for("/plant/interaction", 1)[0]
    i0 = plant.interaction(u, d)
    s = plant.state
    expected_inter = [
        0.0,
        i0.F1,
        i0.F2,
        i0.Fs1y,
        i0.Fs2y,
        i0.friction_margin,
        i0.mismatch[0],
        i0.mismatch[1],
        0.0,
        s.load_pos[0],
        s.load_pos[1],
        i0.Fs1z,
        i0.Fs2z,
        s.load_z,
    ]
    assert inter["data"] == expected_inter
    plant.step(u, d)
    assert stamp_k(s1) == 1.0
    assert s1["position"] == plant.state.q.tolist() and s1["velocity"] == plant.state.dq.tolist()
    assert s1["effort"] == u.tolist()  # the torque applied over the period that ended
    assert probe.close() == 0
    code, err = stop_node(node)
    assert code == 0, err


@pytest.mark.ros
def test_plant_node_alone_without_trigger_resends_t0_then_times_out_naming_what_is_missing(
    ros_env, procs
):
    """start_on_trigger false: it starts at once; with nobody answering it publishes the state of
    t = 0 again after resend_after_s, and after lockstep_timeout_s exits 3 naming the five
    sources."""
    probe = Probe(
        procs, ros_env, subs=[("/joint_states", JS), ("/plant/events", "std_msgs/msg/String")]
    )
    node = start_node(
        procs,
        ros_env,
        "plant",
        # 8 s, not 3: /joint_states is volatile, so the probe sees only the resends after its
        # reader matched, and on a loaded machine matching has taken over 3 s (the probe then got
        # the transient-local timeout event and no state, twice in one suite)
        params={"start_on_trigger": "false", "resend_after_s": 0.5, "lockstep_timeout_s": 8.0},
    )
    states = probe.wait_for("/joint_states", 1, timeout=30.0)
    assert all(stamp_k(m) == 0.0 for m in states)
    try:
        _out, err = node.communicate(timeout=30.0)
    except subprocess.TimeoutExpired:
        raise AssertionError("the plant did not end the stalled run")
    assert node.returncode == 3, err
    assert "lockstep timeout: step 0" in err
    for src in [f"{j}_controller" for j in JOINT_NAMES] + ["disturbance"]:
        assert src in err
    import json

    events = [json.loads(m["data"]) for m in probe.wait_for("/plant/events", 1)]
    assert events[-1]["kind"] == "lockstep_timeout" and events[-1]["detail"]["step"] == 0
    assert all(stamp_k(m) == 0.0 for m in probe.messages("/joint_states"))
    assert probe.close() == 0


# ---- bad parameters
# -------------------------------------------------------------------------------

BAD = [
    # node, file text, key as named in the message, value as named in the message
    ("plant", "plant:\n  ros__parameters:\n    model: nope\n", "plant.model", "'nope'"),
    ("plant", "plant:\n  ros__parameters:\n    substeps: 8.5\n", "plant.substeps", "8.5"),
    (
        "trajectory",
        "trajectory:\n  ros__parameters:\n    lookahead_steps: 0\n",
        "trajectory.lookahead_steps",
        "0",
    ),
    (
        "trajectory",
        "trajectory:\n  ros__parameters:\n    lookahed_steps: 5\n",
        "trajectory.lookahed_steps",
        "5",
    ),
    (
        "disturbance",
        "disturbance:\n  ros__parameters:\n    noise_std_N_m: two\n",
        "disturbance.noise_std_N_m",
        "'two'",
    ),
    (
        "disturbance",
        "disturbance:\n  ros__parameters:\n    bogus_gain: 1.0\n",
        "disturbance.bogus_gain",
        "1.0",
    ),
    (
        "arm1_joint1_controller",
        "arm1_joint1_controller:\n  ros__parameters:\n    pd_sf_u_N_m: -3.0\n",
        "arm1_joint1_controller.pd_sf_u_N_m",
        "-3.0",
    ),
    ("arm2_joint2_controller", "/**:\n  ros__parameters:\n    pd_sf_e: 10\n", "/**.pd_sf_e", "10"),
    (
        "arm1_joint2_controller",
        "arm1_joint2_controller:\n  ros__parameters:\n    no_such_gain: 1.0\n",
        "arm1_joint2_controller.no_such_gain",
        "1.0",
    ),
]


@pytest.mark.ros
@pytest.mark.parametrize(
    "node,text,key,value", BAD, ids=[f"{b[0]}-{b[2].split('.')[-1]}" for b in BAD]
)
def test_a_bad_params_file_stops_the_node_with_exit_2_and_one_line(
    tmp_path, ros_env, procs, node, text, key, value
):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    p = start_node(procs, ros_env, node, bad)
    try:
        _out, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{node} did not stop on a bad parameter")
    assert p.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{node}: error: ")
    assert str(bad) in lines[0] and f"{key} = {value}" in lines[0], lines[0]
    assert "Traceback" not in err


@pytest.mark.ros
@pytest.mark.parametrize(
    "node,params,needle",
    [
        ("plant", {"dt_s": 0.5}, "override plant.dt_s = 0.5"),
        (
            "arm1_joint1_controller",
            {"joint": "arm2_joint1"},
            "arm1_joint1_controller.joint = 'arm2_joint1'",
        ),
    ],
    ids=["override-out-of-range", "controller-of-another-joint"],
)
def test_a_bad_override_stops_the_node_with_exit_2(ros_env, procs, node, params, needle):
    p = start_node(procs, ros_env, node, params=params)
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], err


@pytest.mark.ros
def test_effort_bridge_rejects_and_counts_malformed_commands_and_never_sends_them(ros_env, procs):
    """A command named for another joint, one with two efforts, one with NaN: counted by reason
    (/diagnostics), none completes a vector; the valid set of the same stamp still goes out."""
    import json

    # command_timeout_s long: the probe's seven messages may spread over more than the default 5
    # ms,
    # and the `wait` policy never sends a stamp completed after its timeout
    node = subprocess.Popen(
        [
            str(BIN / "effort_bridge_node"),
            "--ros-args",
            "--params-file",
            str(PARAMS / "robot.yaml"),
            "--params-file",
            str(PARAMS / "hardware.yaml"),
            "-p",
            "command_timeout_s:=5.0",
            # and no watchdog: its safe command would be a second vector
            "-p",
            "watchdog_s:=10.0",
        ],
        env=ros_env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(node)
    cmd = {j: f"/fuzzy/{j}/command" for j in JOINT_NAMES}
    probe = Probe(
        procs,
        ros_env,
        subs=[
            ("/effort_controller/commands", F64),
            ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        ],
        pubs=[(t, JS) for t in cmd.values()],
    )
    probe.wait_matched(
        pubs={t: 1 for t in cmd.values()},
        subs={"/effort_controller/commands": 1, "/diagnostics": 1},
    )
    j0 = JOINT_NAMES[0]
    probe.publish(cmd[j0], joint_state(0, [JOINT_NAMES[1]], effort=[9.0]))  # names
    probe.publish(cmd[j0], joint_state(0, [j0], effort=[9.0, 9.0]))  # length
    probe.publish(cmd[j0], joint_state(0, [j0], effort=[float("nan")]))  # non_finite
    for i, j in enumerate(JOINT_NAMES):
        probe.publish(cmd[j], joint_state(0, [j], effort=[float(i + 1)]))
    (vec,) = probe.wait_for("/effort_controller/commands", 1)
    assert vec["data"] == [1.0, 2.0, 3.0, 4.0]

    def counters(m):
        st = m["status"][0]
        return (
            {kv["key"]: json.loads(kv["value"]) for kv in st["values"]}
            if st["name"] == "effort_bridge"
            else {}
        )

    diag = probe.wait_for(
        "/diagnostics", 1, where=lambda m: counters(m).get("sent", 0) >= 1, timeout=10.0
    )
    values = counters(diag[-1])
    assert values["rejected"] == {f"{cmd[j0]}: names": 1, f"{cmd[j0]}: length": 1}, values
    assert values["non_finite"] == 1 and values["sent"] == 1
    time.sleep(0.3)  # asserts absence of a second vector, not a speed
    assert len(probe.messages("/effort_controller/commands")) == 1
    assert probe.close() == 0
    code, err = stop_node(node)
    assert code == 0, err
