"""Trajectory generator: approach, transport, joint references, pre-run check."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.param_files import params_dir
from dualarm_model.kinematics import fk, jacobian
from dualarm_trajectory.params import TRAJECTORY_SCHEMA, TrajectoryParams
from dualarm_trajectory.reference import TrajectoryError, TrajectoryGenerator

ROBOT = RobotParams.default()
TASK = TaskParams.default()
PARAMS = TrajectoryParams.default()
GEN = TrajectoryGenerator(ROBOT, TASK, PARAMS)
TG = TASK.t_grasp
RIGHT_FACE = TASK.load_initial[0] + ROBOT.d1 / 2
LEFT_FACE = TASK.load_initial[0] - ROBOT.d1 / 2


def test_params_file_matches_schema_defaults(tmp_path):
    p = TrajectoryParams.from_files([params_dir() / "trajectory.yaml"])
    assert p == PARAMS
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory:\n  ros__parameters:\n    approach_profile: cubic\n")
    with pytest.raises(ParamError, match=r"bad.yaml: trajectory.approach_profile = 'cubic'"):
        TrajectoryParams.from_files([bad])
    assert (
        TrajectoryParams.from_files([], overrides={"grip_safety_factor": 2.0}).grip_safety_factor
        == 2.0
    )
    assert {s.name for s in TRAJECTORY_SCHEMA} >= {
        "grip_feedforward_enabled",
        "grip_safety_factor",
    }


def test_reference_starts_at_initial_joints_at_rest():
    r = GEN.sample(0.0)
    np.testing.assert_allclose(r.q, TASK.q0, atol=1e-12)
    np.testing.assert_allclose(np.r_[r.dq, r.ddq], 0.0, atol=1e-15)
    assert r.phase == "approach"


def test_tips_reach_faces_at_t_grasp_with_zero_velocity_and_continuity():
    before, at = GEN.sample(TG - 1e-9), GEN.sample(TG)
    assert before.phase == "approach" and at.phase == "transport"
    np.testing.assert_allclose(at.tips, [[RIGHT_FACE, 0.8], [LEFT_FACE, 0.8]], atol=1e-15)
    np.testing.assert_allclose(before.tips, at.tips, atol=1e-12)  # position continuous
    np.testing.assert_allclose(at.tip_vel, 0.0, atol=1e-15)  # Eqs. 29-30 start at rest
    np.testing.assert_allclose(before.tip_vel, 0.0, atol=1e-12)  # approach arrives at rest
    np.testing.assert_allclose(before.tip_acc, 0.0, atol=1e-8)  # ... with zero acceleration
    np.testing.assert_allclose(before.q, at.q, atol=1e-9)
    np.testing.assert_allclose(before.dq, 0.0, atol=1e-9)
    # The load reference acceleration jumps at t_grasp from 0 to -2 a (p_i - p_f) = (-24, 16)
    # m/s^2 (paper).
    a = TASK.transport_rate
    np.testing.assert_allclose(
        at.load_acc, -2 * a * (TASK.load_initial - TASK.load_final), atol=1e-12
    )
    np.testing.assert_allclose(at.load_acc, [-24.0, 16.0], atol=1e-12)
    np.testing.assert_allclose(at.tip_acc, [[-24.0, 16.0], [-24.0, 16.0]], atol=1e-12)


def test_approach_comes_from_outside_each_face():
    ts = np.linspace(0.0, TG, 2001)
    x1 = np.array([GEN.sample(t).tips[0, 0] for t in ts])
    x2 = np.array([GEN.sample(t).tips[1, 0] for t in ts])
    assert x1[0] > RIGHT_FACE and x2[0] < LEFT_FACE  # home is outside (precondition of the claim)
    assert np.all(x1 >= RIGHT_FACE - 1e-12)
    assert np.all(x2 <= LEFT_FACE + 1e-12)
    assert abs(x1[-1] - RIGHT_FACE) < 1e-15 and abs(x2[-1] - LEFT_FACE) < 1e-15


@pytest.mark.parametrize("profile", ["quintic", "septic"])
def test_approach_profile_is_minimum_jerk_polynomial(profile):
    gen = TrajectoryGenerator(ROBOT, TASK, replace(PARAMS, approach_profile=profile))
    home, grasp = gen.home_tips, gen.grasp_tips
    for t in (0.3, 1.0, 1.7):
        tau = t / TG
        # independent closed forms of the profile
        s = (
            10 * tau**3 - 15 * tau**4 + 6 * tau**5
            if profile == "quintic"
            else 35 * tau**4 - 84 * tau**5 + 70 * tau**6 - 20 * tau**7
        )
        np.testing.assert_allclose(gen.sample(t).tips, home + s * (grasp - home), atol=1e-14)
        h = 1e-5
        fd_v = (gen.sample(t + h).tips - gen.sample(t - h).tips) / (2 * h)
        fd_a = (gen.sample(t + h).tip_vel - gen.sample(t - h).tip_vel) / (2 * h)
        np.testing.assert_allclose(gen.sample(t).tip_vel, fd_v, atol=1e-8)
        np.testing.assert_allclose(gen.sample(t).tip_acc, fd_a, atol=1e-7)


@pytest.mark.parametrize("t", [0.25, 0.9, 1.6, 2.05, 2.2, 2.4, 2.8, 3.5])
def test_joint_references_consistent_with_tips_and_finite_differences(t):
    # Central differences, h = 1e-5: truncation h^2/6 |q'''| with |q'''| < ~1e3 rad/s^3 -> < 2e-8;
    # rounding eps |q| / h ~ 1e-10. Tolerances 1e-6 rad/s and 1e-5 rad/s^2 leave room, not slack.
    h = 1e-5
    r, rp, rm = GEN.sample(t), GEN.sample(t + h), GEN.sample(t - h)
    for arm in (0, 1):
        j = slice(2 * arm, 2 * arm + 2)
        np.testing.assert_allclose(fk(ROBOT, arm, r.q[j]), r.tips[arm], atol=1e-12)
        np.testing.assert_allclose(
            jacobian(ROBOT, arm, r.q[j]) @ r.dq[j], r.tip_vel[arm], atol=1e-12
        )
    np.testing.assert_allclose(r.dq, (rp.q - rm.q) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(r.ddq, (rp.dq - rm.dq) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(
        r.ddq, (rp.q - 2 * r.q + rm.q) / h**2, atol=2e-3
    )  # rounding eps/h^2 ~ 1e-6 x |q|


def test_transport_tips_follow_eqs_29_30():
    for t in (2.0, 2.13, 2.5, 4.0):
        e = math.exp(-20.0 * (t - 2.0) ** 2)
        xm = -0.3 + (0.3 + 0.3) * e
        ym = 1.2 + (0.8 - 1.2) * e
        r = GEN.sample(t)
        np.testing.assert_allclose(r.load_pos, [xm, ym], atol=1e-15)
        np.testing.assert_allclose(r.tips, [[xm + 0.075, ym], [xm - 0.075, ym]], atol=1e-15)
        assert r.phase == "transport"


def test_sample_is_deterministic():
    other = TrajectoryGenerator(ROBOT, TASK, PARAMS)
    for t in (0.7, 2.3):
        a, b = GEN.sample(t), other.sample(t)
        for f in ("q", "dq", "ddq", "tau_ff", "tips"):
            assert np.array_equal(getattr(a, f), getattr(b, f))


def test_check_accepts_the_paper_task():
    rep = GEN.check()
    assert rep.times == 4001
    assert min(rep.min_singularity_margin) >= PARAMS.singularity_margin
    assert min(rep.min_workspace_margin) >= PARAMS.workspace_margin


def test_check_refuses_target_out_of_reach():
    task = replace(
        TASK, load_final=np.array([-0.3, 2.0])
    )  # arm 1 tip (-0.225, 2.0): 2.11 m from its base
    gen = TrajectoryGenerator(ROBOT, task, PARAMS)
    with pytest.raises(TrajectoryError) as ei:
        gen.check()
    e = ei.value
    assert e.kind == "workspace" and e.arm == 0
    assert TG < e.time < task.t_end
    # Independent: the refused point is the transport tip at that time, and its margin is 1.8 m -
    # |p - base|.
    np.testing.assert_allclose(e.point, gen.load_ref.position(e.time) + [0.075, 0.0], atol=1e-15)
    margin = 1.8 - math.hypot(e.point[0] - 0.45, e.point[1])
    assert e.margin == pytest.approx(margin, abs=1e-12) and margin < PARAMS.workspace_margin
    # the sample just before was acceptable: this is the first offending time
    prev = gen.load_ref.position(e.time - PARAMS.check_step) + [0.075, 0.0]
    assert 1.8 - math.hypot(prev[0] - 0.45, prev[1]) >= PARAMS.workspace_margin
    msg = str(e)
    assert (
        f"t = {e.time:.6g} s" in msg
        and f"({e.point[0]:.6g}, {e.point[1]:.6g}) m" in msg
        and f"{e.margin:.6g} m" in msg
    )


def test_check_refuses_target_near_singularity():
    # Arm 1 tip ends at (0.45, 0.06): 0.06 m above its base (inside the workspace margin test),
    # elbow nearly folded: cos q2 = (0.06^2 - 1.62)/1.62, |sin q2| = 0.0666 < 0.1.
    task = replace(TASK, load_final=np.array([0.375, 0.06]))
    gen = TrajectoryGenerator(ROBOT, task, PARAMS)
    with pytest.raises(TrajectoryError) as ei:
        gen.check()
    e = ei.value
    assert e.kind == "singularity" and e.arm == 0
    r = math.hypot(e.point[0] - 0.45, e.point[1])
    s = math.sqrt(1.0 - ((r * r - 1.62) / 1.62) ** 2)
    assert e.margin == pytest.approx(s, abs=1e-9) and s < 0.1
    assert f"t = {e.time:.6g} s" in str(e) and f"{e.margin:.6g}" in str(e)
    # with a smaller required margin the same task is accepted (the final margin is 0.0666)
    TrajectoryGenerator(ROBOT, task, replace(PARAMS, singularity_margin=0.05)).check()


def test_sample_refuses_unreachable_point():
    gen = TrajectoryGenerator(ROBOT, replace(TASK, load_final=np.array([-0.3, 2.0])), PARAMS)
    with pytest.raises(TrajectoryError, match=r"t = 4 s"):
        gen.sample(4.0)
