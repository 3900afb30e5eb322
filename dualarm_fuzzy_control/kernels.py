"""The compiled core of the fuzzy inference (numba): one Mamdani evaluation as a scalar kernel
(:func:`fuzzy_eval`), the path of :meth:`FuzzySystem.evaluate_scalar`, of the per-joint controller
node and of the in-process engine's fused loop. No rclpy.

The centroid's two sums use numpy's pairwise summation order (:func:`pairwise_sum`), so a point
gives what ``ndarray.sum()`` over the same products gives; the Gaussians use the C library's exp.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dualarm_model.kernels import JIT


@njit(**JIT)
def _pw_block(a, lo, n):
    """numpy's pairwise_sum for n <= 128: eight accumulators, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(**JIT)
def pairwise_sum(a, lo, n):
    """numpy's pairwise summation of a[lo:lo + n] (the order ``ndarray.sum()`` uses: same bits).
    numpy recurses (halves rounded down to a multiple of 8) above 128 elements; numba cannot cache
    a recursive function, so the recursion runs on an explicit stack."""
    if n <= 128:
        return _pw_block(a, lo, n)
    tasks = np.empty((128, 3), dtype=np.int64)  # (kind 0 eval / 1 add, lo, n)
    vals = np.empty(128)
    nt = 1
    nv = 0
    tasks[0, 0], tasks[0, 1], tasks[0, 2] = 0, lo, n
    while nt > 0:
        nt -= 1
        kind, tlo, tn = tasks[nt, 0], tasks[nt, 1], tasks[nt, 2]
        if kind == 1:
            right = vals[nv - 1]
            left = vals[nv - 2]
            nv -= 2
            vals[nv] = left + right
            nv += 1
        elif tn <= 128:
            vals[nv] = _pw_block(a, tlo, tn)
            nv += 1
        else:
            n2 = tn // 2
            n2 -= n2 % 8
            tasks[nt, 0], tasks[nt, 1], tasks[nt, 2] = 1, 0, 0
            tasks[nt + 1, 0], tasks[nt + 1, 1], tasks[nt + 1, 2] = 0, tlo + n2, tn - n2
            tasks[nt + 2, 0], tasks[nt + 2, 1], tasks[nt + 2, 2] = 0, tlo, n2
            nt += 3
    return vals[0]


@njit(**JIT)
def fuzzy_eval(fz_ci2, fz_ki2, rules_of, mu_out, wy, w, e_n, de_n):
    """Crisp output of the Mamdani system at (e_n, de_n): clip, Gaussian memberships, min/max
    inference, centroid with numpy's pairwise sums (FuzzySystem's arithmetic, compiled)."""
    if e_n != e_n or de_n != de_n:
        return math.nan
    e = -1.0 if e_n < -1.0 else (1.0 if e_n > 1.0 else e_n)
    d = -1.0 if de_n < -1.0 else (1.0 if de_n > 1.0 else de_n)
    me = np.empty(5)
    md = np.empty(5)
    for i in range(5):
        x = e - fz_ci2[i]
        me[i] = math.exp(-(x * x) * fz_ki2[i])
        x = d - fz_ci2[5 + i]
        md[i] = math.exp(-(x * x) * fz_ki2[5 + i])
    nt = mu_out.shape[0]
    W = np.empty(nt)
    for kk in range(nt):
        best = 0.0
        for r in range(rules_of.shape[1]):
            f = rules_of[kk, r]
            if f < 0:
                break
            a = me[f // 5]
            b = md[f % 5]
            m = a if a < b else b
            if r == 0 or m > best:
                best = m
        W[kk] = best
    n = mu_out.shape[1]
    p1 = np.empty(n)
    p0 = np.empty(n)
    for j in range(n):
        a = W[0] if W[0] < mu_out[0, j] else mu_out[0, j]
        for kk in range(1, nt):
            b = W[kk] if W[kk] < mu_out[kk, j] else mu_out[kk, j]
            if b > a:
                a = b
        p1[j] = a * wy[j]
        p0[j] = a * w[j]
    return pairwise_sum(p1, 0, n) / pairwise_sum(p0, 0, n)


@njit(**JIT)
def fuzzy_eval_many(fz_ci2, fz_ki2, rules_of, mu_out, wy, w, e, d, out):
    for i in range(e.size):
        out[i] = fuzzy_eval(fz_ci2, fz_ki2, rules_of, mu_out, wy, w, e[i], d[i])


def fuzzy_tables(fs):
    """Arrays of a FuzzySystem for fuzzy_eval."""
    ro = fs._rules_of
    width = max(len(r) for r in ro)
    rules = -np.ones((len(ro), width), dtype=np.int64)
    for k, r in enumerate(ro):
        rules[k, : len(r)] = r
    return (
        np.ascontiguousarray(fs._ci2),
        np.ascontiguousarray(fs._ki2),
        rules,
        np.ascontiguousarray(fs._mu_out),
        np.ascontiguousarray(fs._wy),
        np.ascontiguousarray(fs._w),
    )
