"""The paper's figures (Figs. 7-12) from the time series of a run. Matplotlib, Agg backend; no
rclpy.

Every function takes ``runs``: {controller: {column: (n,) array}} with the columns of
docs/architecture.md "Time series" (one or both of ``pi_pd``, ``pd``), and returns a
``matplotlib.figure.Figure``; :func:`save_all` writes them as PNG.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from dualarm_msgs_util.names import JOINT_NAMES  # noqa: E402
from dualarm_msgs_util.robot import RobotParams  # noqa: E402

LABEL = {
    "pi_pd": "PI+PD fuzzy",
    "pd": "PD fuzzy only",
    "pi_pd_grip": "PI+PD fuzzy with grip-force control",
    "pd_grip": "PD fuzzy only with grip-force control",
}
COLOR = {"pi_pd": "tab:blue", "pd": "tab:red"}
STYLE = {"pi_pd": "-", "pd": "--"}
REF = dict(color="black", ls=":", lw=1.4)
#: Paper symbols of the joints (alpha_1..alpha_4).
JOINT_LABEL = {j: f"{j} ($\\alpha_{i + 1}$)" for i, j in enumerate(JOINT_NAMES)}
SLIP_KINDS = ("slip", "release")

FIGURES = {
    "fig07_disturbances": "Fig. 7: disturbances (a: noise torques, b: elastic-element torque)",
    "fig08_tip_paths": "Fig. 8: tip paths of both arms and the load in the plane",
    "fig09_joint_angles": "Fig. 9: joint angles and their references",
    "fig10_tracking_errors": "Fig. 10: tracking errors, PD only vs PI+PD",
    "fig11_interaction_forces": "Fig. 11: interaction (squeeze) forces F1, F2",
    "fig12_control_torques": "Fig. 12: control torques, every sample, with a 50 ms zoom",
}

plt.rcParams.update(
    {
        "figure.dpi": 110,
        "savefig.dpi": 110,
        "axes.grid": True,
        "grid.alpha": 0.3,
        "legend.fontsize": 8,
        "axes.titlesize": 10,
        "axes.labelsize": 9,
        "xtick.labelsize": 8,
        "ytick.labelsize": 8,
    }
)


def _order(runs: Mapping) -> list[str]:
    return [c for c in ("pi_pd", "pd") if c in runs] + [
        c for c in runs if c not in ("pi_pd", "pd")
    ]


def _first(runs: Mapping) -> str:
    return _order(runs)[0]


def _mark_grasp(ax, t_grasp: float | None) -> None:
    """A thin vertical line at the grasp time (end of the approach, start of the transport)."""
    if t_grasp is not None:
        ax.axvline(
            t_grasp, color="0.5", lw=0.8, ls="-.", zorder=0, label=f"grasp, t = {t_grasp:g} s"
        )


def _joint_grid(title: str, ylabel: str):
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    fig.suptitle(title)
    for ax in axes[1]:
        ax.set_xlabel("time t (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    return fig, axes.ravel()


def fig7_disturbances(runs: Mapping, t_grasp: float | None = None):
    """(a) noise torque per joint (N m) of one run; (b) elastic-element torque on arm1_joint1 (N
    m)."""
    c0 = _first(runs)
    s = runs[c0]
    t = s["t_s"]
    fig = plt.figure(figsize=(11, 7.5), constrained_layout=True)
    gs = fig.add_gridspec(3, 2, height_ratios=[1, 1, 1.1])
    fig.suptitle(f"Fig. 7  Disturbance torques ({LABEL.get(c0, c0)} run)")
    for i, j in enumerate(JOINT_NAMES):
        ax = fig.add_subplot(gs[i // 2, i % 2])
        noise = s[f"tau_noise_{j}"]
        ax.plot(t, noise, lw=0.4, color="tab:gray", label=f"noise, std {np.std(noise):.2f} N m")
        ax.set_title(f"(a) noise torque on {JOINT_LABEL[j]}")
        ax.set_ylabel("torque (N m)")
        ax.legend(loc="upper right")
        if i >= 2:
            ax.set_xlabel("time t (s)")
    ax = fig.add_subplot(gs[2, :])
    for c in _order(runs):
        ax.plot(
            runs[c]["t_s"],
            runs[c]["tau_elastic_arm1_joint1"],
            STYLE[c] if c in STYLE else "-",
            color=COLOR.get(c),
            label=f"elastic torque, {LABEL.get(c, c)} run",
        )
    _mark_grasp(ax, t_grasp)
    ax.set_title("(b) elastic-element torque on arm1_joint1 ($\\alpha_1$)")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("torque (N m)")
    ax.legend(loc="best")
    return fig


def _load_box(ax, centre, width, **kw):
    h = width
    ax.add_patch(Rectangle((centre[0] - width / 2, centre[1] - h / 2), width, h, **kw))


def fig8_tip_paths(
    runs: Mapping, robot: RobotParams, instants: Sequence[float] = (0.0, 1.0, 2.0, 4.0)
):
    """Tip paths of both arms (m) in the plane, the load at start and end, the load reference path,
    the arm bases, and both arms drawn at ``instants`` (s) (first controller of ``runs``)."""
    c0 = _first(runs)
    s = runs[c0]
    t = s["t_s"]
    fig, ax = plt.subplots(figsize=(11, 5.0), constrained_layout=True)
    ax.set_title(f"Fig. 8  Tip paths of both arms and the load ({LABEL.get(c0, c0)} run)")
    instants = [x for x in instants if t[0] - 1e-9 <= x <= t[-1] + 1e-9]
    cmap = plt.get_cmap("viridis")
    for n, ti in enumerate(instants):
        k = int(np.argmin(np.abs(t - ti)))
        col = cmap(0.15 + 0.7 * n / max(len(instants) - 1, 1))
        for arm in (0, 1):
            j1, j2 = JOINT_NAMES[2 * arm], JOINT_NAMES[2 * arm + 1]
            q1, q2 = s[f"q_{j1}"][k], s[f"q_{j2}"][k]
            b = robot.base(arm)
            L1, L2 = robot.L[2 * arm], robot.L[2 * arm + 1]
            el = b + L1 * np.array([math.cos(q1), math.sin(q1)])
            tip = el + L2 * np.array([math.cos(q1 + q2), math.sin(q1 + q2)])
            ax.plot(
                [b[0], el[0], tip[0]],
                [b[1], el[1], tip[1]],
                "-o",
                color=col,
                alpha=0.55,
                lw=2.5,
                ms=4,
                label=f"arms at t = {t[k]:g} s" if arm == 0 else None,
                zorder=1,
            )
    ax.plot(s["tip1_x_m"], s["tip1_y_m"], color="tab:orange", lw=1.8, label="tip of arm 1 (right)")
    ax.plot(s["tip2_x_m"], s["tip2_y_m"], color="tab:green", lw=1.8, label="tip of arm 2 (left)")
    for c in _order(runs)[1:]:
        ax.plot(
            runs[c]["tip1_x_m"],
            runs[c]["tip1_y_m"],
            ":",
            color="tab:orange",
            lw=1.2,
            label=f"tips, {LABEL.get(c, c)}",
        )
        ax.plot(runs[c]["tip2_x_m"], runs[c]["tip2_y_m"], ":", color="tab:green", lw=1.2)
    ax.plot(
        s["load_ref_x_m"],
        s["load_ref_y_m"],
        color="black",
        ls=":",
        lw=2.2,
        zorder=4,
        label="load reference path (Eqs. 29-30)",
    )
    ax.plot(s["load_x_m"], s["load_y_m"], color="tab:purple", lw=1.0, label="load centre")
    _load_box(
        ax,
        (s["load_x_m"][0], s["load_y_m"][0]),
        robot.d1,
        fill=False,
        ec="tab:purple",
        lw=1.5,
        label="load at start",
    )
    _load_box(
        ax,
        (s["load_x_m"][-1], s["load_y_m"][-1]),
        robot.d1,
        fc="tab:purple",
        alpha=0.35,
        ec="tab:purple",
        lw=1.5,
        label="load at end",
    )
    for arm, mk in ((0, "s"), (1, "D")):
        b = robot.base(arm)
        ax.plot(b[0], b[1], mk, color="black", ms=9, label=f"base of arm {arm + 1}")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    return fig


def fig9_joint_angles(runs: Mapping, t_grasp: float | None = None):
    """Joint angles (rad) of every run against the reference, per joint."""
    fig, axes = _joint_grid("Fig. 9  Joint angles and references", "angle (rad)")
    c0 = _first(runs)
    for ax, j in zip(axes, JOINT_NAMES):
        ax.plot(
            runs[c0]["t_s"], runs[c0][f"q_ref_{j}"], **REF, label="reference $\\theta_r$", zorder=3
        )
        for c in _order(runs):
            ax.plot(
                runs[c]["t_s"],
                runs[c][f"q_{j}"],
                STYLE.get(c, "-"),
                color=COLOR.get(c),
                lw=1.2,
                label=LABEL.get(c, c),
            )
        _mark_grasp(ax, t_grasp)
        ax.set_title(JOINT_LABEL[j])
        ax.legend(loc="best")
    return fig


def fig10_tracking_errors(runs: Mapping, t_grasp: float | None = None):
    """Tracking error e = theta_r - theta (rad) per joint, PD only vs PI+PD."""
    fig, axes = _joint_grid("Fig. 10  Tracking errors $e = \\theta_r - \\theta$", "error (rad)")
    for ax, j in zip(axes, JOINT_NAMES):
        for c in _order(runs):
            e = runs[c][f"e_{j}"]
            ax.plot(
                runs[c]["t_s"],
                e,
                STYLE.get(c, "-"),
                color=COLOR.get(c),
                lw=1.0,
                label=f"{LABEL.get(c, c)}: e(end) = {e[-1]:.2e} rad",
            )
        ax.axhline(0.0, color="black", lw=0.6)
        _mark_grasp(ax, t_grasp)
        ax.set_title(JOINT_LABEL[j])
        ax.legend(loc="best")
    return fig


def fig11_forces(
    runs: Mapping,
    mg_over_2mu: float,
    events: Mapping | None = None,
    closed_chain: bool = False,
    t_grasp: float | None = None,
    mujoco: bool = False,
    weight_N: float | None = None,
):
    """F1, F2 (N) with the Mg/2mu line; with ``closed_chain`` (or ``mujoco``) also the friction
    margin (N) and the slip events of ``events`` ({controller: [event dicts]}); with ``mujoco``
    (actual contact forces) also the vertical friction Fs1z + Fs2z against the load's weight
    ``weight_N`` and a third panel with the load's height and the drop events."""
    events = events or {}
    closed_chain = closed_chain or mujoco
    n = 3 if mujoco else 2 if closed_chain else 1
    fig, axes = plt.subplots(
        n, 1, figsize=(10, 4.2 * n), sharex=True, constrained_layout=True, squeeze=False
    )
    axes = axes[:, 0]
    fig.suptitle(
        "Fig. 11  Interaction forces"
        + (
            ", friction margin and load height (mujoco model: the contact forces MuJoCo computes)"
            if mujoco
            else " and friction margin (closed-chain model)"
            if closed_chain
            else ""
        )
    )
    _normal_forces_panel(axes[0], runs, mg_over_2mu, t_grasp, mujoco, weight_N)
    if closed_chain:
        _friction_margin_panel(axes[1], axes, runs, events, t_grasp, mujoco)
    if mujoco:
        _load_height_panel(axes[2], runs, events, t_grasp)
    axes[-1].set_xlabel("time t (s)")
    return fig


def _normal_forces_panel(ax, runs, mg_over_2mu, t_grasp, mujoco, weight_N) -> None:
    """Fig. 11's first panel: F1, F2 of every run and Mg/2mu; with ``mujoco`` also the vertical
    friction Fs1z + Fs2z and the load's weight."""
    for c in _order(runs):
        s = runs[c]
        ls = STYLE.get(c, "-")
        ax.plot(
            s["t_s"],
            s["F1_N"],
            ls,
            color="tab:blue" if c == "pi_pd" else "tab:cyan",
            lw=1.3,
            label=f"F1 (arm 1), {LABEL.get(c, c)}",
        )
        ax.plot(
            s["t_s"],
            s["F2_N"],
            ls,
            color="tab:red" if c == "pi_pd" else "tab:pink",
            lw=1.3,
            label=f"F2 (arm 2), {LABEL.get(c, c)}",
        )
    if mujoco:
        for c in _order(runs):
            s = runs[c]
            if "Fs1z_N" in s:
                ax.plot(
                    s["t_s"],
                    s["Fs1z_N"] + s["Fs2z_N"],
                    STYLE.get(c, "-"),
                    color="tab:green" if c == "pi_pd" else "tab:olive",
                    lw=1.0,
                    label=f"Fs1z + Fs2z (vertical friction), {LABEL.get(c, c)}",
                )
        if weight_N is not None:
            ax.axhline(weight_N, color="tab:green", ls=":", lw=1.0, label=f"Mg = {weight_N:.2f} N")
    ax.axhline(
        mg_over_2mu, color="black", ls="-.", lw=1.0, label=f"Mg/2$\\mu$ = {mg_over_2mu:.2f} N"
    )
    ax.axhline(0.0, color="black", lw=0.5)
    _mark_grasp(ax, t_grasp)
    ax.set_ylabel("normal (squeeze) force (N)")
    ax.set_title("F1, F2: normal forces of the tips on the load")
    ax.legend(loc="best", ncol=2)


def _friction_margin_panel(ax, axes, runs, events, t_grasp, mujoco) -> None:
    """Fig. 11's friction margin panel, the slip events of every run marked on it (a line) and
    on every panel of ``axes`` (a triangle at 0)."""
    for c in _order(runs):
        s = runs[c]
        m = np.where(np.isfinite(s["friction_margin_N"]), s["friction_margin_N"], np.nan)
        ax.plot(
            s["t_s"],
            m,
            STYLE.get(c, "-"),
            color=COLOR.get(c),
            lw=1.2,
            label=f"friction margin, {LABEL.get(c, c)}",
        )
    ax.axhline(0.0, color="black", lw=0.8, label="0: the grasp slips below")
    ylo, yhi = ax.get_ylim()
    for c in _order(runs):
        slips = [e for e in events.get(c, []) if e.get("kind") in SLIP_KINDS]
        for i, e in enumerate(slips):
            ax.axvline(
                float(e["t_s"]),
                color=COLOR.get(c, "k"),
                lw=1.0,
                alpha=0.7,
                ls=STYLE.get(c, "-"),
                label=f"slip events, {LABEL.get(c, c)} ({len(slips)})" if i == 0 else None,
            )
        for a in axes:
            if slips:
                a.plot(
                    [float(e["t_s"]) for e in slips],
                    [0.0] * len(slips),
                    "v",
                    color=COLOR.get(c, "k"),
                    ms=6,
                )
    _mark_grasp(ax, t_grasp)
    ax.set_ylabel("friction margin (N)")
    ax.set_title(
        "friction margin $\\mu F_i - |F_{t,i}|$ of the contact forces (worse tip)"
        if mujoco
        else "friction margin $\\mu F_i - \\sqrt{F_{s,iy}^2 + (Mg/2)^2}$ (worse tip)"
    )
    ax.legend(loc="best")


def _load_height_panel(ax, runs, events, t_grasp) -> None:
    """Fig. 11's third panel (mujoco model): the load's height and the drop events."""
    for c in _order(runs):
        s = runs[c]
        z = s["load_z_m"] if "load_z_m" in s else np.zeros(len(s["t_s"]))
        ax.plot(
            s["t_s"],
            1e3 * z,
            STYLE.get(c, "-"),
            color=COLOR.get(c),
            lw=1.2,
            label=f"load height z, {LABEL.get(c, c)}",
        )
        for e in [e for e in events.get(c, []) if e.get("kind") == "drop"]:
            ax.axvline(
                float(e["t_s"]),
                color=COLOR.get(c, "k"),
                lw=1.0,
                ls="--",
                label=f"drop at {float(e['t_s']):.3f} s, {LABEL.get(c, c)}",
            )
    _mark_grasp(ax, t_grasp)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylabel("load height z (mm)")
    ax.set_title("height of the load's centre above the arms' plane (linear below 1 µm)")
    ax.legend(loc="best")


def zoom_window(
    t_grasp: float | None, t: np.ndarray, width_s: float = 0.05
) -> tuple[float, float]:
    """The default zoom of Fig. 12: ``width_s`` from 0.1 s after the grasp (the fast part of the
    transport, where the torques are largest), or the run's middle without a grasp in the run."""
    t0 = (
        (t_grasp + 0.1)
        if t_grasp is not None and t_grasp + 0.1 + width_s <= t[-1]
        else 0.5 * (t[0] + t[-1])
    )
    t0 = max(float(t[0]), min(t0, float(t[-1]) - width_s))
    return t0, t0 + width_s


def fig12_torques(
    runs: Mapping, t_grasp: float | None = None, zoom: tuple[float, float] | None = None
):
    """Control torque u (N m) per joint of every run, every sample drawn as it is (no averaging: a
    sample-to-sample oscillation is what an actuator sees). Left: the whole run; right: a zoom of
    about 50 ms (``zoom`` = (t0, t1) s) with a marker per sample, so the sample rate is visible."""
    c0 = _first(runs)
    t = runs[c0]["t_s"]
    z0, z1 = zoom if zoom is not None else zoom_window(t_grasp, t)
    fig, axes = plt.subplots(
        4, 2, figsize=(12, 11), constrained_layout=True, gridspec_kw={"width_ratios": [2.2, 1]}
    )
    dt = float(t[1] - t[0]) if len(t) > 1 else float("nan")
    fig.suptitle(
        f"Fig. 12  Control torques, every sample (dt = {dt * 1e3:g} ms); right: "
        f"{(z1 - z0) * 1e3:.0f} ms zoom, one marker per sample"
    )
    for row, j in enumerate(JOINT_NAMES):
        full, zax = axes[row]
        for c in _order(runs):
            s = runs[c]
            ts, u = s["t_s"], s[f"u_{j}"]
            full.plot(
                ts, u, STYLE.get(c, "-"), color=COLOR.get(c), lw=0.7, label=f"u, {LABEL.get(c, c)}"
            )
            w = (ts >= z0 - 1e-12) & (ts <= z1 + 1e-12)
            zax.plot(ts[w], u[w], STYLE.get(c, "-"), color=COLOR.get(c), lw=0.7, marker=".", ms=3)
            if c == "pi_pd":
                for part, col, lab in (
                    ("u_pd", "tab:olive", "PD part"),
                    ("u_pi", "tab:purple", "PI part"),
                    ("u_ff", "tab:brown", "grip feed-forward"),
                ):
                    if part == "u_ff" and not np.any(s[f"u_ff_{j}"] != 0.0):
                        continue
                    full.plot(ts, s[f"{part}_{j}"], color=col, lw=0.6, label=f"PI+PD: {lab}")
                    zax.plot(ts[w], s[f"{part}_{j}"][w], color=col, lw=0.6, marker=".", ms=2)
        _mark_grasp(full, t_grasp)
        full.axvspan(z0, z1, color="0.85", zorder=0)
        full.set_title(JOINT_LABEL[j])
        full.set_ylabel("torque (N m)")
        zax.set_title(f"{JOINT_LABEL[j]}, {z0:.3f}-{z1:.3f} s")
        full.legend(loc="best", fontsize=7)
    axes[-1, 0].set_xlabel("time t (s)")
    axes[-1, 1].set_xlabel("time t (s)")
    return fig


def save_all(
    runs: Mapping,
    out_dir: str | Path,
    *,
    robot: RobotParams,
    mg_over_2mu: float,
    events: Mapping | None = None,
    closed_chain: bool = False,
    t_grasp: float | None = None,
    mujoco: bool = False,
) -> dict[str, Path]:
    """Write the six figures as ``out_dir/<name>.png``; returns {name: path} in figure order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    makers = {
        "fig07_disturbances": lambda: fig7_disturbances(runs, t_grasp),
        "fig08_tip_paths": lambda: fig8_tip_paths(runs, robot),
        "fig09_joint_angles": lambda: fig9_joint_angles(runs, t_grasp),
        "fig10_tracking_errors": lambda: fig10_tracking_errors(runs, t_grasp),
        "fig11_interaction_forces": lambda: fig11_forces(
            runs,
            mg_over_2mu,
            events,
            closed_chain,
            t_grasp,
            mujoco=mujoco,
            weight_N=robot.load_mass * robot.g,
        ),
        "fig12_control_torques": lambda: fig12_torques(runs, t_grasp),
    }
    paths = {}
    for name, make in makers.items():
        fig = make()
        path = out_dir / f"{name}.png"
        fig.savefig(path)
        plt.close(fig)
        paths[name] = path
    return paths
