"""A robustness sweep on a Dask LocalCluster: random payloads, friction, noise and springs.

    python examples/robustness_sweep.py                                 # 50 runs of 4 s
    python examples/robustness_sweep.py --runs 6 --t-end 0.5 --out /tmp/sweep
    python examples/robustness_sweep.py --grip                          # grip-force control on

The spec is ``docs/sweeps/robustness.yaml`` (closed-chain plant, PI+PD; docs/sweep.md) with
``--runs`` random samples in place of its 200. A ``LocalCluster`` of ``--workers`` single-threaded
worker processes runs them (``dualarm_studies.run_sweep``: one in-process run per task, exactly
a ``dualarm-run --engine inprocess`` run), rows go to ``OUT/results.csv`` as they finish, and
``dualarm_studies.build_summary`` writes ``OUT/summary.md`` with its figures. To use a cluster of
your own, pass its scheduler's address to ``Client`` instead. The same command with the same
options resumes an interrupted sweep; other options need another ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from dask.distributed import Client, LocalCluster

from dualarm_studies import SpecError, build_summary, load_spec, run_sweep

SPEC = Path(__file__).resolve().parents[1] / "docs" / "sweeps" / "robustness.yaml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=50, help="random samples (default 50)")
    ap.add_argument("--t-end", type=float, default=None, help="end time, s (default: 4 s)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--grip", action="store_true", help="grip-force control on")
    ap.add_argument("--out", type=Path, default=Path("results/examples/robustness_sweep"))
    args = ap.parse_args(argv)

    try:
        spec = load_spec(SPEC)
        spec = dataclasses.replace(
            spec, samples=args.runs, t_end=args.t_end or spec.t_end, grip=args.grip
        )
        # a real scheduler and worker processes, one thread each (a run holds the GIL)
        with (
            LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,  # logging.ERROR
            ) as cluster,
            Client(cluster) as client,
        ):
            rows = run_sweep(spec, args.out, client, progress=sys.stderr.isatty())
    except SpecError as exc:  # e.g. OUT holds a sweep with other options
        print(f"robustness_sweep: error: {exc}", file=sys.stderr)
        return 2
    ok = [r for r in rows if r["status"] == "ok"]
    held = sum(bool(r["grasp_held"]) for r in ok)
    print(f"{len(rows)} runs, {len(ok)} ok, {len(rows) - len(ok)} failed; grasp held in {held}")
    print(f"summary: {build_summary(args.out)}")
    print(f"results: {args.out / 'results.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
