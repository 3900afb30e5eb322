"""The closed-chain grasp with grip-force control off and on, compared.

    python examples/grip_off_on.py                          # closed_chain, the full 4 s scenario
    python examples/grip_off_on.py --t-end 2.5 --out /tmp/grip
    python examples/grip_off_on.py --plant mujoco           # the MuJoCo contact model

Two runs with ``dualarm_engine.simulate`` of PI+PD on a physical plant model (``dualarm-run
--engine inprocess --grip off`` and ``--grip on``), a markdown table of the key metrics
(``dualarm_reporting.table``; also ``OUT/grip_off_on.md``) and the grip figure
(``OUT/fig_grip_control.png``). Without grip-force control nothing controls the internal force:
the friction margin goes negative at the grasp and the load slips; with it the grasp holds
(docs/controller.md, docs/results.md). The grasp starts at t_grasp = 2 s: a run must go beyond.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dualarm_engine import simulate
from dualarm_reporting import save_grip_figure, table


def load_error_m(sim) -> float:
    """The largest distance of the load from its reference after the grasp, m."""
    after = sim.t >= sim.config.task.t_grasp
    dx = sim["load_x_m"][after] - sim["load_ref_x_m"][after]
    dy = sim["load_y_m"][after] - sim["load_ref_y_m"][after]
    return float(np.hypot(dx, dy).max()) if after.any() else float("nan")


def squeeze_N(sim) -> float:
    """The squeeze (F1 + F2) / 2 at t_end, N (negative: the tips pull on the load)."""
    return float(0.5 * (sim["F1_N"][-1] + sim["F2_N"][-1]))


def shear_rms_N(sim) -> float:
    """The rms internal shear (Fs1y - Fs2y) / 2 while grasped, N: the force that makes it slip."""
    g = sim["grasped"] > 0.5
    shear = 0.5 * (sim["Fs1y_N"][g] - sim["Fs2y_N"][g])
    return float(np.sqrt(np.mean(shear**2))) if g.any() else float("nan")


#: The table's rows: label (unit in it), the value of a run.
METRICS = [
    ("min friction margin N", lambda s: s.metrics["min_friction_margin_N"]),
    ("slip events", lambda s: s.metrics["slip_events"]),
    ("first slip t s", lambda s: s.metrics["first_slip_t_s"]),
    ("grasp held", lambda s: s.metrics["grasp_held"]),
    ("squeeze at t_end N", squeeze_N),
    ("internal shear rms N", shear_rms_N),
    ("max load error m", load_error_m),
    ("load drop m", lambda s: s.metrics["load_drop_m"]),
    ("max abs e(t_end) rad", lambda s: max(s.metrics["final_abs_error_rad"])),
    ("squeeze rel rms error", lambda s: s.metrics.get("grip", {}).get("squeeze_rel_rms_error")),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", choices=("closed_chain", "mujoco"), default="closed_chain")
    ap.add_argument("--t-end", type=float, default=None, help="end time, s (default: 4 s)")
    ap.add_argument("--out", type=Path, default=Path("results/examples/grip_off_on"))
    args = ap.parse_args(argv)

    off, on = (
        simulate("paper", args.plant, "pi_pd", grip=g, t_end_s=args.t_end) for g in (False, True)
    )
    rows = [[label, *(value(s) for s in (off, on))] for label, value in METRICS]
    lines = table(["metric", f"{off.name} (grip off)", f"{on.name} (grip on)"], rows, "lrr")
    args.out.mkdir(parents=True, exist_ok=True)
    title = f"{args.plant} plant model, PI+PD, t_end {off.config.task.t_end:g} s"
    (args.out / "grip_off_on.md").write_text("\n".join([f"# {title}", "", *lines]) + "\n")
    cfg = on.config
    fig = save_grip_figure(
        {off.name: off.series, on.name: on.series},
        args.out,
        cfg.robot,
        cfg.task,
        cfg.grip.safety_factor,
    )
    print(title)
    print("\n".join(lines))
    for path in fig.values():
        print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
