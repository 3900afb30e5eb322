"""Kinematics of both arms (Eqs. 8-9): FK/IK round trips on both elbow branches, Jacobians against
finite differences, refusal of unreachable points."""

import math

import numpy as np
import pytest

from dualarm_msgs_util.robot import ROBOT_SCHEMA, RobotParams, TaskParams
from dualarm_model.kinematics import (
    ELBOW_SIGN,
    WorkspaceError,
    elbow_position,
    fk,
    ik,
    jacobian,
    jacobian_dot,
    singularity_margin,
)

ROBOT = RobotParams.default()


def robot_with_links(L):
    v = {s.name: s.default for s in ROBOT_SCHEMA}
    v["link_length_m"] = list(L)
    return RobotParams.from_values(v)


def fk_complex(robot, arm, q):
    """Independent FK: sum of link phasors in the complex plane."""
    b = robot.base(arm)
    z = (
        complex(b[0], b[1])
        + robot.L[2 * arm] * np.exp(1j * q[0])
        + robot.L[2 * arm + 1] * np.exp(1j * (q[0] + q[1]))
    )
    return np.array([z.real, z.imag])


@pytest.mark.parametrize("robot", [ROBOT, robot_with_links([0.9, 0.6, 0.7, 0.95])])
@pytest.mark.parametrize("arm", [0, 1])
def test_fk_ik_round_trip_random_points(robot, arm):
    rng = np.random.default_rng(1 + arm)
    L1, L2 = robot.L[2 * arm], robot.L[2 * arm + 1]
    rmin, rmax = abs(L1 - L2), L1 + L2
    b = robot.base(arm)
    for _ in range(500):
        r = rng.uniform(rmin + 1e-3, rmax - 1e-3)
        phi = rng.uniform(-math.pi, math.pi)
        p = b + r * np.array([math.cos(phi), math.sin(phi)])
        q = ik(robot, arm, p)
        np.testing.assert_allclose(fk(robot, arm, q), p, atol=1e-12)
        np.testing.assert_allclose(fk_complex(robot, arm, q), p, atol=1e-12)
        assert ELBOW_SIGN[arm] * q[1] > 0.0  # the arm's elbow branch
        if arm == 0:
            assert -math.pi < q[0] <= math.pi
        else:
            assert 0.0 < q[0] <= 2.0 * math.pi


@pytest.mark.parametrize("arm", [0, 1])
def test_ik_fk_round_trip_random_angles(arm):
    rng = np.random.default_rng(10 + arm)
    for _ in range(500):
        q2 = ELBOW_SIGN[arm] * rng.uniform(0.02, math.pi - 0.02)
        q1 = rng.uniform(-math.pi + 1e-6, math.pi) + (math.pi if arm == 1 else 0.0)
        q = ik(ROBOT, arm, fk(ROBOT, arm, [q1, q2]))
        np.testing.assert_allclose(q, [q1, q2], atol=1e-9)


def test_home_pose_and_paper_eqs_8_9():
    task = TaskParams.default()
    q0 = task.q0
    for arm in (0, 1):
        np.testing.assert_allclose(
            ik(ROBOT, arm, fk(ROBOT, arm, q0[2 * arm : 2 * arm + 2])),
            q0[2 * arm : 2 * arm + 2],
            atol=1e-12,
        )
    # Eqs. 8-9: x_M from either arm (tip1 - d1/2 = tip2 + d1/2), y_M equal, for a pose that holds
    # the load.
    p = np.array([0.1, 1.0])
    q1, q2 = ik(ROBOT, 0, p + [ROBOT.d1 / 2, 0]), ik(ROBOT, 1, p - [ROBOT.d1 / 2, 0])
    L = ROBOT.L
    xm1 = ROBOT.d2 / 2 + L[0] * math.cos(q1[0]) + L[1] * math.cos(q1[0] + q1[1]) - ROBOT.d1 / 2
    xm2 = -ROBOT.d2 / 2 + L[2] * math.cos(q2[0]) + L[3] * math.cos(q2[0] + q2[1]) + ROBOT.d1 / 2
    ym1 = L[0] * math.sin(q1[0]) + L[1] * math.sin(q1[0] + q1[1])
    ym2 = L[2] * math.sin(q2[0]) + L[3] * math.sin(q2[0] + q2[1])
    np.testing.assert_allclose([xm1, xm2, ym1, ym2], [p[0], p[0], p[1], p[1]], atol=1e-12)
    # Mirror symmetry of the home pose about x = 0.
    t1, t2 = fk(ROBOT, 0, q0[:2]), fk(ROBOT, 1, q0[2:])
    np.testing.assert_allclose(t1, [-t2[0], t2[1]], atol=1e-15)
    np.testing.assert_allclose(
        elbow_position(ROBOT, 0, q0[:2]), ROBOT.base(0) + [0.9, 0.0], atol=1e-15
    )
    assert singularity_margin(ROBOT, 0, q0[:2]) == pytest.approx(math.sin(0.1 * math.pi))


@pytest.mark.parametrize("arm", [0, 1])
def test_jacobian_matches_finite_differences(arm):
    # Central differences, h = 1e-6: truncation ~ h^2 L / 6 ~ 1e-13, rounding ~ eps * 1 m / h ~
    # 1e-10.
    rng = np.random.default_rng(20 + arm)
    h = 1e-6
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 2)
        J = jacobian(ROBOT, arm, q)
        Jfd = np.column_stack(
            [(fk(ROBOT, arm, q + h * e) - fk(ROBOT, arm, q - h * e)) / (2 * h) for e in np.eye(2)]
        )
        np.testing.assert_allclose(J, Jfd, atol=1e-8)


@pytest.mark.parametrize("arm", [0, 1])
def test_jacobian_dot_matches_finite_differences(arm):
    # d/dt J(q + t dq) at t = 0, central differences h = 1e-6: error ~ h^2 |dq|^3 L ~ 1e-11,
    # rounding ~ 1e-10 |dq|.
    rng = np.random.default_rng(30 + arm)
    h = 1e-6
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 2)
        dq = rng.uniform(-3.0, 3.0, 2)
        Jd = jacobian_dot(ROBOT, arm, q, dq)
        Jfd = (jacobian(ROBOT, arm, q + h * dq) - jacobian(ROBOT, arm, q - h * dq)) / (2 * h)
        np.testing.assert_allclose(Jd, Jfd, atol=1e-8)


def test_ik_refuses_unreachable_points():
    for arm in (0, 1):
        b = ROBOT.base(arm)
        with pytest.raises(WorkspaceError, match=r"reach is \[0, 1.8\] m"):
            ik(ROBOT, arm, b + [0.0, 1.8 + 1e-9])
        ik(ROBOT, arm, b + [0.0, 1.8 - 1e-9])  # just inside: fine
    short = robot_with_links([0.9, 0.6, 0.9, 0.6])  # annulus [0.3, 1.5] m
    with pytest.raises(WorkspaceError, match="arm 1"):
        ik(short, 0, short.base(0) + [0.2, 0.0])
    with pytest.raises(WorkspaceError, match="arm 2"):
        ik(short, 1, short.base(1) + [0.0, 1.6])
