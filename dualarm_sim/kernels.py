"""The compiled core of the simulator (numba): the arm dynamics, the plant's RK4 integration for
every interaction model (the closed chain's reduced dynamics themselves are the robot model's,
``dualarm_model.kernels.cc_solve``), the friction margin, and the disturbance (torque noise and
the elastic element). No rclpy.

Kernels repeat the operation order of the readable code they replace (``dynamics.ArmModel``, the
plant's former pure-Python RK4, ``disturbances``); :class:`~dualarm_sim.plant.Plant` and
:class:`~dualarm_sim.disturbances.DisturbanceGenerator` call them one step at a time (the nodes),
the in-process engine's fused loop calls the same kernels for the whole run. Why numba: see
``dualarm_model.kernels``.

The noise of step k is ``std * numpy.random.default_rng([seed, k]).standard_normal(4)``; building a
Generator costs ~10 us, a third of a whole control step, so :func:`noise_into` re-implements the
same chain -- numpy's SeedSequence (hash mixing of the entropy words), PCG64 (128-bit LCG, XSL-RR
output) and the ziggurat of ``random_standard_normal`` with numpy's own tables (as numba ships
them) -- and gives the same bits (tests compare many (seed, k) pairs with numpy).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.np.random._constants import (
    fi_double,
    ki_double,
    wi_double,
    ziggurat_nor_inv_r,
    ziggurat_nor_r,
)

from dualarm_model.kernels import (
    A1,
    A2,
    A3,
    B1,
    B2,
    JIT,
    L1,
    L2,
    R_G,
    R_M,
    cc_solve,
    min_grip,
    ref_acceleration,
)


@njit(**JIT)
def arm_accel(c, q1, q2, w1, w2, t1, t2, fx, fy):
    l1, l2, a2, a3 = c[L1], c[L2], c[A2], c[A3]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    s2, c2 = math.sin(q2), math.cos(q2)
    g1 = (-l1 * s1 - l2 * s12) * fx + (l1 * c1 + l2 * c12) * fy
    g2 = -l2 * s12 * fx + l2 * c12 * fy
    r1 = t1 + g1 + a3 * s2 * (w2 * w2 + 2.0 * w1 * w2) - c[B1] * w1
    r2 = t2 + g2 - a3 * s2 * w1 * w1 - c[B2] * w2
    m11 = c[A1] + a2 + 2.0 * a3 * c2
    m12 = a2 + a3 * c2
    det = m11 * a2 - m12 * m12
    return (a2 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


# ---------------------------------------------------------------- free arms
@njit(**JIT)
def _free_f(arms, x, tau, out):
    dd1, dd2 = arm_accel(arms[0], x[0], x[1], x[4], x[5], tau[0], tau[1], 0.0, 0.0)
    dd3, dd4 = arm_accel(arms[1], x[2], x[3], x[6], x[7], tau[2], tau[3], 0.0, 0.0)
    out[0], out[1], out[2], out[3] = x[4], x[5], x[6], x[7]
    out[4], out[5], out[6], out[7] = dd1, dd2, dd3, dd4


@njit(**JIT)
def free_integrate(arms, x, tau, h, substeps):
    """x (8,) in place: substeps RK4 steps of h s with torques tau (4,) held."""
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    y = np.empty(8)
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        _free_f(arms, x, tau, k1)
        for i in range(8):
            y[i] = x[i] + h2 * k1[i]
        _free_f(arms, y, tau, k2)
        for i in range(8):
            y[i] = x[i] + h2 * k2[i]
        _free_f(arms, y, tau, k3)
        for i in range(8):
            y[i] = x[i] + h * k3[i]
        _free_f(arms, y, tau, k4)
        for i in range(8):
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


# ---------------------------------------------------------------- paper model
@njit(**JIT)
def _paper_f(arms, x, tau, phi, out):
    dd1, dd2 = arm_accel(arms[0], x[0], x[1], x[4], x[5], tau[0], tau[1], phi[0], phi[1])
    dd3, dd4 = arm_accel(arms[1], x[2], x[3], x[6], x[7], tau[2], tau[3], phi[2], phi[3])
    out[0], out[1], out[2], out[3] = x[4], x[5], x[6], x[7]
    out[4], out[5], out[6], out[7] = dd1, dd2, dd3, dd4


@njit(**JIT)
def _paper_phi(tc, t, phi):
    ax, ay = ref_acceleration(tc, t)
    F1, F2, Fs1y, Fs2y = min_grip(tc, ax, ay)
    phi[0], phi[1], phi[2], phi[3] = F1, -Fs1y, -F2, -Fs2y


@njit(**JIT)
def _stage_row(tc, t, x, st, i):
    """Stage i of the paper model's RK4 for the tip wrench: (F1, F2, Fs1y, Fs2y) of the grip law at
    t, and the link-2 directions q11 + q12, q21 + q22 of the stage's state x."""
    ax, ay = ref_acceleration(tc, t)
    F1, F2, Fs1y, Fs2y = min_grip(tc, ax, ay)
    st[i, 0], st[i, 1], st[i, 2], st[i, 3] = F1, F2, Fs1y, Fs2y
    st[i, 4], st[i, 5] = x[0] + x[1], x[2] + x[3]


@njit(**JIT)
def add_stage_wrench(wr, st, h, dt, half_mg):
    """Add h/6 (p1 + 2 p2 + 2 p3 + p4) / dt of the RK4 stage forces st (4, 6) to the tip wrench
    wr (2, 6) (``Plant._add_stage_wrench``'s arithmetic: forces in each tip's sensor frame)."""
    w = h / (6.0 * dt)
    f0x = 0.0
    f0y = 0.0
    f1x = 0.0
    f1y = 0.0
    for i in range(4):
        c = 1.0 if i == 0 or i == 3 else 2.0
        F1, F2, Fs1y, Fs2y, th1, th2 = st[i, 0], st[i, 1], st[i, 2], st[i, 3], st[i, 4], st[i, 5]
        c1, s1, c2, s2 = math.cos(th1), math.sin(th1), math.cos(th2), math.sin(th2)
        f0x += c * (c1 * F1 - s1 * Fs1y)
        f0y += c * (-s1 * F1 - c1 * Fs1y)
        f1x += c * (-c2 * F2 - s2 * Fs2y)
        f1y += c * (s2 * F2 - c2 * Fs2y)
    wr[0, 0] += w * f0x
    wr[0, 1] += w * f0y
    wr[1, 0] += w * f1x
    wr[1, 1] += w * f1y
    wr[0, 2] -= 6.0 * w * half_mg
    wr[1, 2] -= 6.0 * w * half_mg


@njit(**JIT)
def _paper_rk4(arms, tc, x, tau, h, t, k1, k2, k3, k4, y, phi, st):
    h2 = 0.5 * h
    _stage_row(tc, t, x, st, 0)
    _paper_phi(tc, t, phi)
    _paper_f(arms, x, tau, phi, k1)
    for i in range(8):
        y[i] = x[i] + h2 * k1[i]
    _stage_row(tc, t + h2, y, st, 1)
    _paper_phi(tc, t + h2, phi)
    _paper_f(arms, y, tau, phi, k2)
    for i in range(8):
        y[i] = x[i] + h2 * k2[i]
    _stage_row(tc, t + h2, y, st, 2)
    _paper_f(arms, y, tau, phi, k3)
    for i in range(8):
        y[i] = x[i] + h * k3[i]
    _stage_row(tc, t + h, y, st, 3)
    _paper_phi(tc, t + h, phi)
    _paper_f(arms, y, tau, phi, k4)
    h6 = h / 6.0
    for i in range(8):
        x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


@njit(**JIT)
def _root_ax(tc, ta, tb):
    fa = ref_acceleration(tc, ta)[0]
    for _ in range(200):
        tm = 0.5 * (ta + tb)
        if tm <= ta or tm >= tb:
            break
        fm = ref_acceleration(tc, tm)[0]
        if fm == 0.0:
            return tm
        if (fm < 0.0) == (fa < 0.0):
            ta, fa = tm, fm
        else:
            tb = tm
    return 0.5 * (ta + tb)


@njit(**JIT)
def paper_integrate(arms, tc, x, tau, t0, h, substeps, wr, dt):
    """x (8,) in place over ``substeps`` RK4 steps of h s from t0 (a substep that straddles a sign
    change of the reference x-acceleration is split at its root); the stage forces' quadrature
    is added to the tip wrench wr (2, 6) (per control period dt)."""
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    y = np.empty(8)
    phi = np.empty(4)
    st = np.empty((4, 6))
    half_mg = 0.5 * tc[R_M] * tc[R_G]
    for s in range(substeps):
        ta = t0 + s * h
        tb = ta + h
        if ref_acceleration(tc, ta)[0] * ref_acceleration(tc, tb)[0] < 0.0:
            tk = _root_ax(tc, ta, tb)
            _paper_rk4(arms, tc, x, tau, tk - ta, ta, k1, k2, k3, k4, y, phi, st)
            add_stage_wrench(wr, st, tk - ta, dt, half_mg)
            _paper_rk4(arms, tc, x, tau, tb - tk, tk, k1, k2, k3, k4, y, phi, st)
            add_stage_wrench(wr, st, tb - tk, dt, half_mg)
        else:
            _paper_rk4(arms, tc, x, tau, h, ta, k1, k2, k3, k4, y, phi, st)
            add_stage_wrench(wr, st, h, dt, half_mg)


# ---------------------------------------------------------------- closed chain
@njit(**JIT)
def _cc_stage(st, i, fo, qw):
    st[i, 0], st[i, 1], st[i, 2], st[i, 3] = fo[0], fo[1], fo[2], fo[3]
    st[i, 4], st[i, 5] = qw[0] + qw[1], qw[2] + qw[3]


@njit(**JIT)
def cc_integrate(arms, tc, p, tau, h, substeps, x, wr, dt):
    """p (4,) in place; x (8,) gets q, dq synced from the final p; the stage forces' quadrature is
    added to the tip wrench wr (2, 6) (per control period dt). Returns ok."""
    qw = np.empty(8)
    fo = np.empty(4)
    st = np.empty((4, 6))
    zero = np.zeros(4)
    half_mg = 0.5 * tc[R_M] * tc[R_G]
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a1x, a1y, ok = cc_solve(arms, tc, p[0], p[1], p[2], p[3], tau, qw, fo)
        if not ok:
            return False
        _cc_stage(st, 0, fo, qw)
        y0, y1, y2, y3 = p[0] + h2 * p[2], p[1] + h2 * p[3], p[2] + h2 * a1x, p[3] + h2 * a1y
        a2x, a2y, ok = cc_solve(arms, tc, y0, y1, y2, y3, tau, qw, fo)
        if not ok:
            return False
        _cc_stage(st, 1, fo, qw)
        k2_0, k2_1 = y2, y3
        y0, y1, y2, y3 = p[0] + h2 * k2_0, p[1] + h2 * k2_1, p[2] + h2 * a2x, p[3] + h2 * a2y
        a3x, a3y, ok = cc_solve(arms, tc, y0, y1, y2, y3, tau, qw, fo)
        if not ok:
            return False
        _cc_stage(st, 2, fo, qw)
        k3_0, k3_1 = y2, y3
        y0, y1, y2, y3 = p[0] + h * k3_0, p[1] + h * k3_1, p[2] + h * a3x, p[3] + h * a3y
        a4x, a4y, ok = cc_solve(arms, tc, y0, y1, y2, y3, tau, qw, fo)
        if not ok:
            return False
        _cc_stage(st, 3, fo, qw)
        add_stage_wrench(wr, st, h, dt, half_mg)
        k4_0, k4_1 = y2, y3
        n0 = p[0] + h6 * (p[2] + 2.0 * (k2_0 + k3_0) + k4_0)
        n1 = p[1] + h6 * (p[3] + 2.0 * (k2_1 + k3_1) + k4_1)
        n2 = p[2] + h6 * (a1x + 2.0 * (a2x + a3x) + a4x)
        n3 = p[3] + h6 * (a1y + 2.0 * (a2y + a3y) + a4y)
        p[0], p[1], p[2], p[3] = n0, n1, n2, n3
    _, _, ok = cc_solve(arms, tc, p[0], p[1], p[2], p[3], zero, x, fo)
    return ok


@njit(**JIT)
def friction_margin(mu, half_mg, F1, F2, Fs1y, Fs2y):
    """min_i (mu F_i - sqrt(Fs_iy^2 + (Mg/2)^2)) in N."""
    m1 = mu * F1 - math.hypot(Fs1y, half_mg)
    m2 = mu * F2 - math.hypot(Fs2y, half_mg)
    return m1 if m1 <= m2 else m2


# ------------------------------------------- noise: default_rng([seed, k]).standard_normal
_U32 = np.uint64(0xFFFFFFFF)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_PCG_HI = np.uint64(2549297995355413924)
_PCG_LO = np.uint64(4865540595714422341)
_KI = np.asarray(ki_double, dtype=np.uint64)
_WI = np.asarray(wi_double, dtype=np.float64)
_FI = np.asarray(fi_double, dtype=np.float64)
_NOR_R = float(ziggurat_nor_r)
_NOR_INV_R = float(ziggurat_nor_inv_r)


@njit(**JIT)
def _hashmix(value, hc):
    value = (value ^ hc[0]) & _U32
    hc[0] = (hc[0] * _MULT_A) & _U32
    value = (value * hc[0]) & _U32
    value ^= value >> _S16
    return value


@njit(**JIT)
def _mix(x, y):
    r = ((_MIX_L * x) - (_MIX_R * y)) & _U32
    r ^= r >> _S16
    return r


@njit(**JIT)
def _mul64(a, b):
    """(hi, lo) of the 128-bit product of two uint64."""
    a_lo = a & _U32
    a_hi = a >> _S32
    b_lo = b & _U32
    b_hi = b >> _S32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _S32) + (p1 & _U32) + (p2 & _U32)
    lo = (p0 & _U32) | ((mid & _U32) << _S32)
    hi = p3 + (p1 >> _S32) + (p2 >> _S32) + (mid >> _S32)
    return hi, lo


@njit(**JIT)
def _pcg_step(st):
    """st = [hi, lo, inc_hi, inc_lo]; state = state * MULT + inc (mod 2^128)."""
    hi, lo = _mul64(st[1], _PCG_LO)
    hi = hi + st[1] * _PCG_HI + st[0] * _PCG_LO
    lo2 = lo + st[3]
    carry = np.uint64(1) if lo2 < lo else np.uint64(0)
    st[0] = hi + st[2] + carry
    st[1] = lo2


@njit(**JIT)
def _pcg_next(st):
    _pcg_step(st)
    v = st[0] ^ st[1]
    rot = st[0] >> np.uint64(58)
    return (v >> rot) | (v << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(**JIT)
def _pcg_seed(st, seed, k):
    """PCG64(SeedSequence([seed, k])) for 0 <= seed, k < 2**32."""
    pool = np.zeros(4, dtype=np.uint64)
    hc = np.empty(1, dtype=np.uint64)
    hc[0] = _INIT_A
    ent = np.zeros(2, dtype=np.uint64)
    ent[0] = np.uint64(seed)
    ent[1] = np.uint64(k)
    for i in range(4):
        pool[i] = _hashmix(ent[i] if i < 2 else np.uint64(0), hc)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hc))
    words = np.empty(8, dtype=np.uint64)
    hb = _INIT_B
    for i in range(8):
        v = pool[i % 4]
        v = (v ^ hb) & _U32
        hb = (hb * _MULT_B) & _U32
        v = (v * hb) & _U32
        v ^= v >> _S16
        words[i] = v
    s_hi = words[0] | (words[1] << _S32)
    s_lo = words[2] | (words[3] << _S32)
    i_hi = words[4] | (words[5] << _S32)
    i_lo = words[6] | (words[7] << _S32)
    # inc = (initseq << 1) | 1 ; state = 0; step; state += initstate; step
    st[2] = (i_hi << np.uint64(1)) | (i_lo >> np.uint64(63))
    st[3] = (i_lo << np.uint64(1)) | np.uint64(1)
    st[0] = np.uint64(0)
    st[1] = np.uint64(0)
    _pcg_step(st)
    lo = st[1] + s_lo
    carry = np.uint64(1) if lo < st[1] else np.uint64(0)
    st[0] = st[0] + s_hi + carry
    st[1] = lo
    _pcg_step(st)


@njit(**JIT)
def _next_double(st):
    return float(_pcg_next(st) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(**JIT)
def _std_normal(st):
    while True:
        r = _pcg_next(st)
        idx = np.int64(r & np.uint64(0xFF))
        r = r >> np.uint64(8)
        sign = r & np.uint64(1)
        rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
        x = float(rabs) * _WI[idx]
        if sign == np.uint64(1):
            x = -x
        if rabs < _KI[idx]:
            return x
        if idx == 0:
            while True:
                xx = -_NOR_INV_R * math.log1p(-_next_double(st))
                yy = -math.log1p(-_next_double(st))
                if yy + yy > xx * xx:
                    if ((rabs >> np.uint64(8)) & np.uint64(1)) == np.uint64(1):
                        return -(_NOR_R + xx)
                    return _NOR_R + xx
        else:
            if (_FI[idx - 1] - _FI[idx]) * _next_double(st) + _FI[idx] < math.exp(-0.5 * x * x):
                return x


@njit(**JIT)
def noise_into(seed, k, std, out):
    """out (4,) = std * default_rng([seed, k]).standard_normal(4)."""
    st = np.empty(4, dtype=np.uint64)
    _pcg_seed(st, seed, k)
    for i in range(4):
        out[i] = std * _std_normal(st)


# ---------------------------------------------------------------- disturbance
#: Entries of :func:`dist_constants`.
D_NOISE, D_SEED, D_STD, D_EL, D_ONSET, D_TOL, D_K, D_C, D_AX, D_AY, D_TONLY, D_BX, D_BY = range(13)


def dist_constants(gen) -> np.ndarray:
    p = gen.params
    return np.array(
        [
            1.0 if (p.noise_enabled and p.noise_std > 0.0) else 0.0,
            float(p.seed),
            p.noise_std,
            1.0 if p.elastic_enabled else 0.0,
            p.onset,
            gen.ONSET_TOL_STEPS,
            p.stiffness,
            p.attachment,
            p.anchor[0],
            p.anchor[1],
            1.0 if p.tension_only else 0.0,
            gen.base1[0],
            gen.base1[1],
        ]
    )


@njit(**JIT)
def dist_step(dc, dt, k, q1, dstate, noise, elastic):
    """Noise and elastic torques of step k; dstate = [natural_length (nan: not yet), onset_k]."""
    if dc[D_NOISE] != 0.0:
        noise_into(np.int64(dc[D_SEED]), k, dc[D_STD], noise)
    else:
        for i in range(4):
            noise[i] = 0.0
    for i in range(4):
        elastic[i] = 0.0
    if dc[D_EL] != 0.0 and k * dt >= dc[D_ONSET] - dc[D_TOL] * dt:
        c = dc[D_C]
        if dstate[0] != dstate[0]:
            dstate[0] = math.hypot(
                dc[D_AX] - dc[D_BX] - c * math.cos(q1), dc[D_AY] - dc[D_BY] - c * math.sin(q1)
            )
            dstate[1] = k
        rx, ry = c * math.cos(q1), c * math.sin(q1)
        Px, Py = dc[D_BX] + rx, dc[D_BY] + ry
        dx, dy = dc[D_AX] - Px, dc[D_AY] - Py
        length = math.hypot(dx, dy)
        ext = length - dstate[0]
        tension = dc[D_K] * ext
        if dc[D_TONLY] != 0.0 and tension < 0.0:
            tension = 0.0
        if length > 0.0 and tension != 0.0:
            fx, fy = tension * dx / length, tension * dy / length
            elastic[0] = rx * fy - ry * fx
        else:
            elastic[0] = 0.0
