"""The ``mujoco`` plant model in closed-loop runs of the in-process engine.

* where the closed-chain model and MuJoCo should agree (a grip feed-forward large enough that the
  closed-chain grasp holds, and a sample time without the controllers' limit cycle), they do:
  joint angles within 1e-3 rad at every step, mean F1, F2 over 2.5-4 s within 5 % or 2 N;
* with the paper's factors at dt = 1 ms (the default before issue 9 moved it to 0.5 ms) MuJoCo lets
  the load slide and fall (docs/results.md); asserted as the physics gives it.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess  # noqa: E402
from dualarm_engine.metrics import run_metrics  # noqa: E402
from dualarm_msgs_util.param_files import default_param_files  # noqa: E402

FILES = default_param_files("paper")


# ---- the default scenario and the cross-check against the closed chain ----------


def _engine(model, overrides=None, dt=None):
    ov = node_overrides(model, "pi_pd")
    for node, vals in (overrides or {}).items():
        ov.setdefault(node, {}).update(vals)
    if dt is not None:
        ov.setdefault("/**", {})["dt_s"] = dt
    comp = Components.from_files(default_param_files("paper"), ov)
    return comp, run_inprocess(comp)


@pytest.mark.slow
def test_mujoco_agrees_with_the_closed_chain_when_the_grip_holds():
    """grip_safety_factor 10, dt = 0.5 ms (no sample-rate limit cycle, MODEL-NOTES item 8): joint
    angles within 1e-3 rad at every step, mean F1, F2 over 2.5-4 s within 5 % or 2 N, no slip, no
    drop. Where the models differ by construction (the load's free yaw in MuJoCo vs the rigid
    attachment) the in-plane friction is not compared."""
    ov = {"trajectory": {"grip_safety_factor": 10.0}}
    _, mj = _engine("mujoco", ov, dt=0.0005)
    _, cc = _engine(
        "closed_chain", {**ov, "plant": {"substeps": 4}}, dt=0.0005
    )  # RK4 h = 0.125 ms
    a, b = mj.series, cc.series
    joints = [c for c in a if c.startswith("q_arm")]
    worst = max(float(np.abs(a[c] - b[c]).max()) for c in joints)
    assert worst < 1e-3
    w = (a["t_s"] >= 2.5) & (a["t_s"] <= 4.0)
    for F in ("F1_N", "F2_N"):
        ma, mb = a[F][w].mean(), b[F][w].mean()
        assert abs(ma - mb) <= max(0.05 * abs(mb), 2.0), (F, ma, mb)
    assert [e["kind"] for e in mj.events] == ["grasp_engaged"]
    assert a["grasped"][-1] == 1.0 and abs(a["load_z_m"][-1] - a["load_z_m"][2000 * 2]) < 1e-5


@pytest.mark.slow
def test_the_paper_default_grasp_slides_and_drops_in_mujoco():
    """With the paper's factors at dt = 1 ms (grip factor 1) MuJoCo lets the load slide and fall:
    what docs/results.md reports. Asserted as the physics gives it, not tuned."""
    comp, res = _engine("mujoco", dt=0.001)
    m = run_metrics(res.series, res.events, comp.task)
    kinds = [e["kind"] for e in res.events]
    assert kinds[0] == "grasp_engaged" and "slip" in kinds and "drop" in kinds
    assert not m["grasp_held"] and m["load_drop_m"] > 1.0
    assert 2.0 < m["drop_t_s"] < 2.3


# ---- through the ROS graph ----------


@pytest.mark.ros
def test_composed_mujoco_run_equals_the_inprocess_engine_and_records_the_tip_wrenches(
    tmp_path, ros_domain
):
    """--composed with the mujoco model (through the grasp, the slip and the drop, t_end 2.3 s):
    the same rows and events as the in-process engine; the bag holds arm1/tip_wrench and
    arm2/tip_wrench for the steps 0..N (any the recorder missed are reported lost), stamped t_k,
    in the documented frames, with the values of the plant core (replayed here from the run's
    torques: the same plant, bit for bit)."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    from dualarm_bringup.orchestrator import run_ros_graph
    from dualarm_engine.timeseries import joint_columns
    from dualarm_sim.plants import make_plant

    from test_ros_graph import assert_series_equal

    ov = node_overrides("mujoco", "pi_pd", 2.3)
    ov["/**"]["dt_s"] = 0.001  # the paper's factors at 1 ms: the limit cycle drops the load
    comp = Components.from_files(FILES, ov)
    ref = run_inprocess(comp)
    res = run_ros_graph(
        FILES,
        "mujoco",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=True,
        record=True,
        progress=False,
    )
    assert res.info["ros"]["composed"] is True
    assert_series_equal(res.series, ref.series)
    kinds = [e["kind"] for e in ref.events]
    assert res.events == ref.events and "slip" in kinds and "drop" in kinds

    s = ref.series
    u = np.column_stack([s[c] for c in joint_columns("u")])
    d = np.column_stack([s[c] for c in joint_columns("tau_noise")]) + np.column_stack(
        [s[c] for c in joint_columns("tau_elastic")]
    )
    plant = make_plant(comp.robot, comp.task, comp.plant_params)
    want = []
    for k in range(len(u)):
        want.append(plant.tip_wrench())
        if k < len(u) - 1:
            plant.interaction(u[k], d[k])
            plant.step(u[k], d[k])
    ts = get_typestore(Stores.ROS2_JAZZY)
    got: dict[str, dict[int, np.ndarray]] = {}
    frames: dict[str, set] = {}
    (mcap_file,) = (tmp_path / "bag" / "pi_pd").glob("*.mcap")
    with mcap_file.open("rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages():
            if channel.topic in ("/arm1/tip_wrench", "/arm2/tip_wrench"):
                m = ts.deserialize_cdr(msg.data, schema.name)
                k = round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6)
                f, t = m.wrench.force, m.wrench.torque
                got.setdefault(channel.topic, {})[k] = np.array([f.x, f.y, f.z, t.x, t.y, t.z])
                frames.setdefault(channel.topic, set()).add(m.header.frame_id)
    assert frames == {"/arm1/tip_wrench": {"arm1_tip"}, "/arm2/tip_wrench": {"arm2_tip"}}
    lost = res.info["ros"]["bag_lost_messages"]  # a recorder that lags on a loaded machine says so
    for i, topic in enumerate(("/arm1/tip_wrench", "/arm2/tip_wrench")):
        assert set(got[topic]) <= set(range(len(u)))
        assert len(got[topic]) + lost.get(topic, 0) == len(u)
        assert len(got[topic]) > 0.9 * len(u)
        for k, w in got[topic].items():
            assert np.array_equal(w, want[k][i]), (topic, k)
    # the readings are not vacuous: the tips pushed on the load after the grasp
    assert max(abs(w[0]) for k, w in got["/arm1/tip_wrench"].items() if 2000 <= k < 2100) > 1.0


def test_load_drop_and_grasp_held_in_the_metrics():
    """load_drop_m is the largest fall below the height at t_grasp (closed form of a synthetic
    series: z = -0.5 a (t - 2.5)^2 after 2.5 s), drop_t_s the first drop event; a drop makes
    grasp_held false even without a slip; a planar run reports 0."""
    comp = Components.from_files(FILES, node_overrides("paper", "pi_pd", 0.1))
    task = comp.task.__class__(**{**comp.task.__dict__, "t_end": 4.0})
    t = np.arange(4001) * 0.001
    z = np.where(t > 2.5, -0.5 * 3.0 * (t - 2.5) ** 2, -1e-5)
    from dualarm_engine.timeseries import COLUMNS

    series = {c: np.zeros_like(t) for c in COLUMNS}
    series["t_s"], series["load_z_m"] = t, z
    series["grasped"] = (t >= 2.0).astype(float)
    drop = [{"t_s": 2.7, "kind": "drop", "detail": {}}]
    m = run_metrics(series, drop, task)
    assert m["load_drop_m"] == pytest.approx(0.5 * 3.0 * 1.5**2 - 1e-5, rel=1e-12)
    assert m["drop_t_s"] == 2.7 and m["slip_events"] == 0 and m["grasp_held"] is False
    series["load_z_m"] = np.zeros_like(t)
    m = run_metrics(series, [], task)
    assert m["load_drop_m"] == 0.0 and m["drop_t_s"] is None and m["grasp_held"] is True


def test_dualarm_run_plant_choices():
    """--plant all (the default) runs every model, both the paper and closed-chain ones."""
    from dualarm_bringup.run import PLANT_GROUPS, parse_args
    from dualarm_msgs_util.names import PLANT_MODELS

    assert parse_args([]).plant == "all" and PLANT_GROUPS["all"] == PLANT_MODELS
    assert "mujoco" in PLANT_MODELS and PLANT_GROUPS["both"] == ("paper", "closed_chain")
    assert parse_args(["--plant", "mujoco"]).plant == "mujoco"
