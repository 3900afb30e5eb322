"""The fused closed loop of the in-process engine (numba): one compiled function runs the control
steps of a run, calling the same kernels the nodes call (``dualarm_model.kernels``,
``dualarm_sim.kernels``, ``dualarm_trajectory.kernels``, ``dualarm_fuzzy_control.kernels``), in the
order of docs/architecture.md, "One control step". It hands back to Python for the rare things:
the grasp's engagement (the plant object's own code), a full event buffer, a target out of reach,
and every ``chunk`` steps for the progress callback. No rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dualarm_fuzzy_control.kernels import fuzzy_eval
from dualarm_model.kernels import (
    JIT,
    R_D1,
    R_G,
    R_M,
    R_MU,
    T_DT,
    arm_fk,
    cc_solve,
    min_grip,
    ref_acceleration,
    ref_position,
    ref_velocity,
)
from dualarm_sim.kernels import (
    cc_integrate,
    dist_step,
    free_integrate,
    friction_margin,
    paper_integrate,
)
from dualarm_trajectory.kernels import O_DQ, O_FF, O_N, O_Q, traj_sample

#: Entries of the plant constants: model (0 paper, 1 closed_chain), substeps, h (s), slip
#: tolerance (N), release (0/1), k_grasp.
P_MODEL, P_SUB, P_H, P_TOL, P_REL, P_KG = range(6)
#: Plant flags: grasped, released, engaged, holding.
F_GR, F_REL, F_ENG, F_HOLD = range(4)
#: Columns of a row (dualarm_engine.timeseries.COLUMNS).
NCOL = 68
EXIT_DONE, EXIT_ENGAGE, EXIT_EVENTS, EXIT_WORKSPACE, EXIT_CHUNK = 0, 1, 2, 3, 4
EV_SLIP, EV_SLIP_END, EV_RELEASE = 1.0, 2.0, 3.0


@njit(**JIT)
def _interaction(arms, tc, pc, x, load, p, flags, t, tau, half_mg, forces, qw):
    """Contact forces into forces (4,), returns (margin, ok)."""
    if flags[F_GR] == 0:
        for i in range(4):
            forces[i] = 0.0
        return math.inf, True
    if pc[P_MODEL] == 1.0:
        _, _, ok = cc_solve(arms, tc, p[0], p[1], p[2], p[3], tau, qw, forces)
        if not ok:
            return math.nan, False
    else:
        ax, ay = ref_acceleration(tc, t)
        F1, F2, Fs1y, Fs2y = min_grip(tc, ax, ay)
        forces[0], forces[1], forces[2], forces[3] = F1, F2, Fs1y, Fs2y
    return friction_margin(tc[R_MU], half_mg, forces[0], forces[1], forces[2], forces[3]), True


@njit(**JIT)
def run_loop(
    k,
    k_stop,
    n,
    arms,
    tc,
    trc,
    dc,
    pc,
    ctl,
    fz_ci2,
    fz_ki2,
    fz_rules,
    fz_mu,
    fz_wy,
    fz_w,
    x,
    load,
    p,
    flags,
    dstate,
    u_pi,
    series,
    events,
    n_ev,
):
    """Rows k .. until an exit; returns (exit code, next k, number of events). One step: the
    reference, the disturbance, the four controllers (:func:`_control`), the interaction
    forces, the rest of the row (:func:`_record_plant`), then the plant's step: its grasp
    events (:func:`_grasp_events`) and the integration over the period (:func:`_integrate`).
    The steps are compiled functions of their own: the same operations in the same order, so
    the same bits (every series column and event equal to the single function's, both plant
    models, both controllers), and as fast: CPU time of the 8,001-step paper scenario, best of
    9, single function vs steps, 119-138 ms vs 122-142 ms over the four cases, the
    differences within the machine's run-to-run noise (2 shared cores)."""
    dt = tc[T_DT]
    half_mg = 0.5 * tc[R_M] * tc[R_G]
    ref = np.empty(O_N)
    noise = np.empty(4)
    elastic = np.empty(4)
    u = np.empty(4)
    tau = np.empty(4)
    forces = np.empty(4)
    qw = np.empty(8)
    wr = np.zeros((2, 6))  # the tip wrench (not a series column; the plant node publishes it)
    subs = int(pc[P_SUB])
    h = pc[P_H]
    kg = int(pc[P_KG])
    while k <= n:
        if k >= k_stop:
            return EXIT_CHUNK, k, n_ev
        t = k * dt
        if traj_sample(arms, tc, trc, t, ref) >= 0:
            return EXIT_WORKSPACE, k, n_ev
        dist_step(dc, dt, k, x[0], dstate, noise, elastic)
        row = series[k]
        row[0] = t
        _control(
            ref,
            x,
            ctl,
            fz_ci2,
            fz_ki2,
            fz_rules,
            fz_mu,
            fz_wy,
            fz_w,
            u_pi,
            noise,
            elastic,
            u,
            tau,
            row,
        )
        margin, ok = _interaction(arms, tc, pc, x, load, p, flags, t, tau, half_mg, forces, qw)
        if not ok:
            return EXIT_WORKSPACE, k, n_ev
        lx, ly = _record_plant(row, arms, tc, pc, x, load, p, flags, t, half_mg, forces, margin)
        if k == n:
            return EXIT_DONE, k + 1, n_ev
        if flags[F_GR] != 0:
            n_ev = _grasp_events(
                k, t, tc, pc, load, p, flags, forces, margin, lx, ly, events, n_ev
            )
        if not _integrate(arms, tc, pc, p, flags, x, tau, t, h, subs, wr, dt):
            return EXIT_WORKSPACE, k, n_ev
        k += 1
        if flags[F_ENG] == 0 and k >= kg:
            return EXIT_ENGAGE, k, n_ev
        if n_ev >= events.shape[0] - 2:
            return EXIT_EVENTS, k, n_ev
    return EXIT_DONE, k, n_ev


@njit(**JIT)
def _control(
    ref, x, ctl, fz_ci2, fz_ki2, fz_rules, fz_mu, fz_wy, fz_w, u_pi, noise, elastic, u, tau, row
):
    """The four joint controllers of one step: u (4,) and the torque on the plant tau (4,)
    (u + the disturbance), with the joints' columns of the row."""
    for j in range(4):
        e = ref[O_Q + j] - x[j]
        de = ref[O_DQ + j] - x[4 + j]
        c = ctl[j]
        f_pd = fuzzy_eval(
            fz_ci2[j], fz_ki2[j], fz_rules[j], fz_mu[j], fz_wy[j], fz_w[j], c[0] * e, c[1] * de
        )
        u_pd = c[2] * f_pd
        if c[6] != 0.0:
            if c[7] != 0.0:
                f_pi = f_pd
            else:
                f_pi = fuzzy_eval(
                    fz_ci2[j],
                    fz_ki2[j],
                    fz_rules[j],
                    fz_mu[j],
                    fz_wy[j],
                    fz_w[j],
                    c[3] * e,
                    c[4] * de,
                )
            u_pi[j] += c[5] * f_pi
        uff = ref[O_FF + j]
        u[j] = u_pd + u_pi[j] + uff
        row[1 + j] = ref[O_Q + j]
        row[5 + j] = ref[O_DQ + j]
        row[9 + j] = x[j]
        row[13 + j] = x[4 + j]
        row[17 + j] = e
        row[21 + j] = de
        row[25 + j] = u[j]
        row[29 + j] = u_pd
        row[33 + j] = u_pi[j]
        row[37 + j] = uff
        row[41 + j] = noise[j]
        row[45 + j] = elastic[j]
        tau[j] = u[j] + (noise[j] + elastic[j])


@njit(**JIT)
def _record_plant(row, arms, tc, pc, x, load, p, flags, t, half_mg, forces, margin):
    """The plant's columns of the row: forces, margin, grasp mismatch, tips, load and its
    reference; returns the load's position (lx, ly)."""
    t1x, t1y = arm_fk(arms[0], x[0], x[1])
    t2x, t2y = arm_fk(arms[1], x[2], x[3])
    row[49], row[50], row[51], row[52] = forces[0], forces[1], forces[2], forces[3]
    row[53] = margin
    row[54] = t1x - t2x - tc[R_D1]
    row[55] = t1y - t2y
    row[56] = 1.0 if flags[F_GR] != 0 else 0.0
    row[57], row[58], row[59], row[60] = t1x, t1y, t2x, t2y
    if flags[F_GR] != 0 and pc[P_MODEL] == 0.0:
        lx, ly = ref_position(tc, t)
    elif flags[F_GR] != 0:
        lx, ly = p[0], p[1]
    else:
        lx, ly = load[0], load[1]
    row[61], row[62] = lx, ly
    rx, ry = ref_position(tc, t)
    row[63], row[64] = rx, ry
    fsz = half_mg if flags[F_GR] != 0 else 0.0  # out-of-plane friction, Mg/2 each (Eq. 2)
    row[65], row[66] = fsz, fsz
    row[67] = 0.0  # load_z: the load stays in the plane in these models
    return lx, ly


@njit(**JIT)
def _grasp_events(k, t, tc, pc, load, p, flags, forces, margin, lx, ly, events, n_ev):
    """A grasped load's slip, slip-end and release events of step k (the release lets the load
    go, free, with the velocity it had); returns the number of events."""
    slipping = margin < -pc[P_TOL]
    if slipping and flags[F_HOLD] != 0:
        flags[F_HOLD] = 0
        ev = events[n_ev]
        ev[0], ev[1] = k, EV_SLIP
        ev[2], ev[3], ev[4], ev[5], ev[6] = (
            forces[0],
            forces[1],
            forces[2],
            forces[3],
            margin,
        )
        n_ev += 1
        if pc[P_REL] != 0.0:
            if pc[P_MODEL] == 0.0:
                vx, vy = ref_velocity(tc, t)
                lp0, lp1, lp2, lp3 = lx, ly, vx, vy
            else:
                lp0, lp1, lp2, lp3 = p[0], p[1], p[2], p[3]
            load[0], load[1], load[2], load[3] = lp0, lp1, 0.0, 0.0
            flags[F_GR] = 0
            flags[F_REL] = 1
            ev = events[n_ev]
            ev[0], ev[1], ev[6] = k, EV_RELEASE, margin
            ev[7], ev[8], ev[9], ev[10] = lp0, lp1, lp2, lp3
            n_ev += 1
    elif not slipping and flags[F_HOLD] == 0:
        flags[F_HOLD] = 1
        ev = events[n_ev]
        ev[0], ev[1], ev[6] = k, EV_SLIP_END, margin
        n_ev += 1
    return n_ev


@njit(**JIT)
def _integrate(arms, tc, pc, p, flags, x, tau, t, h, subs, wr, dt):
    """The plant over one period under tau: the grasped model's or the free arms'; False when
    the closed chain's solve fails (a target out of reach)."""
    if flags[F_GR] != 0:
        if pc[P_MODEL] == 1.0:
            if not cc_integrate(arms, tc, p, tau, h, subs, x, wr, dt):
                return False
        else:
            paper_integrate(arms, tc, x, tau, t, h, subs, wr, dt)
    else:
        free_integrate(arms, x, tau, h, subs)
    return True
