"""Grip-force control through the ROS graph (``dualarm-run --engine ros --grip on``): the
``grip_controller`` node answers each state with the tip wrenches published with it, the plant's
lockstep waits for ``grip/torques``, and the run equals the in-process engine bit for bit (the
reference is the engine, a second implementation of the same loop: the node and the plant node
only decode and add)."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.timeseries import GRIP_COLUMNS
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files

T_GRASP = 0.3


def _files(model: str):
    """What dualarm-run reads for ``model``: the closed chain's grasp file turns the command
    decoupling on (kappa = 1)."""
    return default_param_files("paper_1khz", model)


def _overrides(model: str) -> dict:
    # The paper's task with a 0.3 s approach, noise and the spring from 0.1 s after the grasp,
    # and noisy wrench sensors: short, and every input of the grip loop is exercised.
    ov = node_overrides(model, "pi_pd", T_GRASP + 0.25, grip=True)
    ov["/**"]["t_grasp_s"] = T_GRASP
    ov["disturbance"] = {"elastic_onset_s": T_GRASP + 0.1}
    ov["plant"].update({"tip_wrench_noise_std_N": 0.5, "tip_wrench_noise_seed": 7})
    return ov


@pytest.mark.ros
@pytest.mark.parametrize(
    "model, composed, kappa", [("closed_chain", False, 1.0), ("mujoco", True, 0.0)]
)
def test_lockstep_grip_run_equals_the_inprocess_engine(
    tmp_path, ros_domain, model, composed, kappa
):
    """With command decoupling (closed chain, kappa = 1) the node also waits for the four joint
    commands of each state; without it (mujoco) it does not subscribe to them."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    from dualarm_bringup.orchestrator import run_ros_graph

    ov = _overrides(model)
    files = _files(model)
    ref_comp = Components.from_files(files, ov, grip=True)
    assert ref_comp.grip_params.decoupling_gain == kappa
    ref = run_inprocess(ref_comp).series
    res = run_ros_graph(
        files,
        model,
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=composed,
        record=True,
        progress=False,
        run_name="pi_pd_grip",
    )
    s = res.series
    assert set(s) == set(ref) and set(GRIP_COLUMNS) <= set(s)
    for c in ref:
        assert np.array_equal(s[c], ref[c], equal_nan=True), c
    # the loop did something: it sensed the squeeze and answered with torques once grasped
    grasped = s["grasped"] > 0.5
    assert grasped.any() and np.isfinite(s["squeeze_sensed_N"][grasped]).all()
    assert np.abs(s["u_grip_arm1_joint1"][grasped]).max() > 1.0
    assert (tmp_path / "timeseries_pi_pd_grip.csv").exists()
    assert res.info["ros"]["bag_lost_messages"] == {}
    # the bag holds the grip topics of every step, decoded by an independent reader
    ts = get_typestore(Stores.ROS2_JAZZY)
    (mcap_file,) = (tmp_path / "bag" / "pi_pd_grip").glob("*.mcap")
    tau: dict[int, list[float]] = {}
    n_terms = 0
    with mcap_file.open("rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(
            topics=["/grip/torques", "/grip/terms"]
        ):
            m = ts.deserialize_cdr(msg.data, schema.name)
            if channel.topic == "/grip/torques":
                k = round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6)
                tau.setdefault(k, list(m.effort))
            else:
                n_terms += 1
    n = len(s["t_s"]) - 1
    assert sorted(tau) == list(range(n + 1)) and n_terms >= n + 1
    for i, j in enumerate(JOINT_NAMES):
        assert [tau[k][i] for k in range(n + 1)] == list(s[f"u_grip_{j}"])
