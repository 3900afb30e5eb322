"""Two-link arm dynamics (dualarm_sim.dynamics) against an independent Lagrangian derivation
(sympy)
and against the paper's Eqs. 3-6 written out term by term."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from dualarm_msgs_util.robot import RobotParams
from dualarm_sim.dynamics import (
    ArmModel,
    bias,
    damping,
    forward_dynamics,
    kinetic_energy,
    mass_matrix,
)
from dualarm_model.kinematics import fk, ik, jacobian, jacobian_dot


def _uneven_robot() -> RobotParams:
    """Different values on every link, so that an index mix-up cannot cancel out."""
    r = RobotParams.default()
    return replace(
        r,
        m=np.array([2.0, 1.3, 2.4, 0.9]),
        inertia=np.array([0.135, 0.08, 0.2, 0.05]),
        L=np.array([0.9, 0.7, 0.8, 1.0]),
        a=np.array([0.36, 0.3, 0.41, 0.45]),
        b=np.array([90.0, 40.0, 70.0, 15.0]),
    )


ROBOTS = {"paper": RobotParams.default(), "uneven": _uneven_robot()}


def _lagrangian_model(robot: RobotParams, arm: int):
    """ddq(q, dq, tau, phi) from T = sum 1/2 m |v_c|^2 + 1/2 I w^2, Lagrange's equations, the
    generalized force of a tip force from virtual work, and -B dq. Derived here from the
    geometry."""
    i, j = 2 * arm, 2 * arm + 1
    q1, q2, w1, w2 = sp.symbols("q1 q2 w1 w2", real=True)
    t = sp.symbols("t")
    Q1, Q2 = sp.Function("Q1")(t), sp.Function("Q2")(t)
    L1 = sp.Float(robot.L[i])
    L2 = sp.Float(robot.L[j])
    a1, a2 = sp.Float(robot.a[i]), sp.Float(robot.a[j])
    m1, m2 = sp.Float(robot.m[i]), sp.Float(robot.m[j])
    I1, I2 = sp.Float(robot.inertia[i]), sp.Float(robot.inertia[j])
    bx, by = (sp.Float(v) for v in robot.base(arm))
    c1 = sp.Matrix([bx + a1 * sp.cos(Q1), by + a1 * sp.sin(Q1)])
    c2 = sp.Matrix(
        [bx + L1 * sp.cos(Q1) + a2 * sp.cos(Q1 + Q2), by + L1 * sp.sin(Q1) + a2 * sp.sin(Q1 + Q2)]
    )
    v1, v2 = c1.diff(t), c2.diff(t)
    T = (
        (m1 * v1.dot(v1) + m2 * v2.dot(v2)) / 2
        + I1 * Q1.diff(t) ** 2 / 2
        + I2 * (Q1.diff(t) + Q2.diff(t)) ** 2 / 2
    )
    eqs = []
    for Qk in (Q1, Q2):
        eqs.append(sp.diff(T.diff(Qk.diff(t)), t) - T.diff(Qk))
    dd = sp.symbols("dd1 dd2")
    subs = {Q1.diff(t, 2): dd[0], Q2.diff(t, 2): dd[1]}
    subs2 = {Q1.diff(t): w1, Q2.diff(t): w2}
    subs3 = {Q1: q1, Q2: q2}
    lhs = [sp.expand(e.subs(subs).subs(subs2).subs(subs3)) for e in eqs]
    Msym = sp.Matrix([[lhs[r].coeff(dd[c]) for c in range(2)] for r in range(2)])
    Csym = sp.Matrix([lhs[r].subs({dd[0]: 0, dd[1]: 0}) for r in range(2)])
    # tip force phi: generalized force = (d tip / d q)^T phi, the tip from the geometry
    tip = sp.Matrix(
        [bx + L1 * sp.cos(q1) + L2 * sp.cos(q1 + q2), by + L1 * sp.sin(q1) + L2 * sp.sin(q1 + q2)]
    )
    Jsym = tip.jacobian([q1, q2])
    fM = sp.lambdify((q1, q2), Msym, "numpy")
    fC = sp.lambdify((q1, q2, w1, w2), Csym, "numpy")
    fJ = sp.lambdify((q1, q2), Jsym, "numpy")
    bvec = np.array(robot.b[i : j + 1], dtype=float)

    def ddq(q, dq, tau, phi):
        M = np.array(fM(*q), dtype=float)
        C = np.array(fC(*q, *dq), dtype=float).ravel()
        J = np.array(fJ(*q), dtype=float)
        return np.linalg.solve(M, tau + J.T @ phi - C - bvec * dq), M, C

    return ddq


@pytest.fixture(scope="module")
def lagrange():
    return {
        (name, arm): _lagrangian_model(robot, arm)
        for name, robot in ROBOTS.items()
        for arm in (0, 1)
    }


@pytest.mark.parametrize("name", list(ROBOTS))
@pytest.mark.parametrize("arm", [0, 1])
def test_free_arm_matches_lagrangian_derivation(lagrange, name, arm):
    robot = ROBOTS[name]
    model = ArmModel(robot, arm)
    ref = lagrange[(name, arm)]
    rng = np.random.default_rng(7 + arm)
    for _ in range(25):
        q = rng.uniform(-math.pi, math.pi, 2)
        dq = rng.uniform(-5.0, 5.0, 2)
        tau = rng.uniform(-500.0, 500.0, 2)
        phi = rng.uniform(-100.0, 100.0, 2)
        dd_ref, M_ref, C_ref = ref(q, dq, tau, phi)
        np.testing.assert_allclose(mass_matrix(robot, arm, q), M_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(bias(robot, arm, q, dq), C_ref, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(
            forward_dynamics(robot, arm, q, dq, tau, phi), dd_ref, rtol=1e-10, atol=1e-9
        )
        np.testing.assert_allclose(model.accel(*q, *dq, *tau, *phi), dd_ref, rtol=1e-10, atol=1e-9)
        # free arm (F = 0)
        np.testing.assert_allclose(
            model.accel(*q, *dq, *tau, 0.0, 0.0),
            ref(q, dq, tau, np.zeros(2))[0],
            rtol=1e-10,
            atol=1e-9,
        )
        assert kinetic_energy(robot, arm, q, dq) == pytest.approx(0.5 * dq @ M_ref @ dq, rel=1e-12)


def test_paper_A_coefficients():
    A = RobotParams.default().A(0)
    assert A == pytest.approx((2.0142, 0.3942, 0.648), abs=1e-12)
    assert RobotParams.default().A(1) == A


def test_paper_equations_3_to_6_term_by_term():
    """ddq from forward_dynamics with phi_1 = (F1, -Fs1y), phi_2 = (-F2, -Fs2y) satisfies Eqs. 3-6
    as
    printed in the paper (residual ~ rounding)."""
    robot = RobotParams.default()
    A1, A2, A3 = robot.A(0)
    A4, A5, A6 = robot.A(1)
    L1, L2, L3, L4 = robot.L
    b1, b2, b3, b4 = robot.b
    rng = np.random.default_rng(3)
    for _ in range(20):
        a1, a2, a3, a4 = rng.uniform(-3, 3, 4)
        w1, w2, w3, w4 = rng.uniform(-4, 4, 4)
        u1, u2, u3, u4, Te, Td1, Td2, Td3, Td4 = rng.uniform(-300, 300, 9)
        F1, F2, Fs1y, Fs2y = rng.uniform(-80, 80, 4)
        d1, d2 = forward_dynamics(
            robot, 0, (a1, a2), (w1, w2), (u1 + Te + Td1, u2 + Td2), (F1, -Fs1y)
        )
        d3, d4 = forward_dynamics(robot, 1, (a3, a4), (w3, w4), (u3 + Td3, u4 + Td4), (-F2, -Fs2y))
        eq3 = (
            d1 * (A1 + A2 + 2 * A3 * math.cos(a2))
            + d2 * (A2 + A3 * math.cos(a2))
            - A3 * math.sin(a2) * (w2**2 + 2 * w1 * w2)
            + b1 * w1
            - (
                u1
                - F1 * (L1 * math.sin(a1) + L2 * math.sin(a1 + a2))
                - Fs1y * (L1 * math.cos(a1) + L2 * math.cos(a1 + a2))
                + Te
                + Td1
            )
        )
        eq4 = (
            A2 * d2
            + d1 * (A2 + A3 * math.cos(a2))
            + A3 * w1**2 * math.sin(a2)
            + b2 * w2
            - (u2 - F1 * L2 * math.sin(a1 + a2) - Fs1y * L2 * math.cos(a1 + a2) + Td2)
        )
        eq5 = (
            d3 * (A4 + A5 + 2 * A6 * math.cos(a4))
            + d4 * (A5 + A6 * math.cos(a4))
            - A6 * math.sin(a4) * (w4**2 + 2 * w3 * w4)
            + b3 * w3
            - (
                u3
                + F2 * (L3 * math.sin(a3) + L4 * math.sin(a3 + a4))
                - Fs2y * (L3 * math.cos(a3) + L4 * math.cos(a3 + a4))
                + Td3
            )
        )
        eq6 = (
            A5 * d4
            + d3 * (A5 + A6 * math.cos(a4))
            + A6 * w3**2 * math.sin(a4)
            + b4 * w4
            - (u4 + F2 * L4 * math.sin(a3 + a4) - Fs2y * L4 * math.cos(a3 + a4) + Td4)
        )
        assert max(abs(eq3), abs(eq4), abs(eq5), abs(eq6)) < 1e-10


def test_damping_matrix():
    robot = _uneven_robot()
    np.testing.assert_array_equal(damping(robot, 0), np.diag([90.0, 40.0]))
    np.testing.assert_array_equal(damping(robot, 1), np.diag([70.0, 15.0]))


@pytest.mark.parametrize("arm", [0, 1])
def test_scalar_ik_matches_kinematics(arm):
    robot = RobotParams.default()
    model = ArmModel(robot, arm)
    rng = np.random.default_rng(11)
    for _ in range(200):
        r = rng.uniform(0.05, 1.79)
        th = rng.uniform(-math.pi, math.pi)
        p = robot.base(arm) + r * np.array([math.cos(th), math.sin(th)])
        q = np.array(model.ik(*p))
        np.testing.assert_array_equal(q, ik(robot, arm, p))
        np.testing.assert_allclose(fk(robot, arm, q), p, atol=1e-12)


@pytest.mark.parametrize("arm", [0, 1])
def test_constrained_terms(arm):
    """dq = J^-1 v, Lambda = J^-T M J^-1 and h = Lambda Jdot dq + J^-T (tau - C - B dq) from numpy
    pieces."""
    robot = _uneven_robot()
    model = ArmModel(robot, arm)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = np.array([rng.uniform(-3, 3), rng.choice([-1, 1]) * rng.uniform(0.3, 2.8)])
        v = rng.uniform(-2, 2, 2)
        tau = rng.uniform(-300, 300, 2)
        w1, w2, l11, l12, l22, h1, h2 = model.constrained_terms(*q, *v, *tau)
        J = jacobian(robot, arm, q)
        K = np.linalg.inv(J)
        dq = K @ v
        Lam = K.T @ mass_matrix(robot, arm, q) @ K
        h = Lam @ jacobian_dot(robot, arm, q, dq) @ dq + K.T @ (
            tau - bias(robot, arm, q, dq) - damping(robot, arm) @ dq
        )
        np.testing.assert_allclose([w1, w2], dq, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose([[l11, l12], [l12, l22]], Lam, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose([h1, h2], h, rtol=1e-10, atol=1e-8)
