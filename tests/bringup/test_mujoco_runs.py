"""The ``mujoco`` plant model in closed-loop runs of the in-process engine.

* where the closed-chain model and MuJoCo should agree (a grip feed-forward large enough that the
  closed-chain grasp holds, and a sample time without the controllers' limit cycle), they do:
  joint angles within 1e-3 rad at every step, mean F1, F2 over 2.5-4 s within 5 % or 2 N;
* with the paper's defaults MuJoCo lets the load slide and fall (docs/results.md); asserted as the
  physics gives it.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dualarm_bringup.engine import Components, node_overrides, run_inprocess  # noqa: E402
from dualarm_bringup.metrics import run_metrics  # noqa: E402
from dualarm_msgs_util.param_files import default_param_files  # noqa: E402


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
    """With the paper's defaults (dt = 1 ms, grip factor 1) MuJoCo lets the load slide and fall:
    what docs/results.md reports. Asserted as the physics gives it, not tuned."""
    comp, res = _engine("mujoco")
    m = run_metrics(res.series, res.events, comp.task)
    kinds = [e["kind"] for e in res.events]
    assert kinds[0] == "grasp_engaged" and "slip" in kinds and "drop" in kinds
    assert not m["grasp_held"] and m["load_drop_m"] > 1.0
    assert 2.0 < m["drop_t_s"] < 2.3
