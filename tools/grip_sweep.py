"""Robustness of grip-force control: random runs of the paper task over the in-process engine.

    python -m tools.grip_sweep [--n 200] [--off 50] [--plant closed_chain] [--dt 0.0005]
                               [--seed 14] [--out results/grip_sweep]

Each case draws payload 0.5-3 kg, mu 0.25-0.6, torque noise sigma 0-5 N m with its own seed,
elastic stiffness 0-2000 N/m and tip-wrench sensor noise sigma 0-1 N (docs/results.md,
"Grip-force control"), writes them as a params file applied after the defaults, and runs PI+PD
with grip control on; the first ``--off`` cases also run without it. A case holds when the run
ends grasped with no slip event. Writes ``cases.json`` (every case and its metrics, after each
run, so an interrupted sweep keeps what it did) and ``summary.md``. The issue's dualarm-sweep
tool had not landed when this was written; this is the same measurement over the same engine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from dualarm_bringup.engine import Components, node_overrides, run_inprocess
from dualarm_bringup.metrics import run_metrics
from dualarm_msgs_util.param_files import default_param_files

AXES = {
    "payload_kg": (0.5, 3.0),
    "mu": (0.25, 0.6),
    "noise_std_N_m": (0.0, 5.0),
    "stiffness_N_per_m": (0.0, 2000.0),
    "sensor_noise_std_N": (0.0, 1.0),
}


def draw_cases(n: int, seed: int) -> list[dict]:
    """``n`` cases drawn uniformly over :data:`AXES`, each with its own noise seed."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        c = {"case": i}
        for k, (lo, hi) in AXES.items():
            c[k] = float(rng.uniform(lo, hi))
        c["noise_seed"] = int(rng.integers(0, 2**31 - 1))
        out.append(c)
    return out


def case_params(c: dict, path: Path, sensor_noise: bool) -> Path:
    """The case as a ROS 2 params file (applied after the defaults)."""
    lines = [
        "/**:",
        "  ros__parameters:",
        f"    load_mass_kg: {c['payload_kg']!r}",
        f"    friction_coefficient: {c['mu']!r}",
        "disturbance:",
        "  ros__parameters:",
        f"    noise_std_N_m: {c['noise_std_N_m']!r}",
        f"    noise_seed: {c['noise_seed']}",
        f"    elastic_stiffness_N_per_m: {c['stiffness_N_per_m']!r}",
    ]
    if sensor_noise:
        lines += [
            "plant:",
            "  ros__parameters:",
            f"    tip_wrench_noise_std_N: {c['sensor_noise_std_N']!r}",
            f"    tip_wrench_noise_seed: {c['noise_seed']}",
        ]
    path.write_text("\n".join(lines) + "\n")
    return path


def run_case(c: dict, grip: bool, plant: str, dt: float, work: Path, sensor_noise: bool) -> dict:
    f = case_params(c, work / f"case_{c['case']}.yaml", sensor_noise)
    ov = node_overrides(plant, "pi_pd", None, grip=grip)
    ov.setdefault("/**", {})["dt_s"] = float(dt)
    comp = Components.from_files(default_param_files() + [f], ov, grip=grip)
    t0 = time.perf_counter()
    res = run_inprocess(comp)
    m = run_metrics(res.series, res.events, comp.task)
    keep = (
        "grasp_held",
        "slip_events",
        "first_slip_t_s",
        "min_friction_margin_N",
        "final_abs_error_rad",
        "load_drop_m",
        "grip",
    )
    out = {k: m[k] for k in keep if k in m}
    out["held"] = bool(m["grasp_held"]) and m["slip_events"] == 0
    out["wall_s"] = time.perf_counter() - t0
    return out


def summarize(cases: list[dict], plant: str, dt: float) -> str:
    def frac(key):
        done = [c for c in cases if key in c]
        held = [c for c in done if c[key]["held"]]
        return len(held), len(done)

    h_on, n_on = frac("grip_on")
    h_off, n_off = frac("grip_off")
    lines = [
        f"# Grip-force control: {n_on} random {plant} runs (dt = {dt:g} s, PI+PD)",
        "",
        f"- grip control on: {h_on} / {n_on} hold ({100.0 * h_on / max(n_on, 1):.1f} %)",
        f"- grip control off: {h_off} / {n_off} hold ({100.0 * h_off / max(n_off, 1):.1f} %)",
        "",
        "Worst cases with grip control on (smallest friction margin):",
        "",
        "| case | payload kg | mu | noise N m | k N/m | sensor N | min margin N | first slip s |"
        " squeeze err RMS | shear RMS N |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    on = sorted(
        (c for c in cases if "grip_on" in c), key=lambda c: c["grip_on"]["min_friction_margin_N"]
    )
    for c in on[:8]:
        g = c["grip_on"]
        gm = g.get("grip", {})
        slip = g["first_slip_t_s"]
        lines.append(
            f"| {c['case']} | {c['payload_kg']:.2f} | {c['mu']:.3f} | {c['noise_std_N_m']:.2f} | "
            f"{c['stiffness_N_per_m']:.0f} | {c['sensor_noise_std_N']:.2f} | "
            f"{g['min_friction_margin_N']:.2f} | {'-' if slip is None else f'{slip:.4f}'} | "
            f"{gm.get('squeeze_rel_rms_error', float('nan')):.3f} | "
            f"{gm.get('shear_rms_N', float('nan')):.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tools.grip_sweep", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--n", type=int, default=200, help="random cases with grip control on")
    p.add_argument("--off", type=int, default=50, help="of them, how many also run with it off")
    p.add_argument("--plant", default="closed_chain")
    p.add_argument("--dt", type=float, default=0.0005, help="control period (s)")
    p.add_argument("--seed", type=int, default=14)
    p.add_argument("--out", type=Path, default=Path("results/grip_sweep"))
    a = p.parse_args(argv)
    from dualarm_sim.params import PlantParams

    sensor_noise = "tip_wrench_noise_std_N" in PlantParams.__dataclass_fields__
    if not sensor_noise:
        print(
            "grip_sweep: this plant has no tip wrench sensor noise parameter; the sensor noise "
            "axis is drawn but not applied",
            file=sys.stderr,
        )
    a.out.mkdir(parents=True, exist_ok=True)
    work = a.out / "params"
    work.mkdir(exist_ok=True)
    cases = draw_cases(a.n, a.seed)
    # every case with grip control on first, then the first --off cases without it
    jobs = [(c, True) for c in cases] + [(c, False) for c in cases[: a.off]]
    for c, grip in jobs:
        c["sensor_noise_applied"] = sensor_noise
        r = c["grip_on" if grip else "grip_off"] = run_case(
            c, grip, a.plant, a.dt, work, sensor_noise
        )
        print(
            f"case {c['case']:3d} grip {'on ' if grip else 'off'}: held {r['held']!s:5} "
            f"margin {r['min_friction_margin_N']:8.2f} N ({r['wall_s']:.0f} s)",
            flush=True,
        )
        (a.out / "cases.json").write_text(json.dumps(cases, indent=1) + "\n")
        (a.out / "summary.md").write_text(summarize(cases, a.plant, a.dt))
    (a.out / "summary.md").write_text(summarize(cases, a.plant, a.dt))
    print((a.out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
