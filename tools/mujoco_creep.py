"""The creep study of docs/plant.md ("mujoco" model): how far a load that should hold sinks.

    python -m tools.mujoco_creep

Arms PD-held at the grasp pose (kp 3000 N m/rad, kd 150 N m s/rad) plus a squeeze f per tip
(J^T h), the support removed at t = 0.1 s; prints, per contact/solver setting, how far the load
sinks in the next second, how far it moves in the plane, the normal forces, the tip separation
minus d1 (negative: the tips are pressed into the load) and the events. Not a
test (tests/sim/test_mujoco_plant.py asserts the default row).
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from dualarm_model.kinematics import ik, jacobian
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_sim.params import PlantParams
from dualarm_sim.plants import make_plant

MUJOCO_DEFAULT_CONTACT = {
    "mujoco_solref": (0.02, 1.0),
    "mujoco_solimp": (0.9, 0.95, 0.001, 0.5, 2.0),
}
CASES = (
    ("the defaults", 30.0, {}),
    ("no noslip", 30.0, {"mujoco_noslip_iterations": 0}),
    ("no noslip, impratio 1", 30.0, {"mujoco_noslip_iterations": 0, "mujoco_impratio": 1.0}),
    ("MuJoCo's default solref/solimp", 30.0, MUJOCO_DEFAULT_CONTACT),
    (
        "MuJoCo's defaults (+ impratio 1, no noslip, condim 3)",
        30.0,
        {
            **MUJOCO_DEFAULT_CONTACT,
            "mujoco_noslip_iterations": 0,
            "mujoco_impratio": 1.0,
            "mujoco_condim": 3,
        },
    ),
    ("the defaults, squeeze 184 N", 184.0, {}),
)


def hold(f: float, settings: dict, seconds: float = 1.0) -> dict:
    """Creep (m) of the load in ``seconds`` after the support goes, with squeeze ``f`` (N)."""
    robot = RobotParams.default()
    task = replace(TaskParams.default(), t_grasp=0.1, t_end=0.1 + seconds)
    p = make_plant(robot, task, replace(PlantParams(model="mujoco"), **settings))
    off = np.array([robot.d1 / 2, 0.0])
    lp = np.asarray(task.load_initial, dtype=float)
    qg = np.concatenate([ik(robot, 0, lp + off), ik(robot, 1, lp - off)])
    p.set_state(replace(p.state, q=qg, dq=np.zeros(4)))
    events, z_grasp = [], None
    for _k in range(task.n_steps):
        s = p.state
        u = 3000.0 * (qg - s.q) - 150.0 * s.dq
        for arm, h in ((0, (-f, 0.0)), (1, (f, 0.0))):
            u[2 * arm : 2 * arm + 2] += jacobian(robot, arm, s.q[2 * arm : 2 * arm + 2]).T @ h
        it = p.interaction(u, np.zeros(4))
        if z_grasp is None and s.t >= task.t_grasp:
            z_grasp = s.load_z
        events += p.step(u, np.zeros(4))
    s = p.state
    return {
        "creep_m": z_grasp - s.load_z,
        "in_plane_m": float(np.hypot(*(s.load_pos - lp))),
        "F1_N": it.F1,
        "F2_N": it.F2,
        "mismatch_x_m": float(it.mismatch[0]),
        "events": [e.kind for e in events],
    }


def main(argv=None) -> int:
    print(
        f"{'settings':<56} {'creep in 1 s':>12} {'in plane':>10} {'F1 = F2':>9} "
        f"{'tips - d1':>10}  events"
    )
    for name, f, settings in CASES:
        r = hold(f, settings)
        print(
            f"{name:<56} {r['creep_m']:>10.3g} m {r['in_plane_m']:>8.2g} m {r['F1_N']:>7.2f} N "
            f"{r['mismatch_x_m']:>8.2g} m  " + ", ".join(r["events"])
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
