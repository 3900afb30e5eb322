"""The grip controller's command decoupling gain kappa in both contact models (docs/results.md).

    python -m tools.decoupling_study [--kappa 0 0.5 1] [-p NODE.KEY:=VALUE ...]

For each kappa (``grip_controller.command_decoupling_gain``) runs the paper scenario (noise and
spring on, PI+PD, dt from the params) with grip-force control on the closed-chain and the MuJoCo
plant, in-process, and prints the grip issue's criteria: held, slip events, the smallest friction
margin, the squeeze's RMS error against F_des and the internal shear RMS from t_grasp + 0.3 s, the
largest final joint error, the chatter flag; for MuJoCo also the load's largest yaw (the turn
about the vertical that the rigid model rules out) over the grasp, read from the physics state.
Both plants run with the node files' defaults (not the closed chain's grasp file), so kappa is
the only thing that changes. Not a test.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from dualarm_engine.inprocess import (
    Components,
    add_cli_overrides,
    node_overrides,
    run_inprocess,
    stepwise,
)
from dualarm_engine.metrics import run_metrics
from dualarm_reporting.markdown import table
from dualarm_msgs_util.param_files import default_param_files

KAPPAS = (0.0, 0.3, 0.6, 0.8, 0.9, 1.0)


def _components(model: str, kappa: float, extra: list[str]) -> Components:
    ov = node_overrides(model, "pi_pd", None, grip=True)
    add_cli_overrides(ov, extra)
    ov.setdefault("grip_controller", {})["command_decoupling_gain"] = float(kappa)
    return Components.from_files(default_param_files(), ov, grip=True)


def load_yaw(comp: Components) -> tuple[float, float]:
    """(largest |yaw| (rad) of the MuJoCo load while grasped, the time (s) it was reached)."""
    best, t_best = 0.0, math.nan
    for st in stepwise(comp):
        if not st.state.grasped:
            continue
        p = st.plant
        qw, _, _, qz = p.d.qpos[p._lq + 3 : p._lq + 7]
        yaw = abs(2.0 * math.atan2(qz, qw))
        if yaw > best:
            best, t_best = yaw, st.t
    return best, t_best


def study(kappa: float, model: str, extra: list[str]) -> dict:
    comp = _components(model, kappa, extra)
    res = run_inprocess(comp)
    m = run_metrics(res.series, res.events, comp.task)
    g = m["grip"]
    row = {
        "held": m["grasp_held"],
        "slips": m["slip_events"],
        "margin_N": m["min_friction_margin_N"],
        "squeeze_rms": g["squeeze_rel_rms_error"],
        "shear_rms_N": g["shear_rms_N"],
        "max_e_rad": max(m["final_abs_error_rad"]),
        "chatter": m["limit_cycle"],
    }
    if model == "mujoco":
        row["yaw_rad"], row["yaw_t_s"] = load_yaw(comp)
    return row


def _fmt(v) -> str:
    if v is None:
        return "--"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(v)
    return f"{v:.4g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kappa", type=float, nargs="+", default=list(KAPPAS))
    ap.add_argument("-p", action="append", default=[], metavar="NODE.KEY:=VALUE")
    a = ap.parse_args(argv)
    if any(not 0.0 <= k <= 1.0 for k in a.kappa):
        ap.error(f"--kappa {a.kappa}: each in [0, 1] (command_decoupling_gain)")
    try:
        add_cli_overrides({}, a.p)
    except ValueError as e:
        ap.error(str(e))
    cols = ["held", "slips", "margin_N", "squeeze_rms", "shear_rms_N", "max_e_rad", "chatter"]
    header = ["plant", "kappa"] + cols + ["largest load yaw (mrad, at s)"]
    print("\n".join(table(header, [])), flush=True)
    for model in ("closed_chain", "mujoco"):
        for kappa in a.kappa:
            r = study(kappa, model, a.p)
            yaw = (
                f"{1e3 * r['yaw_rad']:.1f} at {r['yaw_t_s']:.3f}"
                if "yaw_rad" in r
                else "0 (rigid)"
            )
            row = [model, f"{kappa:g}"] + [_fmt(r[c]) for c in cols] + [yaw]
            print(table(header, [row])[-1], flush=True)  # one row per study, as it ends
    return 0


if __name__ == "__main__":
    sys.exit(main())
