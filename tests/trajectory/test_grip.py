"""Grip feed-forward J_i^T h_i (closed-chain model)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_trajectory.grip import GripFeedForward, grip_squeeze, grip_torques
from dualarm_model.kinematics import jacobian
from dualarm_trajectory.params import TrajectoryParams
from dualarm_trajectory.reference import TrajectoryGenerator

ROBOT = RobotParams.default()
TASK = TaskParams.default()
PARAMS = TrajectoryParams.default()


def expected_min_grip(acc):
    """Independent: smaller normal force of Eqs. 10-13 at equality, paper values M = 1.5, g =
    9.81, mu = 0.4."""
    fs = 1.5 * acc[1] / 2.0
    return math.sqrt(fs**2 + (1.5 * 9.81 / 2.0) ** 2) / 0.4


@pytest.mark.parametrize("t", [2.0, 2.1, 2.25, 2.6, 4.0])
@pytest.mark.parametrize("factor", [1.0, 1.5])
def test_torques_realize_equal_opposite_tip_forces(t, factor):
    gen = TrajectoryGenerator(ROBOT, TASK, replace(PARAMS, grip_safety_factor=factor))
    r = gen.sample(t)
    f = factor * expected_min_grip(r.load_acc)
    assert r.squeeze == pytest.approx(f, rel=1e-12)
    h = []
    for arm in (0, 1):
        j = slice(2 * arm, 2 * arm + 2)
        J = jacobian(ROBOT, arm, r.q[j])
        h.append(
            np.linalg.solve(J.T, r.tau_ff[j])
        )  # solve back: the tip force these torques produce
    h1, h2 = h
    np.testing.assert_allclose(h1, [-f, 0.0], atol=1e-10)  # arm 1 pushes the right face towards -x
    np.testing.assert_allclose(h2, [f, 0.0], atol=1e-10)
    np.testing.assert_allclose(
        h1 + h2, 0.0, atol=1e-10
    )  # internal force only: no net force on the load
    # virtual work: tau . dq = sum h_i . (J_i dq_i) for any joint velocity
    dq = np.random.default_rng(3).normal(size=4)
    v = [jacobian(ROBOT, a, r.q[2 * a : 2 * a + 2]) @ dq[2 * a : 2 * a + 2] for a in (0, 1)]
    assert r.tau_ff @ dq == pytest.approx(h1 @ v[0] + h2 @ v[1], rel=1e-12, abs=1e-12)


def test_residual_squeeze_is_paper_value_and_min_of_F1_F2():
    # at rest (t = 4 s: exp(-80) negligible) the squeeze is Mg/(2 mu) = 18.39375 N, the paper's
    # residual force
    r = TrajectoryGenerator(ROBOT, TASK, PARAMS).sample(4.0)
    assert r.squeeze == pytest.approx(1.5 * 9.81 / (2 * 0.4), rel=1e-12)
    assert r.squeeze == pytest.approx(ROBOT.min_grip_force_N, rel=1e-12)
    # at t_grasp the law gives F1 = 71.19 N, F2 = 35.19 N (F2 - F1 = M x'' = -36 N); the squeeze
    # is the smaller
    acc = np.array([-24.0, 16.0])
    assert grip_squeeze(ROBOT, acc) == pytest.approx(expected_min_grip(acc), rel=1e-12)
    assert grip_squeeze(ROBOT, acc) == pytest.approx(35.19, abs=0.01)


def test_zero_before_grasp_and_when_disabled():
    gen = TrajectoryGenerator(ROBOT, TASK, PARAMS)
    for t in (0.0, 1.0, 1.999999):
        r = gen.sample(t)
        assert r.squeeze == 0.0 and np.all(r.tau_ff == 0.0)
    off = TrajectoryGenerator(ROBOT, TASK, replace(PARAMS, grip_feedforward_enabled=False))
    for t in (2.0, 2.3, 4.0):
        r = off.sample(t)
        assert r.squeeze == 0.0 and np.all(r.tau_ff == 0.0)
    ff = GripFeedForward(ROBOT, TASK, PARAMS)
    assert np.all(ff.torques(1.0, TASK.q0, [0.0, 0.0]) == 0.0)
    assert np.any(ff.torques(2.0, TASK.q0, [0.0, 0.0]) != 0.0)


def test_grip_torques_hand_case():
    # Arm 1 with the tip straight above the shoulder offset: q = (pi/2, 0) -> tip at (0.45, 1.8);
    # pushing with h_1 = (-f, 0) needs tau = J^T h = f * (y-lever of each joint) = (1.8 f, 0.9 f).
    f = 10.0
    tau = grip_torques(ROBOT, [math.pi / 2, 0.0, math.pi / 2, 0.0], f)
    np.testing.assert_allclose(tau, [1.8 * f, 0.9 * f, -1.8 * f, -0.9 * f], atol=1e-12)
