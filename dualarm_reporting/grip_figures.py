"""The grip-force control figure of a run: squeeze against its target, internal shear, friction
margin, with grip control on and off (``dualarm-run --grip both``). No rclpy.

Drawn from the time series only (every sample, nothing averaged): the squeeze (F1 + F2)/2 and
the shear (Fs1y - Fs2y)/2 are the true contact forces of the plant. The target of a run without
grip control is drawn as s F_req of the reference motion (the minimum-grip squeeze times the
default safety factor), what the grip controller would have aimed at without noise allowance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from dualarm_fuzzy_control.grip_control import required_squeeze
from dualarm_fuzzy_control.params import GripParams
from dualarm_model.load_reference import LoadReference
from dualarm_msgs_util.names import GRIP_SUFFIX
from dualarm_msgs_util.robot import RobotParams, TaskParams

from .figures import plt

#: Figure name and caption (``figures/<name>.png``).
GRIP_FIGURE = "fig_grip_control"
GRIP_CAPTION = (
    "Grip-force control: squeeze (F1 + F2)/2 against its target, internal shear "
    "(Fs1y - Fs2y)/2 and friction margin, grip control on and off"
)


def grip_runs(runs: Mapping) -> list[tuple[str, str | None]]:
    """(run with grip control, the same controller's run without it or None) pairs of ``runs``."""
    out = []
    for name in runs:
        if name.endswith(GRIP_SUFFIX):
            base = name[: -len(GRIP_SUFFIX)]
            out.append((name, base if base in runs else None))
    return out


def fig_grip(runs: Mapping, robot: RobotParams, task: TaskParams, safety_factor: float):
    """The figure (3 rows: squeeze and target, shear, margin) for every grip run of ``runs``
    ({name: series}); ``safety_factor`` s draws the target of runs without grip control."""
    pairs = grip_runs(runs)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ref = LoadReference(task)
    for on, off in pairs:
        for name, ls in ((on, "-"), (off, "--")):
            if name is None:
                continue
            s = runs[name]
            t = s["t_s"]
            g = s["grasped"] > 0.5
            sq = np.where(g, 0.5 * (s["F1_N"] + s["F2_N"]), np.nan)
            sh = np.where(g, 0.5 * (s["Fs1y_N"] - s["Fs2y_N"]), np.nan)
            margin = np.where(g, s["friction_margin_N"], np.nan)
            label = "grip on" if name == on else "grip off"
            axes[0].plot(t, sq, ls, lw=0.8, label=f"{name}: squeeze ({label})")
            if name == on:
                des = np.where(g, s["squeeze_des_N"], np.nan)
                axes[0].plot(t, des, "k-", lw=1.2, label=f"{name}: target F_des")
                req = np.where(g, s["squeeze_req_N"], np.nan)
                axes[0].plot(t, req, "k:", lw=1.2, label="F_req (friction cones, minimum)")
            else:
                des = np.array(
                    [safety_factor * required_squeeze(robot, ref.acceleration(x)) for x in t]
                )
                axes[0].plot(
                    t,
                    np.where(g, des, np.nan),
                    "k--",
                    lw=0.8,
                    label=f"s F_req, s = {safety_factor:g}",
                )
            axes[1].plot(t, sh, ls, lw=0.8, label=f"{name} ({label})")
            axes[2].plot(t, margin, ls, lw=0.8, label=f"{name} ({label})")
    axes[0].set_ylabel("squeeze (N)")
    axes[1].set_ylabel("internal shear (N)")
    axes[2].set_ylabel("friction margin (N)")
    axes[2].axhline(0.0, color="red", lw=1.0)
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.axvline(task.t_grasp, color="grey", lw=0.8, ls=":")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    t0 = task.t_grasp - 0.05
    axes[2].set_xlim(t0, task.t_end)
    # the engagement transient of the target can be tall: scale the squeeze axis to what follows
    late = [runs[on]["squeeze_des_N"][runs[on]["t_s"] >= task.t_grasp + 0.05] for on, _ in pairs]
    if late and all(len(x) for x in late):
        axes[0].set_ylim(min(0.0, axes[0].get_ylim()[0]), 1.5 * max(float(x.max()) for x in late))
    fig.suptitle(GRIP_CAPTION, fontsize=10)
    fig.tight_layout()
    return fig


def save_grip_figure(
    runs: Mapping,
    out_dir: str | Path,
    robot: RobotParams,
    task: TaskParams,
    safety_factor: float | None = None,
) -> dict[str, Path]:
    """``out_dir/fig_grip_control.png`` when ``runs`` has a grip run; {name: path} (or {})."""
    if not grip_runs(runs):
        return {}
    s = GripParams.default().safety_factor if safety_factor is None else safety_factor
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = fig_grip(runs, robot, task, s)
    path = out_dir / f"{GRIP_FIGURE}.png"
    fig.savefig(path)
    plt.close(fig)
    return {GRIP_FIGURE: path}
