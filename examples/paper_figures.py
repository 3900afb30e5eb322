"""The paper's figures (Figs. 7-12), in-process: PI+PD and PD-only on the paper's plant model.

    python examples/paper_figures.py                              # the full 4 s scenario
    python examples/paper_figures.py --t-end 1.0 --out /tmp/figs  # a shorter run

Runs both controllers with ``dualarm_engine.simulate`` (the runs ``dualarm-run --engine
inprocess --plant paper`` makes), draws the six figures with ``dualarm_reporting.save_all`` (as
``dualarm-report`` draws them) into ``OUT/figures/`` and prints each controller's final tracking
error. The paper's claim: PI+PD brings every joint error to about zero by t_end, PD-only keeps a
steady-state error (docs/results.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dualarm_engine import simulate
from dualarm_reporting import save_all, table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=None, help="end time, s (default: 4 s)")
    ap.add_argument("--out", type=Path, default=Path("results/examples/paper_figures"))
    args = ap.parse_args(argv)

    sims = {c: simulate("paper", "paper", c, t_end_s=args.t_end) for c in ("pi_pd", "pd")}
    cfg = sims["pi_pd"].config
    figures = save_all(
        {c: s.series for c, s in sims.items()},
        args.out / "figures",
        robot=cfg.robot,
        mg_over_2mu=cfg.robot.min_grip_force_N,  # the paper's minimum squeeze Mg / (2 mu), N
        events={c: list(s.events) for c, s in sims.items()},
        t_grasp=cfg.task.t_grasp,
    )
    rows = [
        [c, max(s.metrics["final_abs_error_rad"]), max(s.metrics["rms_error_rad"])]
        for c, s in sims.items()
    ]
    print("\n".join(table(["controller", "max |e(t_end)| rad", "max rms e rad"], rows, "lrr")))
    for path in figures.values():
        print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
