"""``dualarm-margins``: the discrete-time margins of the joint loops for a run's parameters: the
fuzzy surface linearised at the origin, and K dt / M per joint (docs/controller.md).

    dualarm-margins [--scenario paper] [--params FILE ...] [--dt S] [--controller pi_pd|pd]
                    [--delay-updates N]

Near e_N = de_N = 0 the surface F is close to a plane, F ~ s_e e_N + s_de de_N, so each part is a
linear controller there:

    PD part: u_PD ~ K_P e + K_D de,
             K_P = SFu s_e SF1 (N m/rad), K_D = SFu s_de SF2 (N m s/rad)
    PI part: Delta u_PI ~ SFdu (s_e SF3 e + s_de SF4 de) per sample, i.e.
             u_PI ~ K_I int(e) + K_PI e,
             K_I = SFdu s_e SF3 / dt (N m/(rad s)), K_PI = SFdu s_de SF4 / dt (N m/rad)

The sampled rate loop of a joint with inertia M, viscous friction b and the derivative gain K_D
held over dt (zero-order hold) has the pole p = exp(-a) - (K_D / b)(1 - exp(-a)), a = b dt / M
(the PI part's share of the sample-rate mode is SFdu s_de SF4 / 2, negligible). Stable for p > -1,
roughly K_D dt / M < 2 + a; for p < 0 its response alternates in sign from sample to sample. The
inertia a joint's own torque sees is between M_jj (the other joint of the arm held) and
1 / (M^-1)_jj (the other joint free); the second is the smaller, so it gives the worse margin.
Both depend on the elbow angle: the margins are the worst over the run's reference trajectory.

With ``--delay-updates N`` it adds the joint's whole linearised loop with the command applied N
updates late (a ros2_control robot: N = 1), in discrete time: the exact zero-order-hold model of
inertia dv/dt = -b v + u(k - N), dq/dt = v (the free inertia, the smallest over the run), under
u(k) = -(K_P q + K_D v) + u_PI(k), u_PI(k) = u_PI(k-1) - dt (K_I q + K_PI v), i.e. the
characteristic polynomial with z^-N on the command. It prints the spectral radius (stable < 1)
with 0 and with N updates, the gain margin (the factor on both parts' gains at which that loop
becomes unstable) and the delay margin (the fewest updates of delay that make it unstable). What
this cannot say: it is one joint alone (no coupling through the mass matrix, no load, no elastic
element) and the surface's slope at the origin (no saturation, so no limit cycle's amplitude).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import WILDCARD, ParamError, check_files
from dualarm_sim.dynamics import mass_matrix
from dualarm_reporting.markdown import table


def surface_slopes(fuzzy, half_width: float = 0.01, points: int = 21) -> tuple[float, float]:
    """(s_e, s_de): least-squares slopes of F(e_N, 0) and F(0, de_N) over +-``half_width``.

    A fit over a small interval, not a difference quotient: the centroid on a discretized
    universe makes F piecewise smooth at the 1e-4 scale; a quotient over 1e-5 would measure that
    grain."""
    x = np.linspace(-half_width, half_width, points)
    fe = np.array([fuzzy.evaluate_scalar(float(v), 0.0) for v in x])
    fd = np.array([fuzzy.evaluate_scalar(0.0, float(v)) for v in x])
    return float(x @ fe / (x @ x)), float(x @ fd / (x @ x))


@dataclass(frozen=True)
class LinearGains:
    """Gains of one joint's controller linearised at the origin (units in the field names)."""

    s_e: float  # slope dF/de_N at the origin
    s_de: float  # slope dF/dde_N at the origin
    kp_pd_N_m_rad: float  # K_P = SFu s_e SF1
    kd_pd_N_m_s_rad: float  # K_D = SFu s_de SF2
    ki_pi_N_m_rad_s: float  # K_I = SFdu s_e SF3 / dt (0 for pd)
    kp_pi_N_m_rad: float  # K_PI = SFdu s_de SF4 / dt (0 for pd)


def linear_gains(params, slopes: tuple[float, float] | None = None) -> LinearGains:
    """:class:`LinearGains` of ``params`` (a ControllerParams; its dt is the task's)."""
    s_e, s_de = slopes if slopes is not None else surface_slopes(params.fuzzy_system())
    pi = params.controller_type == "pi_pd"
    return LinearGains(
        s_e=s_e,
        s_de=s_de,
        kp_pd_N_m_rad=params.pd_sf_u * s_e * params.pd_sf_e,
        kd_pd_N_m_s_rad=params.pd_sf_u * s_de * params.pd_sf_de,
        ki_pi_N_m_rad_s=params.pi_sf_du * s_e * params.pi_sf_e / params.dt if pi else 0.0,
        kp_pi_N_m_rad=params.pi_sf_du * s_de * params.pi_sf_de / params.dt if pi else 0.0,
    )


def rate_loop_pole(kd: float, b: float, inertia: float, dt: float) -> float:
    """Pole of the sampled rate loop inertia dv/dt = -b v - kd v(k) (torque held over dt):
    exp(-a) - (kd / b)(1 - exp(-a)), a = b dt / inertia; kd dt / inertia's pole when b = 0."""
    if b <= 0.0:
        return 1.0 - kd * dt / inertia
    a = b * dt / inertia
    return math.exp(-a) - kd / b * (1.0 - math.exp(-a))


@dataclass(frozen=True)
class JointMargin:
    joint: str
    inertia_held_kg_m2: float  # min over the run of M_jj
    inertia_free_kg_m2: float  # min over the run of 1 / (M^-1)_jj
    kd_dt_over_m_held: float  # K_D dt / M_jj (worst)
    kd_dt_over_m_free: float  # K_D dt / (1 / (M^-1)_jj) (worst)
    kp_dt2_over_m_free: float  # (K_P + K_PI) dt^2 / (1 / (M^-1)_jj)
    pole_free: float  # rate_loop_pole with the free inertia (stable > -1, alternating < 0)


def joint_margins(
    robot, task, controller_params, trajectory=None, step_s: float = 0.01
) -> list[JointMargin]:
    """Per joint (JOINT_NAMES order): the worst margins over the reference trajectory (sampled
    every ``step_s``), or at the initial configuration ``task.q0`` without a trajectory."""
    if trajectory is not None:
        n = int(math.floor(task.t_end / step_s + 1e-9))
        qs = [trajectory.sample(min(i * step_s, task.t_end)).q for i in range(n + 1)]
    else:
        qs = [np.asarray(task.q0, dtype=float)]
    out = []
    slopes = None
    for j, p in enumerate(controller_params):
        if slopes is None:
            slopes = surface_slopes(p.fuzzy_system())
        g = linear_gains(p, slopes)
        arm, i = divmod(j, 2)
        held = min(float(mass_matrix(robot, arm, q[2 * arm : 2 * arm + 2])[i, i]) for q in qs)
        free = min(
            1.0 / float(np.linalg.inv(mass_matrix(robot, arm, q[2 * arm : 2 * arm + 2]))[i, i])
            for q in qs
        )
        dt = p.dt
        out.append(
            JointMargin(
                joint=p.joint,
                inertia_held_kg_m2=held,
                inertia_free_kg_m2=free,
                kd_dt_over_m_held=g.kd_pd_N_m_s_rad * dt / held,
                kd_dt_over_m_free=g.kd_pd_N_m_s_rad * dt / free,
                kp_dt2_over_m_free=(g.kp_pd_N_m_rad + g.kp_pi_N_m_rad) * dt * dt / free,
                pole_free=rate_loop_pole(g.kd_pd_N_m_s_rad, float(robot.b[j]), free, dt),
            )
        )
    return out


def zoh_joint(inertia: float, b: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold model of inertia dv/dt = -b v + u, dq/dt = v over ``dt``:
    (A (2, 2), B (2,)) with [q, v](k+1) = A [q, v](k) + B u(k)."""
    if b <= 0.0:
        return np.array([[1.0, dt], [0.0, 1.0]]), np.array(
            [dt * dt / (2.0 * inertia), dt / inertia]
        )
    a = b / inertia
    e = math.exp(-a * dt)
    g = (1.0 - e) / a  # integral of exp(-a s) over [0, dt]
    return np.array([[1.0, g], [0.0, e]]), np.array([(dt - g) / b, (1.0 - e) / b])


def delayed_loop_matrix(
    gains: LinearGains, inertia: float, b: float, dt: float, delay: int, scale: float = 1.0
) -> np.ndarray:
    """The state matrix of one joint's linearised sampled loop with the command applied ``delay``
    updates late (module doc), the controller's gains times ``scale``. State: q_k, v_k,
    u_PI(k-1) and the ``delay`` commands not applied yet (newest first)."""
    ad, bd = zoh_joint(inertia, b, dt)
    kp, kd = scale * gains.kp_pd_N_m_rad, scale * gains.kd_pd_N_m_s_rad
    ki, kpi = scale * gains.ki_pi_N_m_rad_s, scale * gains.kp_pi_N_m_rad
    n = 3 + delay
    m = np.zeros((n, n))
    # u_PI(k) = u_PI(k-1) - dt (K_I q + K_PI v);  u(k) = -(K_P q + K_D v) + u_PI(k)
    w_row = np.zeros(n)
    w_row[0], w_row[1], w_row[2] = -dt * ki, -dt * kpi, 1.0
    u_row = w_row.copy()
    u_row[0] -= kp
    u_row[1] -= kd
    applied = u_row if delay == 0 else np.eye(n)[2 + delay]
    m[0:2, 0:2] = ad
    m[0:2, :] += np.outer(bd, applied)
    m[2] = w_row
    if delay > 0:
        m[3] = u_row  # the newest command, applied in ``delay`` updates
        for i in range(4, n):
            m[i, i - 1] = 1.0
    return m


def spectral_radius(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def gain_margin(
    gains: LinearGains, inertia: float, b: float, dt: float, delay: int, k_max: float = 100.0
) -> float:
    """The smallest factor >= 1 on the controller's gains at which the loop of
    :func:`delayed_loop_matrix` is unstable (spectral radius >= 1; bisection to 0.1 %); 1.0 if it
    is unstable already, ``inf`` if still stable at ``k_max``."""

    def rho(k):
        return spectral_radius(delayed_loop_matrix(gains, inertia, b, dt, delay, k))

    if rho(1.0) >= 1.0:
        return 1.0
    lo, hi = 1.0, 2.0
    while rho(hi) < 1.0:
        lo, hi = hi, hi * 2.0
        if hi > k_max:
            return math.inf
    while hi - lo > 1e-3 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return hi


def delay_margin(
    gains: LinearGains, inertia: float, b: float, dt: float, max_updates: int = 50
) -> int | None:
    """The fewest updates of delay that make the loop of :func:`delayed_loop_matrix` unstable
    (0: unstable in lockstep), None if stable up to ``max_updates``."""
    for n in range(max_updates + 1):
        if spectral_radius(delayed_loop_matrix(gains, inertia, b, dt, n)) >= 1.0:
            return n
    return None


def delay_table(comp, delay: int, trajectory=None) -> list[str]:
    """Markdown lines: per joint, the linearised loop with ``delay`` updates of delay (module
    doc): the spectral radius in lockstep and with the delay, the gain margin with the delay and
    the delay margin."""
    params = comp.controller_params
    margins = joint_margins(comp.robot, comp.task, params, trajectory)
    g0 = linear_gains(params[0])
    upd = "update" if delay == 1 else "updates"
    lines = [
        "",
        f"The whole linearised loop of each joint (free inertia) with the command applied {delay} "
        f"{upd} late:",
        "",
    ]
    rows = []
    worst = None
    for j, (p, m) in enumerate(zip(params, margins)):
        g = linear_gains(p, (g0.s_e, g0.s_de))
        b, inertia, dt = float(comp.robot.b[j]), m.inertia_free_kg_m2, p.dt
        r0 = spectral_radius(delayed_loop_matrix(g, inertia, b, dt, 0))
        rn = spectral_radius(delayed_loop_matrix(g, inertia, b, dt, delay))
        gm = gain_margin(g, inertia, b, dt, delay)
        dm = delay_margin(g, inertia, b, dt)
        if worst is None or (gm, -rn) < (worst[2], -worst[1]):
            worst = (m.joint, rn, gm, dm)
        gms = "none (unstable)" if rn >= 1.0 else f"{gm:.2f}"
        rows.append((m.joint, f"{r0:.4f}", f"{rn:.4f}", gms, "> 50" if dm is None else dm))
    lines += table(
        (
            "joint",
            "spectral radius, lockstep",
            f"spectral radius, {delay} {upd}",
            f"gain margin, {delay} {upd}",
            "delay margin (updates)",
        ),
        rows,
    )
    joint, rn, gm, dm = worst
    dms = "> 50 updates" if dm is None else f"{dm} update" + ("" if dm == 1 else "s")
    lines += [
        "",
        f"With {delay} {upd} of delay: worst joint {joint} (the smallest gain margin), spectral "
        f"radius {rn:.4f} ("
        + (
            f"unstable, from {dms} of delay on"
            if rn >= 1.0
            else f"stable; gain margin {gm:.2f}, unstable from {dms} of delay"
        )
        + "). One "
        "joint alone at the surface's slope at the origin: no coupling, no load, no elastic "
        "element, no saturation (so nothing on a limit cycle's amplitude).",
    ]
    return lines


def margin_table(comp, trajectory=None) -> list[str]:
    """Markdown lines: the linearised gains and the per-joint margins of ``comp`` (Components)."""
    params = comp.controller_params
    margins = joint_margins(comp.robot, comp.task, params, trajectory)
    g = linear_gains(params[0])
    dt = comp.task.dt
    lines = [
        f"dt = {dt * 1e3:g} ms, controller `{params[0].controller_type}`; surface slopes at the "
        f"origin s_e = {g.s_e:.4f}, s_de = {g.s_de:.4f}.",
        "",
    ]
    rows = []
    for p, m in zip(params, margins):
        gj = linear_gains(p, (g.s_e, g.s_de))
        rows.append(
            (
                m.joint,
                f"{gj.kp_pd_N_m_rad:.0f}",
                f"{gj.kd_pd_N_m_s_rad:.0f}",
                f"{gj.ki_pi_N_m_rad_s:.3g}",
                f"{gj.kp_pi_N_m_rad:.0f}",
                f"{m.inertia_held_kg_m2:.3f}",
                f"{m.inertia_free_kg_m2:.3f}",
                f"{m.kd_dt_over_m_held:.2f}",
                f"{m.kd_dt_over_m_free:.2f}",
                f"{m.pole_free:+.2f}",
            )
        )
    lines += table(
        (
            "joint",
            "K_P (N m/rad)",
            "K_D (N m s/rad)",
            "K_I (N m/(rad s))",
            "K_PI (N m/rad)",
            "M_jj (kg m²)",
            "1/(M⁻¹)_jj (kg m²)",
            "K_D dt/M_jj",
            "K_D dt/(1/(M⁻¹)_jj)",
            "rate-loop pole",
        ),
        rows,
    )
    worst = min(margins, key=lambda m: m.pole_free)
    verdict = (
        "unstable: the loop limit-cycles at the sample rate"
        if worst.pole_free <= -1.0
        else "stable, but it alternates in sign from sample to sample"
        if worst.pole_free < 0.0
        else "stable, no sample-to-sample alternation"
    )
    lines += [
        "",
        f"Worst joint: {worst.joint}, pole {worst.pole_free:+.2f} ({verdict}). Inertias are the "
        "smallest over the reference trajectory; the pole is the sampled rate loop's with the "
        "smaller (other joint free) inertia and the joint's viscous friction. In the sample-time "
        "study the 60 N m chatter criterion held for a worst pole down to -0.83 and failed from "
        "-0.88 on (docs/results.md).",
    ]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dualarm-margins", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper", help="scenario name or file (default paper)")
    p.add_argument(
        "--params",
        type=Path,
        action="append",
        default=[],
        help="extra params file, later wins (repeatable)",
    )
    p.add_argument("--dt", type=float, default=None, help="override the scenario's dt_s (s)")
    p.add_argument("--controller", choices=("pi_pd", "pd"), default="pi_pd")
    p.add_argument(
        "--delay-updates",
        type=int,
        default=None,
        metavar="N",
        help="also the linearised loop with the command applied N updates late",
    )
    a = p.parse_args(argv)
    from dualarm_trajectory.reference import TrajectoryGenerator

    from dualarm_engine.inprocess import Components, node_overrides
    from dualarm_engine.schemas import graph_schemas

    files = default_param_files(a.scenario) + list(a.params)
    try:
        check_files(files, graph_schemas())
        ov = node_overrides(None, a.controller)
        if a.dt is not None:
            ov.setdefault(WILDCARD, {})["dt_s"] = float(a.dt)
        comp = Components.from_files(files, ov)
        traj = TrajectoryGenerator(comp.robot, comp.task, comp.trajectory_params)
        traj.check()
        if a.delay_updates is not None and a.delay_updates < 0:
            raise ParamError(f"--delay-updates = {a.delay_updates!r}: expected an integer >= 0")
    except (ParamError, ValueError) as exc:
        print(f"dualarm-margins: error: {exc}", file=sys.stderr)
        return 2
    lines = margin_table(comp, traj)
    if a.delay_updates is not None:
        lines += delay_table(comp, a.delay_updates, traj)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
