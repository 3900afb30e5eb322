"""The compiled core of the robot's model (numba): arm kinematics, the load reference, the
minimum-grip law and the rigid closed chain's reduced dynamics (``cc_solve``: what the
closed-chain plant integrates and the grip controller predicts its internal wrench with) as scalar
kernels. No rclpy.

Every kernel repeats the operation order of its readable reference (``kinematics.py``,
``load_reference.py``, ``dualarm_sim.dynamics``) and uses the same C math library (sin, cos, exp,
atan2, acos, pow), so it gives the reference's results; tests check both, bit for bit where the
reference is scalar. The plant, the trajectory, the nodes and the in-process engine's fused loop
all call these kernels: a lockstep ROS run and the in-process engine agree to the last bit.

Why numba (docs/architecture.md, "The compiled core"): the plant's RK4 and the fuzzy inference are
many small scalar operations per control step, where Python spends its time on interpretation, not
arithmetic; numba compiles the same scalar code with IEEE semantics (no fast-math, no
contraction into FMA), caches the machine code next to the source (``cache=True``), and needs no
compiler on the user's machine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kinematics import ELBOW_SIGN, SHOULDER_CENTRE


_TWO_PI = 2.0 * math.pi
#: numba options of every kernel: machine code cached on disk, the GIL released (Dask threads).
JIT = dict(cache=True, nogil=True)

#: Columns of :func:`arm_constants` (one row per arm).
A1, A2, A3, L1, L2, B1, B2, BX, BY, ELBOW, CENTRE = range(11)


def arm_constants(robot) -> np.ndarray:
    """(2, 11) float array, row = arm: A1 A2 A3 (kg m^2), L1 L2 (m), b1 b2 (N m s/rad), base x y
    (m), elbow sign, shoulder centre (rad)."""
    out = np.empty((2, 11))
    for arm in (0, 1):
        a1, a2, a3 = robot.A(arm)
        base = robot.base(arm)
        out[arm] = (
            a1,
            a2,
            a3,
            float(robot.L[2 * arm]),
            float(robot.L[2 * arm + 1]),
            float(robot.b[2 * arm]),
            float(robot.b[2 * arm + 1]),
            float(base[0]),
            float(base[1]),
            ELBOW_SIGN[arm],
            SHOULDER_CENTRE[arm],
        )
    return out


@njit(**JIT)
def py_remainder(x, y):
    """math.remainder (CPython's algorithm, exact) for finite x, y > 0."""
    absx = abs(x)
    absy = abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit(**JIT)
def arm_ik(c, x, y):
    """(q1, q2, ok): ok False when out of reach (q undefined)."""
    l1, l2 = c[L1], c[L2]
    rx, ry = x - c[BX], y - c[BY]
    c2 = (rx * rx + ry * ry - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        return math.nan, math.nan, False
    q2 = c[ELBOW] * math.acos(c2)
    q1 = math.atan2(ry, rx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    centre = c[CENTRE]
    q1 = centre + py_remainder(q1 - centre, _TWO_PI)
    if q1 <= centre - math.pi:
        q1 += _TWO_PI
    return q1, q2, True


@njit(**JIT)
def arm_fk(c, q1, q2):
    q12 = q1 + q2
    return (
        c[BX] + c[L1] * math.cos(q1) + c[L2] * math.cos(q12),
        c[BY] + c[L1] * math.sin(q1) + c[L2] * math.sin(q12),
    )


# ---------------------------------------------------------------- load reference, grip law
#: Entries of :func:`task_constants`.
T_DT, T_TG, T_PIX, T_PIY, T_PFX, T_PFY, T_A, R_M, R_G, R_MU, R_D1 = range(11)


def task_constants(robot, task) -> np.ndarray:
    """(11,) float array: dt (s), t_grasp (s), load initial x y, final x y (m), transport rate a
    (1/s^2), load mass M (kg), g (m/s^2), mu, load width d1 (m)."""
    return np.array(
        [
            task.dt,
            task.t_grasp,
            task.load_initial[0],
            task.load_initial[1],
            task.load_final[0],
            task.load_final[1],
            task.transport_rate,
            robot.load_mass,
            robot.g,
            robot.mu,
            robot.d1,
        ],
        dtype=float,
    )


@njit(**JIT)
def ref_position(tc, t):
    if t < tc[T_TG]:
        return tc[T_PIX], tc[T_PIY]
    s = t - tc[T_TG]
    e = math.exp(-tc[T_A] * s * s)
    return tc[T_PFX] + (tc[T_PIX] - tc[T_PFX]) * e, tc[T_PFY] + (tc[T_PIY] - tc[T_PFY]) * e


@njit(**JIT)
def ref_velocity(tc, t):
    if t < tc[T_TG]:
        return 0.0, 0.0
    s = t - tc[T_TG]
    f = -2.0 * tc[T_A] * s
    e = math.exp(-tc[T_A] * s * s)
    return (tc[T_PIX] - tc[T_PFX]) * f * e, (tc[T_PIY] - tc[T_PFY]) * f * e


@njit(**JIT)
def ref_acceleration(tc, t):
    if t < tc[T_TG]:
        return 0.0, 0.0
    s = t - tc[T_TG]
    a = tc[T_A]
    f = 4.0 * a * a * s * s - 2.0 * a
    e = math.exp(-a * s * s)
    return (tc[T_PIX] - tc[T_PFX]) * f * e, (tc[T_PIY] - tc[T_PFY]) * f * e


@njit(**JIT)
def min_grip(tc, accx, accy):
    M, g, mu = tc[R_M], tc[R_G], tc[R_MU]
    fs = 0.5 * M * accy
    hm = 0.5 * M * g
    f_min = math.sqrt(fs * fs + hm * hm) / mu
    dx = M * accx
    if dx >= 0.0:
        return f_min, f_min + dx, fs, fs
    return f_min - dx, f_min, fs, fs


# ---------------------------------------------------------------- the rigid closed chain
# The reduced dynamics of the two arms with their tips rigidly on a translating load (MODEL-NOTES
# item 2): the closed-chain plant integrates it, the grip controller predicts from it the internal
# wrench of the joint controllers' commands.
@njit(**JIT)
def arm_constrained_terms(c, q1, q2, vx, vy, t1, t2):
    l1, l2, a2, a3 = c[L1], c[L2], c[A2], c[A3]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    s2, c2 = math.sin(q2), math.cos(q2)
    j11, j12 = -l1 * s1 - l2 * s12, -l2 * s12
    j21, j22 = l1 * c1 + l2 * c12, l2 * c12
    det = j11 * j22 - j12 * j21
    k11, k12, k21, k22 = j22 / det, -j12 / det, -j21 / det, j11 / det
    w1 = k11 * vx + k12 * vy
    w2 = k21 * vx + k22 * vy
    w12 = w1 + w2
    ax = -l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12
    ay = -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12
    m11 = c[A1] + a2 + 2.0 * a3 * c2
    m12 = a2 + a3 * c2
    mk11 = m11 * k11 + m12 * k21
    mk12 = m11 * k12 + m12 * k22
    mk21 = m12 * k11 + a2 * k21
    mk22 = m12 * k12 + a2 * k22
    l11 = k11 * mk11 + k21 * mk21
    l12 = k11 * mk12 + k21 * mk22
    l22 = k12 * mk12 + k22 * mk22
    r1 = t1 + a3 * s2 * (w2 * w2 + 2.0 * w1 * w2) - c[B1] * w1
    r2 = t2 - a3 * s2 * w1 * w1 - c[B2] * w2
    h1 = l11 * ax + l12 * ay + k11 * r1 + k21 * r2
    h2 = l12 * ax + l22 * ay + k12 * r1 + k22 * r2
    return w1, w2, l11, l12, l22, h1, h2


@njit(**JIT)
def cc_solve(arms, tc, px, py, vx, vy, tau, qw, forces):
    """Load accelerations (ax, ay, ok) m/s^2; q, dq into qw (8,); (F1, F2, Fs1y, Fs2y) N into
    forces (4,). ok is False when a face is out of reach."""
    half = 0.5 * tc[R_D1]
    q1, q2, ok1 = arm_ik(arms[0], px + half, py)
    q3, q4, ok2 = arm_ik(arms[1], px - half, py)
    if not (ok1 and ok2):
        return math.nan, math.nan, False
    w1, w2, la11, la12, la22, ha1, ha2 = arm_constrained_terms(
        arms[0], q1, q2, vx, vy, tau[0], tau[1]
    )
    w3, w4, lb11, lb12, lb22, hb1, hb2 = arm_constrained_terms(
        arms[1], q3, q4, vx, vy, tau[2], tau[3]
    )
    M = tc[R_M]
    m11, m12, m22 = M + la11 + lb11, la12 + lb12, M + la22 + lb22
    r1, r2 = ha1 + hb1, ha2 + hb2
    det = m11 * m22 - m12 * m12
    ax = (m22 * r1 - m12 * r2) / det
    ay = (m11 * r2 - m12 * r1) / det
    p1x, p1y = la11 * ax + la12 * ay - ha1, la12 * ax + la22 * ay - ha2
    p2x, p2y = lb11 * ax + lb12 * ay - hb1, lb12 * ax + lb22 * ay - hb2
    qw[0], qw[1], qw[2], qw[3] = q1, q2, q3, q4
    qw[4], qw[5], qw[6], qw[7] = w1, w2, w3, w4
    forces[0], forces[1], forces[2], forces[3] = p1x, -p2x, -p1y, -p2y
    return ax, ay, True
