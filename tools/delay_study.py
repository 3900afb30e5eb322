"""The delay study of docs/results.md ("Tuning for one update of delay"): PI+PD on a robot that
applies each command N updates late, for ``paper_1khz`` and ``paper_1khz_robot``.

    python -m tools.delay_study [--delays 0 1 2 3] [--scenarios paper_1khz paper_1khz_robot]
                                [--plants paper closed_chain] [--controller pi_pd]
                                [--no-disturbances] [--out results/delay_study]

Each run is the scenario's full task in process (``dualarm_engine.inprocess.run_delayed``, the
cores of the engine in ``dualarm_hardware.free_running.delayed_loop``; delay 0 is the lockstep
engine's run, bit for bit), noise and elastic element on unless ``--no-disturbances``. Per run:
the max abs(e) over the joints in the approach (t < t_grasp) and the transport, the largest
checked torque step (``metrics.chatter_metrics``), the limit-cycle flag, max abs(e(t_end)) and
the peak torque. Then, per scenario and delay, what ``dualarm-margins --delay-updates N`` says
(each joint's linearised loop; the worst joint). Prints markdown; ``--out`` gets ``study.md`` and
``study.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from dualarm_engine.inprocess import Components, node_overrides, run_delayed
from dualarm_studies.margins import (
    delay_margin,
    delayed_loop_matrix,
    gain_margin,
    joint_margins,
    linear_gains,
    spectral_radius,
)
from dualarm_engine.metrics import run_metrics
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_reporting.markdown import table


def run_one(scenario: str, plant: str, controller: str, delay: int, disturbances: bool) -> dict:
    ov = node_overrides(plant, controller)
    if not disturbances:
        ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    comp = Components.from_files(default_param_files(scenario, plant), ov)
    res = run_delayed(comp, delay)
    m = run_metrics(res.series, res.events, comp.task)
    return {
        "scenario": scenario,
        "plant": plant,
        "controller": controller,
        "delay_updates": delay,
        "approach_max_abs_error_rad": m["max_abs_error_rad"]["approach"],
        "transport_max_abs_error_rad": m["max_abs_error_rad"]["transport"],
        "max_abs_torque_step_checked_Nm": m["max_abs_torque_step_checked_Nm"],
        "limit_cycle": m["limit_cycle"],
        "final_abs_error_rad": m["final_abs_error_rad"],
        "max_abs_torque_Nm": m["max_abs_torque_Nm"],
        "wall_s": res.wall_s,
    }


def margins_of(scenario: str, controller: str, delay: int) -> dict:
    """The linearised loop of every joint with ``delay`` updates (dualarm-margins)."""
    from dualarm_trajectory.reference import TrajectoryGenerator

    comp = Components.from_files(default_param_files(scenario), node_overrides(None, controller))
    traj = TrajectoryGenerator(comp.robot, comp.task, comp.trajectory_params)
    ms = joint_margins(comp.robot, comp.task, comp.controller_params, traj)
    g0 = linear_gains(comp.controller_params[0])
    out = {}
    for j, (p, m) in enumerate(zip(comp.controller_params, ms)):
        g = linear_gains(p, (g0.s_e, g0.s_de))
        args = (g, m.inertia_free_kg_m2, float(comp.robot.b[j]), p.dt)
        out[m.joint] = {
            "spectral_radius": spectral_radius(delayed_loop_matrix(*args, delay)),
            "gain_margin": gain_margin(*args, delay),
            "delay_margin_updates": delay_margin(*args),
        }
    return out


def tables(rows: list[dict], margins: dict, base: float) -> list[str]:
    lines = table(
        (
            "scenario",
            "plant",
            "delay (updates)",
            "max abs(e) approach (rad)",
            "x lockstep `paper_1khz`",
            "max abs(e) transport (rad)",
            "largest checked torque step (N m)",
            "limit cycle",
            "max abs(e(4 s)) (rad)",
            "peak abs(u) (N m)",
        ),
        [
            (
                f"`{r['scenario']}`",
                r["plant"],
                r["delay_updates"],
                f"{max(r['approach_max_abs_error_rad']):.3g}",
                f"{max(r['approach_max_abs_error_rad']) / base:.2f}",
                f"{max(r['transport_max_abs_error_rad']):.3g}",
                f"{max(r['max_abs_torque_step_checked_Nm']):.1f}",
                bool(r["limit_cycle"]),
                f"{max(r['final_abs_error_rad']):.2g}",
                f"{max(r['max_abs_torque_Nm']):.0f}",
            )
            for r in rows
        ],
    )
    worst_rows = []
    for (sc, d), per in margins.items():
        j = min(per, key=lambda k: (per[k]["gain_margin"], -per[k]["spectral_radius"]))
        w = per[j]
        dm = w["delay_margin_updates"]
        gm = "none (unstable)" if w["spectral_radius"] >= 1.0 else f"{w['gain_margin']:.2f}"
        worst_rows.append(
            (f"`{sc}`", d, j, f"{w['spectral_radius']:.4f}", gm, "> 50" if dm is None else dm)
        )
    lines += [""]
    lines += table(
        (
            "scenario",
            "delay (updates)",
            "worst joint",
            "spectral radius",
            "gain margin",
            "delay margin (updates, that joint)",
        ),
        worst_rows,
    )
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="delay_study", description=__doc__.split("\n\n")[0])
    p.add_argument("--delays", type=int, nargs="+", default=[0, 1, 2, 3])
    p.add_argument("--scenarios", nargs="+", default=["paper_1khz", "paper_1khz_robot"])
    p.add_argument("--plants", nargs="+", default=["paper", "closed_chain"])
    p.add_argument("--controller", choices=("pi_pd", "pd"), default="pi_pd")
    p.add_argument("--no-disturbances", action="store_true", help="noise and elastic element off")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for sc in a.scenarios:
        for plant in a.plants:
            for d in a.delays:
                rows.append(run_one(sc, plant, a.controller, d, not a.no_disturbances))
                print(
                    f"# {sc} {plant} delay {d}: {time.perf_counter() - t0:.0f} s", file=sys.stderr
                )
    margins = {(sc, d): margins_of(sc, a.controller, d) for sc in a.scenarios for d in a.delays}
    # the reference of the targets: paper_1khz's lockstep max approach error, paper model
    base_row = run_one("paper_1khz", "paper", a.controller, 0, not a.no_disturbances)
    base = max(base_row["approach_max_abs_error_rad"])
    lines = tables(rows, margins, base)
    lines += [
        "",
        f"Lockstep `paper_1khz`, paper model: max abs(e) approach {base:.4g} rad "
        f"(per joint {', '.join(f'{x:.3g}' for x in base_row['approach_max_abs_error_rad'])}; "
        f"joints {', '.join(JOINT_NAMES)}); controller {a.controller}, disturbances "
        f"{'off' if a.no_disturbances else 'on'}; {time.perf_counter() - t0:.0f} s.",
    ]
    text = "\n".join(lines)
    print(text)
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "study.md").write_text(text + "\n")
        doc = {
            "controller": a.controller,
            "disturbances": not a.no_disturbances,
            "lockstep_paper_1khz_approach_max_abs_error_rad": base,
            "runs": rows,
            "margins": [{"scenario": sc, "delay_updates": d, "joints": per}
                        for (sc, d), per in margins.items()],
        }  # fmt: skip
        (a.out / "study.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
