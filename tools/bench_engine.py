"""``make bench`` (second part): the in-process engine's speed against today's engine, and the
sweep's throughput. Not a test.

    python -m tools.bench_engine [--out DIR] [--baseline COMMIT] [--repeat N] [--sweep-runs N]
                                 [--workers N] [--no-engine]

* Engine: the 4 s paper scenario at dt = 1 ms (4000 control steps) on both plant models, run by the
  compiled engine of this tree and by the pure-Python engine of ``--baseline`` (default
  :data:`BASELINE`, the last commit before the compiled core; exported with ``git archive`` and run
  in a child process), best of ``--repeat``. Reports control steps per second (loop only, and with
  the run's set-up), the ratio, and the largest difference of every time-series column (the
  target: <= 1e-9).
* Sweep: ``--sweep-runs`` (1,000) runs of the 4 s scenario at dt = 1 ms (``paper_1khz``) on the
  closed chain with torque noise (axes: payload, friction coefficient, noise seed and size) on a
  LocalCluster of one worker per core; wall time, runs/s, runs/s per core, CPU per run and the
  load average before and after (the target: 1,000 runs in <= 60 s on 2 idle cores).
  ``--no-engine``: the sweep only.

Results go to ``DIR/bench_engine.json`` and a table on stdout.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Today's engine: the last commit before the compiled core (pure-Python RK4 and fuzzy).
BASELINE = "4a638a1"
CASES = (("closed_chain", "pi_pd"), ("paper", "pi_pd"), ("closed_chain", "pd"))
STEPS_TARGET = 30_000.0
SWEEP_TARGET_S = 60.0

_CHILD = r"""
import json, sys, time
import numpy as np
try:
    import dualarm_engine as pkg
    from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
except ImportError:  # the baseline commit's layout
    import dualarm_bringup as pkg
    from dualarm_bringup.engine import Components, node_overrides, run_inprocess
from dualarm_msgs_util.param_files import default_param_files
out, repeat, cases = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
res = {"module": pkg.__file__, "walls": {}, "totals": {}}
arrays = {}
for plant, ctl in cases:
    walls, totals = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ov = node_overrides(plant, ctl)
        ov.setdefault("/**", {})["dt_s"] = 0.001  # the issue's 1 kHz case, whatever the default
        comp = Components.from_files(default_param_files("paper"), ov)
        r = run_inprocess(comp)
        totals.append(time.perf_counter() - t0)
        walls.append(r.wall_s)
    res["walls"][plant + "/" + ctl] = walls
    res["totals"][plant + "/" + ctl] = totals
    for c, v in r.series.items():
        arrays[plant + "/" + ctl + "|" + c] = v
np.savez(out + ".npz", **arrays)
open(out + ".json", "w").write(json.dumps(res))
"""


def run_engine(pythonpath: Path | None, out: Path, repeat: int) -> tuple[dict, dict]:
    """Run CASES in a child process with ``pythonpath`` first on sys.path (None: this tree)."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
        env["DUALARM_PARAMS_DIR"] = str(pythonpath / "params")
    cmd = [sys.executable, "-c", _CHILD, str(out), str(repeat), json.dumps(CASES)]
    subprocess.run(cmd, check=True, env=env, cwd=pythonpath or ROOT, timeout=3600)
    info = json.loads(out.with_suffix(".json").read_text())
    data = np.load(out.with_suffix(".npz"))
    return info, {k: data[k] for k in data.files}


def export_baseline(commit: str, dest: Path) -> Path:
    """``git archive`` of ``commit``'s packages and params into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    arch = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", commit],
        check=True,
        capture_output=True,
        timeout=120,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True, timeout=120)
    return dest


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape != b.shape or not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return float("inf")
    m = np.isfinite(a)
    return float(np.max(np.abs(a[m] - b[m]))) if m.any() else 0.0


SWEEP_SPEC = """
base: {scenario: paper_1khz, plant: closed_chain, controller: pi_pd}
samples: %d
seed: 1
axes:
  /**.load_mass_kg: {uniform: [0.5, 3.0]}
  /**.friction_coefficient: {uniform: [0.25, 0.6]}
  disturbance.noise_seed: {integers: [0, 100000]}
  disturbance.noise_std_N_m: {uniform: [0.0, 5.0]}
"""


def bench_sweep(n_runs: int, workers: int) -> dict:
    from dualarm_studies.sweep.cli import main as sweep_main

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "spec.yaml"
        spec.write_text(SWEEP_SPEC % n_runs)
        t0 = time.monotonic()
        rc = sweep_main(
            [
                str(spec),
                "--out",
                str(Path(tmp) / "out"),
                "--workers",
                str(workers),
                "--no-summary",
                "--no-progress",
            ]
        )
        wall = time.monotonic() - t0
        with (Path(tmp) / "out" / "results.csv").open() as fh:
            rows = list(csv.DictReader(fh))
    ok = sum(r["status"] == "ok" for r in rows)
    # cpu_s: each run's CPU time in its worker. On a machine shared with other work the wall time
    # says how much of the machine the sweep got; the CPU time what a core of its own does.
    cpu = sum(float(r["cpu_s"]) for r in rows)
    return {
        "cpu_s_per_run": cpu / max(1, len(rows)),
        "cpu_bound_wall_s": cpu / workers,
        "runs": n_runs,
        "workers": workers,
        "rc": rc,
        "ok": ok,
        "wall_s": wall,
        "runs_per_s": n_runs / wall,
        "runs_per_s_per_core": n_runs / wall / workers,
        "target_wall_s": SWEEP_TARGET_S,
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }


def bench_engines(a, doc: dict) -> None:
    """The engine part: this tree's compiled engine against ``--baseline``'s."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        new_info, new = run_engine(None, tmp / "new", a.repeat)
        base_dir = export_baseline(a.baseline, tmp / "baseline")
        old_info, old = run_engine(base_dir, tmp / "old", a.repeat)
    assert str(base_dir) in old_info["module"], old_info["module"]  # the baseline really ran
    steps = len(next(iter(new.values()))) - 1
    engine = {}
    for plant, ctl in CASES:
        key = f"{plant}/{ctl}"
        cols = [k for k in new if k.startswith(key + "|")]
        diffs = {k.split("|")[1]: max_diff(new[k], old[k]) for k in cols}
        worst = max(diffs, key=diffs.get)
        nw, ow = min(new_info["walls"][key]), min(old_info["walls"][key])
        nt, ot = min(new_info["totals"][key]), min(old_info["totals"][key])
        engine[key] = {
            "steps": steps,
            "steps_per_s": steps / nw,
            "steps_per_s_with_setup": steps / nt,
            "baseline_steps_per_s": steps / ow,
            "baseline_steps_per_s_with_setup": steps / ot,
            "ratio": ow / nw,
            "ratio_with_setup": ot / nt,
            "max_abs_diff": diffs[worst],
            "max_abs_diff_column": worst,
            "columns": len(cols),
        }
    doc["engine"] = {"baseline": a.baseline, "target_steps_per_s": STEPS_TARGET, "cases": engine}
    load = doc["machine"]["load_average"][0]
    print(
        f"in-process engine, paper scenario, {steps} steps, best of {a.repeat} "
        f"(load average {load:.1f} on {os.cpu_count()} cores)"
    )
    print(
        f"  {'case':<20} {'steps/s':>9} {'today':>8} {'ratio':>6} {'w/ setup':>9} "
        f"{'max |diff|':>10}  column"
    )
    for key, e in engine.items():
        print(
            f"  {key:<20} {e['steps_per_s']:>9.0f} {e['baseline_steps_per_s']:>8.0f} "
            f"{e['ratio']:>5.1f}x {e['ratio_with_setup']:>8.1f}x {e['max_abs_diff']:>10.1e}  "
            f"{e['max_abs_diff_column']}"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--baseline", default=BASELINE, help="today's engine: a commit (git archive)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sweep-runs", type=int, default=1000, help="0: no sweep benchmark")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-engine", action="store_true", help="the sweep benchmark only")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    doc: dict = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average": os.getloadavg(),
        }
    }
    if not a.no_engine:
        bench_engines(a, doc)
    if a.sweep_runs > 0:
        s = doc["sweep"] = bench_sweep(a.sweep_runs, a.workers)
        print(
            f"sweep: {s['runs']} runs of paper_1khz (4 s at dt = 1 ms, closed chain, noise) on "
            f"{s['workers']} workers: "
            f"{s['wall_s']:.1f} s wall (target {SWEEP_TARGET_S:g} s), "
            f"{s['runs_per_s']:.2f} runs/s, {s['runs_per_s_per_core']:.2f} runs/s per core, "
            f"{s['ok']} ok; {1e3 * s['cpu_s_per_run']:.0f} ms of CPU per run "
            f"({s['cpu_bound_wall_s']:.0f} s on {s['workers']} cores of its own); load average "
            f"{s['load_average_before'][0]:.2f} before, {s['load_average_after'][0]:.2f} after"
        )
    (a.out / "bench_engine.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(f"written: {a.out / 'bench_engine.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
