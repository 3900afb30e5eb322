"""What the mujoco plant's slip events under grip control are (docs/results.md, "MuJoCo").

    python -m tools.mujoco_grip_contacts [-p NODE.KEY:=VALUE ...] [--grip off] [--params FILE ...]

(NODE: plant, grip_controller, disturbance, ...; e.g. -p plant.mujoco_timestep_s:=0.0000625)

Runs the paper scenario (noise and spring on, PI+PD) on the mujoco plant with grip-force control
in the engine's step-wise loop (``engine.stepwise``), and watches every physics step
(``mujoco_timestep_s``) of the grasp as well as every control sample:

* per tip, the physics steps on which it has no contact with the load, and the control samples on
  which it has none (the plant's friction margin counts such a tip as 0, so the margin is 0 there);
* for every slip event (tangential speed at a control sample above ``mujoco_slip_speed_m_s``):
  whether that tip had lost contact on one of the physics steps just before, its penetration and
  normal force on the sample, and how much of the friction cone it used;
* per tip, the tangential speed's median and maximum over the samples with contact, and the cone
  use on the samples above the slip speed.

Not a test; the numbers are the ones docs/results.md quotes.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from dualarm_engine.inprocess import Components, add_cli_overrides, node_overrides, stepwise

from dualarm_msgs_util.param_files import default_param_files


class _Watched:
    """The mujoco module with ``mj_step`` recording each tip's contact after every physics step."""

    def __init__(self, mj, plant, log: list):
        self._mj, self._plant, self._log = mj, plant, log

    def __getattr__(self, name):
        return getattr(self._mj, name)

    def mj_step(self, m, d):
        self._mj.mj_step(m, d)
        self._log.append(tip_contacts(self._plant))


def tip_contacts(plant) -> list[tuple[bool, float]]:
    """Per tip: (touching the load, deepest penetration m) at the plant's current data."""
    d = plant.d
    out = [[False, 0.0], [False, 0.0]]
    for c in range(d.ncon):
        g1, g2 = int(d.contact.geom[c, 0]), int(d.contact.geom[c, 1])
        other = g2 if g1 == plant._load_geom else g1 if g2 == plant._load_geom else -1
        if other in plant._tip_geoms:
            rec = out[plant._tip_geoms.index(other)]
            rec[0] = True
            rec[1] = max(rec[1], -float(d.contact.dist[c]))
    return [tuple(r) for r in out]


def study(overrides: dict, grip: bool = True, params: list | None = None) -> dict:
    files = [*default_param_files("paper", "mujoco"), *(params or [])]
    comp = Components.from_files(files, overrides, grip=grip)
    robot = comp.robot
    physics: list = []
    samples, events = [], []
    for st in stepwise(comp, events):
        plant, s = st.plant, st.state
        inter = plant.interaction(st.tau, st.dist.total)
        if s.grasped:
            cs = plant._contacts
            samples.append(
                {
                    "k": st.k,
                    "t": st.t,
                    "margin": inter.friction_margin,
                    "touch": [cs[i][0] for i in (0, 1)],
                    "N": [cs[i][2] for i in (0, 1)],
                    "T": [cs[i][3] for i in (0, 1)],
                    "speed": [cs[i][4] for i in (0, 1)],
                    "pen": [p for _, p in tip_contacts(plant)],
                    "phys_before": physics[-plant.n_physics :],
                }
            )
            if plant._mj.__class__ is not _Watched:  # from the grasp on: its physics steps
                plant._mj = _Watched(plant._mj, plant, physics)
    mu = robot.mu
    slip_t = [e["t_s"] for e in events if e["kind"] == "slip"]
    out = {
        "grasped_samples": len(samples),
        "physics_steps": len(physics),
        "slip_events": len(slip_t),
        "drop": any(e["kind"] == "drop" for e in events),
        "margin_le_0_samples": sum(1 for x in samples if not x["margin"] > 0.0),
        "first_margin_le_0_t": next((x["t"] for x in samples if not x["margin"] > 0.0), None),
        "slips": [],
    }
    for i in (0, 1):
        out[f"tip{i + 1}_physics_steps_without_contact"] = sum(1 for p in physics if not p[i][0])
        out[f"tip{i + 1}_samples_without_contact"] = sum(1 for x in samples if not x["touch"][i])
        sp = np.array([x["speed"][i] for x in samples if x["touch"][i]])
        out[f"tip{i + 1}_speed_median_mm_s"] = float(np.median(sp) * 1e3)
        out[f"tip{i + 1}_speed_max_mm_s"] = float(sp.max() * 1e3)
    slip_speed = comp.plant_params.mujoco_slip_speed_m_s
    by_t = {round(x["t"], 9): x for x in samples}
    for ts in slip_t:
        x = by_t.get(round(ts, 9))
        if x is None:
            continue
        i = int(np.argmax(x["speed"]))
        lost_before = [not p[i][0] for p in x["phys_before"]]
        out["slips"].append(
            {
                "t": ts,
                "tip": i + 1,
                "speed_mm_s": x["speed"][i] * 1e3,
                "lost_contact_on_physics_steps_before": sum(lost_before),
                "penetration_um": x["pen"][i] * 1e6,
                "N": x["N"][i],
                "cone_use": x["T"][i] / (mu * x["N"][i]) if x["N"][i] > 0 else math.nan,
            }
        )
    above = [
        (x["T"][i] / (mu * x["N"][i]))
        for x in samples
        for i in (0, 1)
        if x["touch"][i] and x["speed"][i] > slip_speed and x["N"][i] > 0
    ]
    out["cone_use_max_above_slip_speed"] = max(above) if above else None
    pens = [x["pen"][i] for x in samples for i in (0, 1) if x["touch"][i]]
    out["penetration_median_um"] = float(np.median(pens) * 1e6)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-p", action="append", default=[], metavar="NODE.KEY:=VALUE")
    ap.add_argument("--grip", choices=("on", "off"), default="on")
    ap.add_argument("--params", action="append", default=[], help="params file after the defaults")
    a = ap.parse_args(argv)
    grip = a.grip == "on"
    ov = node_overrides("mujoco", "pi_pd", None, grip=grip)
    try:
        add_cli_overrides(ov, a.p)
    except ValueError as e:
        ap.error(str(e))
    r = study(ov, grip, a.params)
    for key, val in r.items():
        if key.startswith("_") or key == "slips":
            continue
        print(f"{key}: {val:.4g}" if isinstance(val, float) else f"{key}: {val}")
    for s in r["slips"]:
        print(
            f"slip t={s['t']:.4f} s tip {s['tip']}: {s['speed_mm_s']:.2f} mm/s, contact lost on "
            f"{s['lost_contact_on_physics_steps_before']} of the physics steps before, "
            f"penetration {s['penetration_um']:.3f} um, N {s['N']:.1f} N, "
            f"cone use {s['cone_use']:.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
