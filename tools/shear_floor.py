"""How low the closed chain's internal shear can go under grip control (docs/results.md).

    python -m tools.shear_floor [-p NODE.KEY:=VALUE ...]

Runs the paper scenario (noise and spring on, PI+PD, dt from the params) on the closed-chain plant
with grip-force control (with its grasp file ``params/grasps/closed_chain.yaml``, as dualarm-run),
in the engine's step-wise loop (``engine.stepwise``), and splits the internal shear
S = (Fs1y - Fs2y)/2 of every grasped row from t_grasp + 0.3 s (the rows of the ``shear_rms_N``
metric) with ``plant.interaction`` at that row's state:

* ``noise``: what the row's own torque noise d_k puts in (with and without d_k); white, and a
  causal controller answers state k before d_k acts, so no controller removes it;
* ``joint``: what the joint loops' torques u_k and the spring alone put in (no grip torque, no
  noise): exogenous to the grip loop, whose internal-force torques do not change the motion;
* ``grip``: the grip torques' part, the rest.

Then the best linear one-step predictors of ``joint`` that a controller could run: from the last L
force readings alone (what the grip controller reads: joint + noise of the rows before, its own
command known), and from the state's joint errors, rates and angles instead; least squares fitted
on the run itself (in-sample: optimistic). Not a test.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from dualarm_engine.inprocess import Components, add_cli_overrides, node_overrides, stepwise
from dualarm_msgs_util.param_files import default_param_files

GRIP_SETTLE_S = 0.3


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def _shear(inter) -> float:
    return 0.5 * (inter.Fs1y - inter.Fs2y)


def split(overrides: dict) -> dict:
    """The shear's parts (N) per grasped row from t_grasp + 0.3 s, and the state features."""
    comp = Components.from_files(
        default_param_files("paper", "closed_chain"), overrides, grip=True
    )
    task = comp.task
    rows = []
    for st in stepwise(comp):
        plant, s, r, d, u, tau = st.plant, st.state, st.ref, st.dist, st.u, st.tau
        if s.grasped and st.t >= task.t_grasp + GRIP_SETTLE_S - 0.5 * task.dt:
            total = _shear(plant.interaction(tau, d.total))
            no_noise = _shear(plant.interaction(tau, d.total - d.noise))
            joint = _shear(plant.interaction(u, d.total - d.noise))
            rows.append(
                [total, total - no_noise, joint, *(r.q - s.q), *(r.dq - s.dq), *s.q, *s.dq]
            )
        plant.interaction(tau, d.total)  # the step integrates from the run's own interaction
    a = np.array(rows)
    return {"total": a[:, 0], "noise": a[:, 1], "joint": a[:, 2], "state": a[:, 3:], "dt": task.dt}


def _predictor_error(target, regressors) -> float:
    x = np.column_stack([*regressors, np.ones(len(target))])
    coef, *_ = np.linalg.lstsq(x, target, rcond=None)
    return _rms(target - x @ coef)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-p", action="append", default=[], metavar="NODE.KEY:=VALUE")
    a = ap.parse_args(argv)
    ov = node_overrides("closed_chain", "pi_pd", None, grip=True)
    try:
        add_cli_overrides(ov, a.p)
    except ValueError as e:
        ap.error(str(e))
    p = split(ov)
    total, noise, joint = p["total"], p["noise"], p["joint"]
    rest = total - noise
    floor = _rms(noise)
    print(f"rows from t_grasp + {GRIP_SETTLE_S} s: {len(total)} (dt {p['dt']} s)")
    print(f"shear RMS {_rms(total):.3f} N")
    corr = np.corrcoef(noise, rest)[0, 1]
    need = np.sqrt(max(0.0, 4.0 - floor**2))
    print(f"  the row's own torque noise: {floor:.3f} N (correlation with the rest {corr:.3f})")
    print(f"  the rest: {_rms(rest):.3f} N; below 2 N needs it below {need:.3f} N")
    print(
        f"  the joint loops' part alone (no grip, no noise): {_rms(joint):.3f} N; its change from "
        f"one row to the next {_rms(np.diff(joint)):.3f} N"
    )
    z = joint + noise  # a force reading with the grip's own command taken out
    for n in (20, 200):
        lagged = [z[n - 1 - i : len(z) - 1 - i] for i in range(n)]
        e = _predictor_error(joint[n:], lagged)
        print(
            f"  best linear predictor of it from the last {n} readings: error {e:.3f} N "
            f"-> shear RMS at best {np.hypot(floor, e):.3f} N"
        )
    e = _predictor_error(joint, list(p["state"].T))
    print(
        f"  from the state's joint errors, rates and angles at k instead: error {e:.3f} N "
        f"-> {np.hypot(floor, e):.3f} N"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
