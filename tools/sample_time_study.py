"""The sample-time study of docs/results.md (issue 9): one scenario's factors at several dt, both
controllers on both plant models, in-process. Not a test.

    python -m tools.sample_time_study [--scenario paper] [--dt 0.001 0.0005 0.00025 0.000125]
                                      [--out results/sample_time]

The factors stay those of the scenario (SFdu per sample, as Eq. 15 defines it), only dt changes.
Writes ``DIR/study.json`` (every run's metrics and wall time) and ``DIR/study.md`` (the table of
docs/results.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dualarm_msgs_util.names import CONTROLLER_TYPES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import WILDCARD

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.metrics import run_metrics
from dualarm_reporting.markdown import table

DEFAULT_DTS = (0.001, 0.0005, 0.00025, 0.000125)
#: The study's plant models (issue 9: the paper's and the closed chain; mujoco is studied apart).
PLANT_MODELS = ("paper", "closed_chain")


def study(scenario: str, dts, progress=print) -> dict:
    """{"<dt>/<plant>/<controller>": metrics + wall_s}, in-process runs of ``scenario``."""
    files = default_param_files(scenario)
    out = {}
    for dt in dts:
        for plant in PLANT_MODELS:
            for c in CONTROLLER_TYPES:
                ov = node_overrides(plant, c)
                ov.setdefault(WILDCARD, {})["dt_s"] = float(dt)
                comp = Components.from_files(files, ov)
                res = run_inprocess(comp)
                m = run_metrics(res.series, res.events, comp.task)
                m["wall_s"] = res.wall_s
                out[f"{dt!r}/{plant}/{c}"] = m
                progress(
                    f"dt {dt * 1e3:g} ms {plant}/{c}: wall {res.wall_s:.1f} s, max checked step "
                    f"{max(m['max_abs_torque_step_checked_Nm']):.1f} N m"
                )
    return out


def _f(xs, digits=0) -> str:
    return ", ".join(f"{x:.{digits}f}" for x in xs)


def study_table(doc: dict) -> str:
    """The study as a markdown table (one row per dt, plant model and controller)."""
    rows = []
    for key, m in doc.items():
        dt, plant, c = key.split("/")
        rev = m["torque_sign_reversal_fraction"]
        margin = m["min_friction_margin_N"]
        rows.append(
            (
                f"{float(dt) * 1e3:g}",
                plant,
                c,
                f"{max(m['final_abs_error_rad']):.1e}",
                _f(m["max_abs_error_rad"]["transport"], 4),
                _f(m["max_abs_torque_Nm"]),
                _f(m["max_abs_torque_step_checked_Nm"], 1),
                _f([x / 1e3 for x in m["torque_total_variation_Nm_per_s"]], 1),
                f"{min(rev):.2f}–{max(rev):.2f}",
                bool(m["limit_cycle"]),
                "0 (by construction)" if plant == "paper" else f"{margin:.1f}",
                f"{m['wall_s']:.1f}",
            )
        )
    header = (
        "dt (ms)",
        "plant",
        "controller",
        "max abs(e(4 s)) (rad)",
        "max abs(e), transport (rad)",
        "peak abs(u) (N m)",
        "max abs(Δu), checked (N m)",
        "total variation (10³ N m/s)",
        "sign reversals",
        "limit cycle",
        "min friction margin (N)",
        "wall (s)",
    )
    return "\n".join(table(header, rows)) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.sample_time_study", description=__doc__)
    p.add_argument("--scenario", default="paper")
    p.add_argument("--dt", type=float, nargs="+", default=list(DEFAULT_DTS))
    p.add_argument("--out", type=Path, default=Path("results/sample_time"))
    a = p.parse_args(argv)
    doc = study(a.scenario, a.dt)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "study.json").write_text(json.dumps(doc, indent=1) + "\n")
    (a.out / "study.md").write_text(study_table(doc))
    print(f"wrote {a.out / 'study.json'}, {a.out / 'study.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
