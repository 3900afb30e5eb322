"""The compiled core of the trajectory (numba): the reference of one time (approach profile, load
reference, IK, joint velocities and accelerations, grip feed-forward) as one kernel, the same one
:meth:`TrajectoryGenerator.sample` and the in-process engine's fused loop call. No rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dualarm_model.kernels import (
    JIT,
    L1,
    L2,
    R_D1,
    T_PIX,
    T_PIY,
    T_TG,
    arm_ik,
    min_grip,
    ref_acceleration,
    ref_position,
    ref_velocity,
)

#: Entries of :func:`traj_constants`: profile (0 quintic, 1 septic), home tips (4), grasp tips (4),
#: grip feed-forward enabled, safety factor.
TR_PROF, TR_HOME, TR_GRASP, TR_GRIP, TR_FACTOR = 0, 1, 5, 9, 10
#: Layout of traj_sample's output vector: q dq ddq tau_ff (4 each), load pos vel acc (2 each),
#: tips, tip velocities, tip accelerations (4 each, arm-major), squeeze, phase (0/1).
O_Q, O_DQ, O_DDQ, O_FF, O_LP, O_LV, O_LA, O_TIPS, O_TV, O_TA, O_SQ, O_PHASE, O_N = (
    0,
    4,
    8,
    12,
    16,
    18,
    20,
    22,
    26,
    30,
    34,
    35,
    36,
)


def traj_constants(gen) -> np.ndarray:
    p = gen.params
    prof = {"quintic": 0.0, "septic": 1.0}[p.approach_profile]
    return np.array(
        [
            prof,
            *gen.home_tips.reshape(-1),
            *gen.grasp_tips.reshape(-1),
            1.0 if gen.grip.enabled else 0.0,
            gen.grip.factor,
        ],
        dtype=float,
    )


@njit(**JIT)
def _profile(code, tau):
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    u = 1.0 - tau
    if code == 0:
        return (
            math.pow(tau, 3.0) * (10.0 - 15.0 * tau + 6.0 * tau * tau),
            30.0 * tau * tau * u * u,
            60.0 * tau * u * (1.0 - 2.0 * tau),
        )
    # math.pow, as CPython's ``**`` on floats (numba's ``**`` multiplies: other last bits)
    return (
        math.pow(tau, 4.0) * (35.0 - 84.0 * tau + 70.0 * tau * tau - 20.0 * math.pow(tau, 3.0)),
        140.0 * math.pow(tau, 3.0) * math.pow(u, 3.0),
        420.0 * tau * tau * u * u * (1.0 - 2.0 * tau),
    )


@njit(**JIT)
def _arm_joints(c, px, py, vx, vy, ax, ay, out, j):
    q1, q2, ok = arm_ik(c, px, py)
    if not ok:
        return False
    l1, l2 = c[L1], c[L2]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    a, b = -l1 * s1 - l2 * s12, -l2 * s12
    cc, d = l1 * c1 + l2 * c12, l2 * c12
    det = a * d - b * cc
    dq1, dq2 = (d * vx - b * vy) / det, (a * vy - cc * vx) / det
    w1, w12 = dq1, dq1 + dq2
    jd00, jd01 = -l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12
    jd10, jd11 = -l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12
    b0 = ax - jd00 * dq1 - jd01 * dq2
    b1 = ay - jd10 * dq1 - jd11 * dq2
    out[O_Q + j], out[O_Q + j + 1] = q1, q2
    out[O_DQ + j], out[O_DQ + j + 1] = dq1, dq2
    out[O_DDQ + j], out[O_DDQ + j + 1] = (d * b0 - b * b1) / det, (a * b1 - cc * b0) / det
    return True


@njit(**JIT)
def traj_sample(arms, tc, trc, t, out):
    """Reference at t (s) into out (O_N,). Returns the arm (0/1) whose target is out of reach, or
    -1."""
    tg = tc[T_TG]
    if t < tg:
        s, ds, dds = _profile(int(trc[TR_PROF]), t / tg)
        for i in range(4):
            dd = trc[TR_GRASP + i] - trc[TR_HOME + i]
            out[O_TIPS + i] = trc[TR_HOME + i] + s * dd
            out[O_TV + i] = (ds / tg) * dd
            out[O_TA + i] = (dds / (tg * tg)) * dd
        out[O_LP], out[O_LP + 1] = tc[T_PIX], tc[T_PIY]
        out[O_LV] = out[O_LV + 1] = out[O_LA] = out[O_LA + 1] = 0.0
        out[O_PHASE] = 0.0
    else:
        px, py = ref_position(tc, t)
        vx, vy = ref_velocity(tc, t)
        ax, ay = ref_acceleration(tc, t)
        half = 0.5 * tc[R_D1]
        out[O_TIPS], out[O_TIPS + 1], out[O_TIPS + 2], out[O_TIPS + 3] = (
            px + half,
            py + 0.0,
            px - half,
            py - 0.0,
        )
        out[O_TV], out[O_TV + 1], out[O_TV + 2], out[O_TV + 3] = vx, vy, vx, vy
        out[O_TA], out[O_TA + 1], out[O_TA + 2], out[O_TA + 3] = ax, ay, ax, ay
        out[O_LP], out[O_LP + 1], out[O_LV], out[O_LV + 1], out[O_LA], out[O_LA + 1] = (
            px,
            py,
            vx,
            vy,
            ax,
            ay,
        )
        out[O_PHASE] = 1.0
    for arm in range(2):
        i = O_TIPS + 2 * arm
        if not _arm_joints(
            arms[arm],
            out[i],
            out[i + 1],
            out[O_TV + 2 * arm],
            out[O_TV + 2 * arm + 1],
            out[O_TA + 2 * arm],
            out[O_TA + 2 * arm + 1],
            out,
            2 * arm,
        ):
            return arm
    f = 0.0
    if trc[TR_GRIP] != 0.0 and t >= tg:
        F1, F2, _, _ = min_grip(tc, out[O_LA], out[O_LA + 1])
        f = trc[TR_FACTOR] * (F1 if F1 <= F2 else F2)
    out[O_SQ] = f
    if f != 0.0:
        for arm in range(2):
            c = arms[arm]
            q1, q2 = out[O_Q + 2 * arm], out[O_Q + 2 * arm + 1]
            l1, l2 = c[L1], c[L2]
            s1, c1 = math.sin(q1), math.cos(q1)
            s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
            hx = -f if arm == 0 else f
            out[O_FF + 2 * arm] = (-l1 * s1 - l2 * s12) * hx + (l1 * c1 + l2 * c12) * 0.0
            out[O_FF + 2 * arm + 1] = (-l2 * s12) * hx + (l2 * c12) * 0.0
    else:
        for i in range(4):
            out[O_FF + i] = 0.0
    return -1


@njit(**JIT)
def traj_batch(arms, tc, trc, ts, out):
    """traj_sample at every time of ts into out (len(ts), O_N); returns the first failing index,
    or -1."""
    for i in range(ts.size):
        if traj_sample(arms, tc, trc, ts[i], out[i]) >= 0:
            return i
    return -1
