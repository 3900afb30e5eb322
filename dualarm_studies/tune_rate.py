"""``dualarm-tune-rate``: retune the paper's scaling factors for another control rate (a grid).

    dualarm-tune-rate --dt 0.001 [--sf-de 0.15 0.2 ...] [--sf-u 1500 3000 ...] [--sf-du 20 40 ...]
                      [--sf-e 10] [--step-margin 0.5] [--delay-updates N]
                      [--also-delay-updates M ...] [--out DIR] [--write FILE]

Every candidate keeps the controller's structure and the paper's shared scaling of both parts
(SF3 = SF1 = ``--sf-e``, SF4 = SF2 = ``--sf-de``) and sets SFu (``--sf-u``), SFdu (``--sf-du``).
It is run in-process on the scenario's full task for both controllers on both plant models (noise
on) and is *feasible* when all of the following hold (docs/results.md, "A tuning for 1 kHz"):

- no sample-rate limit cycle on any of the four runs (``metrics.chatter_metrics``), and every
  checked torque step at most ``--step-margin`` x the criterion's 60 N m (a margin, so that
  another noise seed or a small change of the plant does not tip the loop over);
- the reproduction claims: PI+PD abs(e(t_end)) < 1e-3 rad on every joint; PD-only abs(e(t_end)) on
  arm1_joint1 more than 5x PI+PD's; PI+PD's transport maximum below PD-only's on every joint;
  F1 = F2 = 0 before t_grasp and within 1 % of Mg/2mu at t_end (paper model, both controllers).

With ``--delay-updates N`` (N > 0) every run is the loop of a robot that applies each command N
updates late (``engine.run_delayed``: the cores of the in-process engine in
``dualarm_hardware.free_running.delayed_loop``, as a ros2_control robot applies a command in the
update after the state it answers; docs/results.md, "Tuning for one update of delay"), with the
same conditions; N = 0 (the default) is the lockstep engine, as before. ``--also-delay-updates M
...`` makes a candidate feasible only if the same conditions hold with M updates of delay too
(each M after the first passes, stopping at the first failure; e.g. ``0 2``: the paper's claims in
lockstep, and stable with one more update of delay than tuned for); the score stays that of N.

Among the feasible candidates the one with the smallest sum over the joints of PI+PD's maximum
transport error (paper model) wins. A candidate stops at its first failing run. ``--out`` gets
``search.json`` (every candidate and its numbers); ``--write`` a scenario file with the winner.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import (
    WILDCARD,
    ParamError,
    check_files,
    check_value,
    read_params_file,
    yaml_text,
)
from dualarm_msgs_util.robot import TASK_SCHEMA

from dualarm_engine.inprocess import Components, run_delayed, run_inprocess
from dualarm_engine.metrics import LIMIT_CYCLE_MAX_STEP_N_M, run_metrics

#: The order a candidate's runs are made in: the run most likely to fail first.
RUN_ORDER = (
    ("paper", "pi_pd"),
    ("paper", "pd"),
    ("closed_chain", "pi_pd"),
    ("closed_chain", "pd"),
)


def candidate_gains(sf_e: float, sf_de: float, sf_u: float, sf_du: float) -> dict[str, float]:
    """Controller parameters of one candidate (SF3 = SF1, SF4 = SF2, as in the paper)."""
    return {
        "pd_sf_e": float(sf_e),
        "pi_sf_e": float(sf_e),
        "pd_sf_de": float(sf_de),
        "pi_sf_de": float(sf_de),
        "pd_sf_u_N_m": float(sf_u),
        "pi_sf_du_N_m": float(sf_du),
    }


def run_candidate(
    files: Sequence[Path],
    dt: float,
    plant: str,
    controller: str,
    gains: Mapping[str, float],
    delay_updates: int = 0,
) -> dict:
    """One in-process run of a candidate: its metrics, plus the forces-before-grasp check.
    ``delay_updates`` > 0: each command applied that many updates late (``run_delayed``)."""
    ov: dict = {WILDCARD: {"dt_s": float(dt)}, "plant": {"model": plant}}
    for n in CONTROLLER_NODES:
        ov[n] = {"controller_type": controller, **gains}
    comp = Components.from_files(files, ov)
    res = run_inprocess(comp) if delay_updates == 0 else run_delayed(comp, delay_updates)
    m = run_metrics(res.series, res.events, comp.task)
    s = res.series
    before = s["t_s"] < comp.task.t_grasp - 0.5 * comp.task.dt
    m["forces_zero_before_grasp"] = bool(
        np.all(s["F1_N"][before] == 0.0) and np.all(s["F2_N"][before] == 0.0)
    )
    m["mg_over_2mu_N"] = comp.robot.min_grip_force_N
    m["wall_s"] = res.wall_s
    return m


def claims(runs: Mapping[tuple[str, str], Mapping], step_margin: float = 1.0) -> dict[str, bool]:
    """The feasibility conditions (module docstring) over the runs made so far, {name: holds}."""
    out: dict[str, bool] = {}
    limit = step_margin * LIMIT_CYCLE_MAX_STEP_N_M
    for (plant, c), m in runs.items():
        out[f"no_limit_cycle.{plant}.{c}"] = (
            not m["limit_cycle"] and max(m["max_abs_torque_step_checked_Nm"]) <= limit
        )
    p, d = runs.get(("paper", "pi_pd")), runs.get(("paper", "pd"))
    if p is not None:
        out["pi_pd_final_error_below_1e-3_rad"] = max(p["final_abs_error_rad"]) < 1e-3
    if p is not None and d is not None:
        out["pd_arm1_joint1_final_error_over_5x_pi_pd"] = (
            d["final_abs_error_rad"][0] > 5.0 * p["final_abs_error_rad"][0]
        )
        out["pi_pd_transport_max_below_pd_every_joint"] = all(
            a < b
            for a, b in zip(
                p["max_abs_error_rad"]["transport"], d["max_abs_error_rad"]["transport"]
            )
        )
    for c, m in (("pi_pd", p), ("pd", d)):
        if m is not None:
            target = m["mg_over_2mu_N"]
            out[f"paper_forces.{c}"] = m["forces_zero_before_grasp"] and all(
                abs(m["final_forces_N"][k] - target) < 0.01 * target for k in ("F1", "F2")
            )
    return out


def score(runs: Mapping[tuple[str, str], Mapping]) -> float:
    """What the search minimises: the sum over the joints of PI+PD's max transport error on the
    paper model (rad)."""
    return float(sum(runs["paper", "pi_pd"]["max_abs_error_rad"]["transport"]))


def evaluate(
    files: Sequence[Path],
    dt: float,
    gains: Mapping[str, float],
    step_margin: float,
    delay_updates: int = 0,
) -> dict:
    """Every run of one candidate (stopping at the first failed condition) and its verdict."""
    runs: dict = {}
    for plant, c in RUN_ORDER:
        runs[plant, c] = run_candidate(files, dt, plant, c, gains, delay_updates)
        if not all(claims(runs, step_margin).values()):
            break
    verdict = claims(runs, step_margin)
    feasible = len(runs) == len(RUN_ORDER) and all(verdict.values())
    keep = (
        "final_abs_error_rad",
        "max_abs_error_rad",
        "max_abs_torque_Nm",
        "max_abs_torque_step_checked_Nm",
        "torque_sign_reversal_fraction",
        "limit_cycle",
        "min_friction_margin_N",
        "wall_s",
    )
    return {
        "gains": dict(gains),
        "feasible": feasible,
        "failed": [k for k, v in verdict.items() if not v],
        "score_rad": score(runs),
        "runs": {f"{p}/{c}": {k: m[k] for k in keep} for (p, c), m in runs.items()},
    }


def evaluate_robust(
    files: Sequence[Path],
    dt: float,
    gains: Mapping[str, float],
    step_margin: float,
    delay_updates: int = 0,
    also_delay_updates: Sequence[int] = (),
) -> dict:
    """:func:`evaluate` with ``delay_updates``; if feasible, again with each of
    ``also_delay_updates`` (stopping at the first that fails: the candidate is then infeasible,
    its failures named ``delay<M>:<condition>``). Each extra evaluation is under
    ``"also_delay_updates"`` {M: {"feasible", "failed", "score_rad", "runs"}}."""
    r = evaluate(files, dt, gains, step_margin, delay_updates)
    if not also_delay_updates:
        return r
    r["also_delay_updates"] = {}
    for m in also_delay_updates:
        if not r["feasible"]:
            break
        r2 = evaluate(files, dt, gains, step_margin, m)
        r["also_delay_updates"][str(m)] = {
            k: r2[k] for k in ("feasible", "failed", "score_rad", "runs")
        }
        if not r2["feasible"]:
            r["feasible"] = False
            r["failed"] = r["failed"] + [f"delay{m}:{x}" for x in r2["failed"]]
    return r


def scenario_text(
    base: Path,
    dt: float,
    gains: Mapping[str, float],
    command: str,
    note: str = "",
    delay_updates: int = 0,
) -> str:
    """A scenario file's text: the task of ``base`` (a scenario file) at ``dt``, and the winner's
    factors in ``/**``."""
    task = dict(read_params_file(base).get(WILDCARD, {}))
    task["dt_s"] = float(dt)
    lines = [f"# The paper's task ({base.name}) at dt = {dt * 1e3:g} ms, with the scaling factors"]
    if delay_updates == 0:
        lines.append(
            "# retuned for that rate by a grid search (docs/results.md, sample-time study)."
        )
    else:
        upd = "update" if delay_updates == 1 else "updates"
        lines += [
            f"# retuned for that rate and a robot that applies each command {delay_updates} {upd}",
            "# late, as a ros2_control robot does, by a grid search (docs/results.md,",
            '# "Tuning for one update of delay").',
        ]
    lines += [
        "# Written by:",
        f"#   {command}",
    ]
    lines += [f"# {x}" for x in note.splitlines() if x]
    lines += ["/**:", "  ros__parameters:"]
    for k, v in task.items():
        lines.append(f"    {k}: {yaml_text(v)}")
    lines.append(
        "    # Controllers (params/controllers.yaml keys; SF3 = SF1, SF4 = SF2 as in the paper):"
    )
    for k, v in gains.items():
        lines.append(f"    {k}: {yaml_text(v)}")
    return "\n".join(lines) + "\n"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="dualarm-tune-rate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    p.add_argument("--dt", type=float, required=True, help="control period to tune for (s)")
    p.add_argument(
        "--scenario",
        default="paper",
        help="scenario name or file whose task is used (default paper)",
    )
    p.add_argument(
        "--params", type=Path, action="append", default=[], help="extra params file (repeatable)"
    )
    p.add_argument(
        "--sf-e", type=float, nargs="+", default=[10.0], help="SF1 = SF3 values (1/rad)"
    )
    p.add_argument(
        "--sf-de",
        type=float,
        nargs="+",
        default=[0.15, 0.2, 0.25, 0.3, 0.4, 0.5],
        help="SF2 = SF4 values (s/rad)",
    )
    p.add_argument(
        "--sf-u", type=float, nargs="+", default=[1500.0, 2000.0, 3000.0], help="SFu values (N m)"
    )
    p.add_argument(
        "--sf-du", type=float, nargs="+", default=[20.0, 40.0], help="SFdu values (N m per sample)"
    )
    p.add_argument(
        "--step-margin",
        type=float,
        default=0.5,
        help="feasible only if every checked torque step is <= this x 60 N m (default 0.5)",
    )
    p.add_argument(
        "--delay-updates",
        type=int,
        default=0,
        help="evaluate every candidate with each command applied N updates late (default 0: "
        "the lockstep loop)",
    )
    p.add_argument(
        "--also-delay-updates",
        type=int,
        nargs="+",
        default=[],
        metavar="M",
        help="feasible only if the conditions also hold with M updates of delay (each M)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for search.json (default results/tune-<dt>[-delay<N>])",
    )
    p.add_argument(
        "--write", type=Path, default=None, help="write the winner as a scenario file here"
    )
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    from dualarm_engine.schemas import graph_schemas

    files = default_param_files(a.scenario) + list(a.params)
    try:
        check_files(files, graph_schemas())
        dt_spec = next(s for s in TASK_SCHEMA if s.name == "dt_s")
        check_value(dt_spec, float(a.dt), where="--dt")
        if not 0.0 < a.step_margin <= 1.0:
            raise ParamError(f"--step-margin = {a.step_margin!r}: expected a value in (0, 1]")
        if a.delay_updates < 0:
            raise ParamError(f"--delay-updates = {a.delay_updates!r}: expected an integer >= 0")
        for m in a.also_delay_updates:
            if m < 0:
                raise ParamError(f"--also-delay-updates {m!r}: expected integers >= 0")
    except (ParamError, ValueError) as exc:
        print(f"dualarm-tune-rate: error: {exc}", file=sys.stderr)
        return 2
    suffix = f"-delay{a.delay_updates}" if a.delay_updates else ""
    out = a.out or Path("results") / f"tune-{a.dt:g}{suffix}"
    out.mkdir(parents=True, exist_ok=True)
    grid = list(itertools.product(a.sf_e, a.sf_de, a.sf_u, a.sf_du))
    results = []
    t0 = time.perf_counter()
    for i, g in enumerate(grid):
        gains = candidate_gains(*g)
        r = evaluate_robust(
            files, a.dt, gains, a.step_margin, a.delay_updates, a.also_delay_updates
        )
        results.append(r)
        steps = max(max(m["max_abs_torque_step_checked_Nm"]) for m in r["runs"].values())
        print(
            f"[{i + 1}/{len(grid)}] SF1=SF3 {g[0]:g} SF2=SF4 {g[1]:g} SFu {g[2]:g} SFdu {g[3]:g}: "
            f"{'feasible' if r['feasible'] else 'fails ' + ', '.join(r['failed'])}, "
            f"score {r['score_rad']:.5f} rad, max checked step {steps:.1f} N m "
            f"({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
        doc = {"dt_s": a.dt, "step_margin": a.step_margin}
        if a.delay_updates:
            doc["delay_updates"] = a.delay_updates
        if a.also_delay_updates:
            doc["also_delay_updates"] = a.also_delay_updates
        doc["candidates"] = results
        (out / "search.json").write_text(json.dumps(doc, indent=1) + "\n")
    feasible = [r for r in results if r["feasible"]]
    if not feasible:
        print("dualarm-tune-rate: no feasible candidate on this grid", file=sys.stderr)
        return 1
    best = min(feasible, key=lambda r: r["score_rad"])
    print("winner: " + json.dumps(best["gains"]) + f", score {best['score_rad']:.5f} rad")
    if a.write is not None:
        cmd = "dualarm-tune-rate " + " ".join(argv if argv is not None else sys.argv[1:])
        base = default_param_files(a.scenario)[-1]
        a.write.write_text(
            scenario_text(base, a.dt, best["gains"], cmd, delay_updates=a.delay_updates)
        )
        print(f"wrote {a.write}")
    print(f"search: {out / 'search.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
