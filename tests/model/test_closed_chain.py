"""The rigid closed chain as a model (dualarm_model.closed_chain): what the grip controller's
command decoupling predicts with."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_fuzzy_control.grip_control import internal_torques
from dualarm_model.closed_chain import ClosedChainModel
from dualarm_msgs_util.robot import RobotParams, TaskParams
from held_plant import held_plant


@pytest.mark.parametrize(
    "load_pos,load_vel", [((0.3, 0.8), (0.0, 0.0)), ((0.0, 1.0), (-1.2, 0.9))]
)
def test_model_from_joint_states_gives_the_closed_chain_plants_forces(load_pos, load_vel):
    """From the joint state alone (the load's state recovered by forward kinematics), the model
    gives the forces the closed-chain plant reports for the same torques."""
    robot, task = RobotParams.default(), TaskParams.default()
    plant = held_plant(robot, task, load_pos, load_vel)
    model = ClosedChainModel(robot, task)
    s = plant.state
    px, py, vx, vy = model.load_state(s.q, s.dq)
    assert (px, py) == pytest.approx(load_pos, abs=1e-12)
    assert (vx, vy) == pytest.approx(load_vel, abs=1e-9)
    tau = np.array([40.0, -15.0, 25.0, 8.0])
    got = model.face_forces(s.q, s.dq, tau)
    ref = plant.interaction(tau, np.zeros(4))
    assert got == pytest.approx((ref.F1, ref.F2, ref.Fs1y, ref.Fs2y), abs=1e-7)


def test_at_rest_internal_torques_give_exactly_their_internal_wrench():
    """Independent of the dynamics: at rest (no Coriolis, no damping) the torques J^T h of an
    internal pair (f, s) hold the load still and cause the squeeze f and the shear s."""
    robot, task = RobotParams.default(), TaskParams.default()
    plant = held_plant(robot, task, (0.3, 0.8), (0.0, 0.0))
    model = ClosedChainModel(robot, task)
    q = plant.state.q
    for f, s in ((17.5, -4.25), (0.0, 3.0), (40.0, 0.0)):
        sq, sh = model.internal_wrench(q, np.zeros(4), internal_torques(robot, q, f, s))
        assert sq == pytest.approx(f, abs=1e-9) and sh == pytest.approx(s, abs=1e-9)


def test_forces_are_affine_in_the_torques_and_move_the_load_by_newton():
    """F(tau_a + tau_b) = F(tau_a) + F(tau_b) - F(0), and the net force on the load,
    (F2 - F1, Fs1y + Fs2y), changes by M times the change of its acceleration, which for a
    torque of the motion's direction is nonzero."""
    robot, task = RobotParams.default(), TaskParams.default()
    plant = held_plant(robot, task, (0.0, 1.0), (-1.2, 0.9))
    model = ClosedChainModel(robot, task)
    s = plant.state
    ta, tb = np.array([40.0, -15.0, 25.0, 8.0]), np.array([-3.0, 7.0, 1.0, -9.0])
    f = lambda t: np.array(model.face_forces(s.q, s.dq, t))  # noqa: E731
    assert f(ta + tb) == pytest.approx(f(ta) + f(tb) - f(np.zeros(4)), abs=1e-9)
    net = lambda F: np.array([F[1] - F[0], F[2] + F[3]])  # noqa: E731
    a0 = np.array(plant._solve(*plant._p, (0.0,) * 4)[0:2])
    a1 = np.array(plant._solve(*plant._p, tuple(ta))[0:2])
    assert net(f(ta)) - net(f(np.zeros(4))) == pytest.approx(robot.load_mass * (a1 - a0), abs=1e-9)
    assert np.linalg.norm(a1 - a0) > 1.0
