"""``make bench``: wall time of the 4 s paper task at dt = 1 ms (paper_1khz), per engine; no test.

    python -m tools.bench [--out DIR] [--repeat N] [--plant paper] [--controller pi_pd]

Engines: the in-process loop; the ROS graph in lockstep as separate processes (the issue's design
target: no more than 4 s of wall time for the 4 s scenario on the 2-core machine); the same graph
composed in one process. ``loop_wall_s`` is sim time 0 -> t_end (what the target is about);
``total_wall_s`` adds start-up, connection and shutdown. Results go to ``DIR/bench.json`` and a
table on stdout. Every ROS run is checked bit-identical to the in-process one, so a fast but wrong
configuration cannot look good.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dualarm_msgs_util.param_files import default_param_files

from dualarm_bringup.engine import Components, node_overrides, run_inprocess

TARGET_S = 4.0


def _same(a: dict, b: dict) -> float:
    """Largest absolute difference of two series (inf if shapes or NaN positions differ)."""
    worst = 0.0
    for c in a:
        x, y = np.asarray(a[c]), np.asarray(b[c])
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            return float("inf")
        m = ~np.isnan(x) & (x != y)  # equal values (infinities too) differ by 0
        if m.any():
            worst = max(worst, float(np.max(np.abs(x[m] - y[m]))))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--plant", default="paper")
    ap.add_argument("--controller", default="pi_pd")
    a = ap.parse_args(argv)
    from dualarm_bringup.orchestrator import run_ros_graph

    files = default_param_files("paper_1khz")  # 4000 steps of 1 ms: the target's scenario
    ov = node_overrides(a.plant, a.controller)
    rows = []
    ref = None
    for rep in range(a.repeat):
        comp = Components.from_files(files, ov)
        res = run_inprocess(comp)
        ref = res.series if ref is None else ref
        rows.append(
            {
                "engine": "inprocess",
                "repeat": rep,
                "loop_wall_s": res.wall_s,
                "total_wall_s": res.wall_s,
                "max_diff": _same(res.series, ref),
            }
        )
        for composed in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.monotonic()
                r = run_ros_graph(
                    files,
                    a.plant,
                    a.controller,
                    tmp,
                    overrides=ov,
                    composed=composed,
                    record=False,
                    progress=False,
                )
                total = time.monotonic() - t0
            info = r.info["ros"]
            rows.append(
                {
                    "engine": "ros composed" if composed else "ros processes",
                    "repeat": rep,
                    "loop_wall_s": r.wall_s,
                    "total_wall_s": total,
                    "max_diff": _same(r.series, ref),
                    "cpu_s": info.get("cpu_s"),
                }
            )
    n_steps = len(ref["t_s"]) - 1
    summary = {}
    for eng in ("inprocess", "ros processes", "ros composed"):
        loops = [r["loop_wall_s"] for r in rows if r["engine"] == eng]
        summary[eng] = {
            "loop_wall_s_best": min(loops),
            "loop_wall_s_mean": float(np.mean(loops)),
            "ms_per_step_best": 1e3 * min(loops) / n_steps,
            "max_diff_vs_inprocess": max(r["max_diff"] for r in rows if r["engine"] == eng),
        }
    doc = {
        "scenario": "paper_1khz",
        "plant": a.plant,
        "controller": a.controller,
        "steps": n_steps,
        "target_loop_wall_s": TARGET_S,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "summary": summary,
        "runs": rows,
    }
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(
        f"paper_1khz, {a.plant}/{a.controller}, {n_steps} steps, best of {a.repeat}; target "
        f"{TARGET_S:g} s"
    )
    print(
        f"  {'engine':<15} {'loop wall s':>11} {'ms/step':>8} {'vs target':>9} {'max |diff|':>10}"
    )
    for eng, s in summary.items():
        print(
            f"  {eng:<15} {s['loop_wall_s_best']:>11.2f} {s['ms_per_step_best']:>8.3f} "
            f"{s['loop_wall_s_best'] / TARGET_S:>8.2f}x {s['max_diff_vs_inprocess']:>10.1e}"
        )
    print(f"written: {a.out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
