"""``make bench``: wall time of the 4 s paper scenario (dt = 1 ms) per engine. Not a test.

    python -m tools.bench [--out DIR] [--repeat N] [--plant paper] [--controller pi_pd]

Engines: the in-process loop; the ROS graph in lockstep as separate processes (the issue's design
target: no more than 4 s of wall time for the 4 s scenario on the 2-core machine); the same graph
composed in one process. ``loop_wall_s`` is sim time 0 -> t_end (what the target is about);
``total_wall_s`` adds start-up, connection and shutdown. Results go to ``DIR/bench.json`` and a
table on stdout. Every ROS run is checked bit-identical to the in-process one, so a fast but wrong
configuration cannot look good.

``plant_cost``: the cost of one control step of each plant model (``interaction`` + ``step``),
side by side: the torques of an in-process run of that model are replayed into a fresh plant (the
same states, bit for bit, checked) and only the plant calls are timed; best of ``max(3, repeat)``.
In the paper's defaults the mujoco load drops at 2.15 s (fewer contacts after), so the held grasp
(``grip_safety_factor`` 10) is measured for closed_chain and mujoco too. ``--plant-cost-only``
skips the engine runs (``DIR/plant_cost.json``).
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
from dualarm_bringup.timeseries import joint_columns
from dualarm_msgs_util.names import PLANT_MODELS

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


def plant_cost(
    model: str,
    controller: str = "pi_pd",
    repeat: int = 3,
    grip_safety_factor: float | None = None,
) -> dict:
    """Wall time (us) per control step of ``model``'s plant, ``interaction`` + ``step``, replaying
    the torques of an in-process run of the paper scenario (optionally with another
    ``grip_safety_factor``). Best and mean over ``repeat`` replays."""
    from dualarm_sim.plant import make_plant

    ov = node_overrides(model, controller)
    if grip_safety_factor is not None:
        ov["trajectory"] = {"grip_safety_factor": float(grip_safety_factor)}
    comp = Components.from_files(default_param_files("paper"), ov)
    series = run_inprocess(comp).series
    col = lambda p: np.column_stack([series[c] for c in joint_columns(p)])  # noqa: E731
    u, d, q = col("u"), col("tau_noise") + col("tau_elastic"), col("q")
    n = len(u) - 1
    walls = []
    for _ in range(repeat):
        plant = make_plant(comp.robot, comp.task, comp.plant_params)
        t0 = time.perf_counter()
        for k in range(n):
            plant.interaction(u[k], d[k])
            plant.step(u[k], d[k])
        walls.append(time.perf_counter() - t0)
        if not np.array_equal(plant.state.q, q[-1]):
            raise RuntimeError(f"{model}: the replay did not reproduce the run")
    return {
        "model": model,
        "grip_safety_factor": grip_safety_factor,
        "steps": n,
        "us_per_step_best": 1e6 * min(walls) / n,
        "us_per_step_mean": 1e6 * float(np.mean(walls)) / n,
    }


def _plant_costs(controller: str, repeat: int) -> list[dict]:
    costs = [plant_cost(m, controller, repeat) for m in PLANT_MODELS]
    costs += [plant_cost(m, controller, repeat, 10.0) for m in ("closed_chain", "mujoco")]
    print(f"plant cost per control step (interaction + step), replayed, best of {repeat}")
    for c in costs:
        f = c["grip_safety_factor"]
        grip = f"grip_safety_factor {f:g}" if f else "paper defaults"
        print(
            f"  {c['model']:<13} {grip:<22} {c['us_per_step_best']:>8.1f} us/step "
            f"(mean {c['us_per_step_mean']:.1f})"
        )
    return costs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--plant", default="paper")
    ap.add_argument("--controller", default="pi_pd")
    ap.add_argument(
        "--plant-cost-only", action="store_true", help="only the per-step cost of each plant model"
    )
    a = ap.parse_args(argv)
    costs = _plant_costs(a.controller, max(3, a.repeat))
    if a.plant_cost_only:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "plant_cost.json").write_text(json.dumps(costs, indent=2) + "\n")
        print(f"written: {a.out / 'plant_cost.json'}")
        return 0
    from dualarm_bringup.orchestrator import run_ros_graph

    files = default_param_files("paper")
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
        "scenario": "paper",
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
        "plant_cost": costs,
    }
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(
        f"paper scenario, {a.plant}/{a.controller}, {n_steps} steps, best of {a.repeat}; target "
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
