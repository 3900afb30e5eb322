"""``dualarm-report DIR``: the paper's figures (Figs. 7-12), the animation (``animation.gif``)
and ``DIR/report.md`` of a run directory.

A run directory (docs/architecture.md "Run directory") holds ``metrics.json``,
``timeseries_<controller>.csv``, ``events_<controller>.json`` and possibly ``bag/<controller>/``.
Each controller's series comes from its CSV, or, when there is none, is rebuilt from its bag
(decoded with rosbags; see :func:`dualarm_recording.reader.series_from_bag`). The metrics
table shows ``metrics.json``; without one, the metrics are computed from the series with
:func:`dualarm_engine.metrics.run_metrics` and written to ``metrics_from_bag.json``. ``DIR`` may
also be a parent with ``paper/`` and ``closed_chain/`` subdirectories: each is reported, and
``DIR/report.md`` links both. No rclpy.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path
from typing import Mapping, Sequence


from dualarm_msgs_util.names import CONTROLLER_TYPES, JOINT_NAMES, PLANT_MODELS
from dualarm_msgs_util.robot import RobotParams, TaskParams

from .markdown import RESOLUTION, fmt, load_drop, table
from .animation import FPS, FRAME_PERIOD_S, Animation, write_animation
from .figures import FIGURES, LABEL, save_all
from .grip_figures import GRIP_CAPTION, save_grip_figure
from dualarm_engine.metrics import run_metrics
from dualarm_engine.timeseries import read_csv
from dualarm_recording.reader import BagReadError, series_from_bag

SLIP_KINDS = ("slip", "release", "drop")
#: The animation of a run directory (``dualarm_reporting.animation``).
ANIMATION = "animation.gif"


class ReportError(RuntimeError):
    """A run directory that cannot be reported (names the directory and what is missing)."""


# ---- reading a run
# -------------------------------------------------------------------------------------


@dataclasses.dataclass
class RunData:
    """What the report needs of one plant model's run directory."""

    directory: Path
    plant_model: str
    metrics: dict
    metrics_file: str  # "metrics.json" or "metrics_from_bag.json"
    series: dict  # {controller: {column: array}}
    events: dict  # {controller: [event dicts]}
    sources: dict  # {controller: "CSV file name" | "bag directory"}
    robot: RobotParams
    task: TaskParams
    slip_tolerance_N: float = 1e-6  # the plant's (N): the slipping threshold of the animation


def _params(scenario: str | None, extra: Sequence[Path]) -> tuple[RobotParams, TaskParams, float]:
    """Robot, task and the plant's slip tolerance (N) of the run: the scenario's default params
    files (+ ``extra``), else defaults."""
    from dualarm_sim.params import PlantParams

    try:
        from dualarm_msgs_util.param_files import default_param_files

        files = [f for f in default_param_files(scenario or "paper") if Path(f).exists()] + list(
            extra
        )
        return (
            RobotParams.from_files(files),
            TaskParams.from_files(files),
            PlantParams.from_files(files).slip_tolerance_N,
        )
    except Exception:  # noqa: BLE001 - the report still works with the paper's defaults
        if extra:
            raise
        return RobotParams.default(), TaskParams.default(), PlantParams.default().slip_tolerance_N


def load_run(directory: str | Path, params: Sequence[Path] = ()) -> RunData:
    """Read one plant model's run directory (see module docstring); ReportError if it holds no
    run."""
    d = Path(directory)
    mpath = d / "metrics.json"
    metrics = json.loads(mpath.read_text()) if mpath.exists() else None
    robot, task, slip_tol = _params(metrics.get("scenario") if metrics else None, params)
    if metrics:
        task = dataclasses.replace(
            task,
            dt=float(metrics.get("dt", task.dt)),
            t_end=float(metrics.get("t_end", task.t_end)),
        )
    ctrls = [
        c
        for c in CONTROLLER_TYPES
        if (d / f"timeseries_{c}.csv").exists() or (d / "bag" / c).is_dir()
    ]
    ctrls += sorted(
        p.stem[len("timeseries_") :]
        for p in d.glob("timeseries_*.csv")
        if p.stem[len("timeseries_") :] not in ctrls
    )
    if metrics:
        ctrls = [c for c in ctrls if c in metrics.get("runs", {})] or ctrls
    if not ctrls:
        raise ReportError(
            f"{d}: no timeseries_<controller>.csv and no bag/<controller>/ bag; nothing to report"
        )
    series, events, sources = {}, {}, {}
    for c in ctrls:
        csv, bag, ev = d / f"timeseries_{c}.csv", d / "bag" / c, d / f"events_{c}.json"
        if csv.exists():
            series[c] = read_csv(csv)
            sources[c] = csv.name
            events[c] = json.loads(ev.read_text()) if ev.exists() else []
        else:
            try:
                series[c], events[c] = series_from_bag(bag, robot, task)
            except BagReadError as exc:
                raise ReportError(str(exc)) from exc
            sources[c] = f"bag/{c}/"
            if ev.exists():
                events[c] = json.loads(ev.read_text())
    model = (metrics or {}).get("plant_model")
    if model is None:
        model = (
            d.name
            if d.name in PLANT_MODELS
            else next(
                (
                    e["detail"]["model"]
                    for evs in events.values()
                    for e in evs
                    if isinstance(e.get("detail"), dict) and "model" in e["detail"]
                ),
                "paper",
            )
        )
    mfile = "metrics.json"
    if metrics is None:
        metrics = {
            "scenario": "unknown",
            "plant_model": model,
            "engine": "unknown",
            "dt": task.dt,
            "t_end": float(series[ctrls[0]]["t_s"][-1]),
            "mg_over_2mu_N": robot.min_grip_force_N,
            "runs": {c: run_metrics(series[c], events[c], task) for c in ctrls},
        }
        mfile = "metrics_from_bag.json"
        (d / mfile).write_text(json.dumps(metrics, indent=2) + "\n")
    return RunData(d, model, metrics, mfile, series, events, sources, robot, task, slip_tol)


# ---- report.md
# -------------------------------------------------------------------------------------------


def _get(doc: Mapping, path: str):
    cur = doc
    for part in path.replace("]", "").replace("[", ".").split("."):
        if cur is None:
            return None
        cur = cur[int(part)] if isinstance(cur, list) else cur.get(part)
    return cur


#: (quantity, unit, key under runs.<controller>, per joint)
TABLE_ROWS = (
    ("final abs. error abs(e(t_end))", "rad", "final_abs_error_rad", True),
    ("max abs. error, approach (t < t_grasp)", "rad", "max_abs_error_rad.approach", True),
    ("max abs. error, transport (t >= t_grasp)", "rad", "max_abs_error_rad.transport", True),
    ("RMS error", "rad", "rms_error_rad", True),
    ("max abs. control torque", "N m", "max_abs_torque_Nm", True),
    ("max abs. torque step abs(u(k+1) - u(k))", "N m", "max_abs_torque_step_Nm", True),
    (
        "max abs. torque step, checked (limit-cycle criterion)",
        "N m",
        "max_abs_torque_step_checked_Nm",
        True,
    ),
    ("torque total variation", "N m/s", "torque_total_variation_Nm_per_s", True),
    ("torque sign-reversal fraction", "", "torque_sign_reversal_fraction", True),
    ("sample-rate limit cycle", "", "limit_cycle", False),
    ("final F1", "N", "final_forces_N.F1", False),
    ("final F2", "N", "final_forces_N.F2", False),
    ("final Fs1y", "N", "final_forces_N.Fs1y", False),
    ("final Fs2y", "N", "final_forces_N.Fs2y", False),
    ("min friction margin (grasped)", "N", "min_friction_margin_N", False),
    ("grasp held", "", "grasp_held", False),
    ("slip events", "", "slip_events", False),
    ("first slip", "s", "first_slip_t_s", False),
    ("max grasp mismatch", "m", "max_grasp_mismatch_m", False),
    ("load drop below the grasp height", "m", "load_drop_m", False),
    ("drop", "s", "drop_t_s", False),
)


def metrics_table(
    metrics: Mapping, controllers: Sequence[str], metrics_file: str = "metrics.json"
) -> list[str]:
    """Markdown table lines: one row per quantity (and joint), one column per controller, and the
    key of each number in ``metrics_file`` (under ``runs.<controller>``)."""
    runs = metrics["runs"]
    header = ["quantity", "unit", "joint"] + [LABEL.get(c, c) for c in controllers]
    rows = []
    for name, unit, key, per_joint in TABLE_ROWS:
        if not any(
            _get(runs[c], key.split(".")[0]) is not None or key.split(".")[0] in runs[c]
            for c in controllers
        ):
            continue
        for i, j in enumerate(JOINT_NAMES if per_joint else [None]):
            k = f"{key}[{i}]" if per_joint else key
            cells = [_cell(runs[c], k, unit) for c in controllers]
            rows.append([name, unit, j or ""] + cells + [f"`runs.<c>.{k}`"])
    return table(header + [f"key in `{metrics_file}`"], rows)


def _resolution_text() -> str:
    """'values below 1e-09 N, ... in magnitude', from :data:`markdown.RESOLUTION`."""
    by: dict[float, list[str]] = {}
    for unit, r in RESOLUTION.items():
        by.setdefault(r, []).append(unit)
    parts = [f"{r:g} {' / '.join(us)}" for r, us in by.items()]
    return "magnitudes below " + ", ".join(parts)


def _cell(run: Mapping, key: str, unit: str) -> str:
    """One metric of one run as table text; the load drop of a load that left the grasp as
    when it did (:func:`dualarm_reporting.markdown.load_drop`)."""
    if key == "load_drop_m":
        return load_drop(run)
    return fmt(_get(run, key), unit)


def _events_lines(events: Mapping) -> list[str]:
    out = []
    for c, evs in events.items():
        kinds: dict[str, list] = {}
        for e in evs:
            kinds.setdefault(e.get("kind", "?"), []).append(float(e.get("t_s", math.nan)))
        if not kinds:
            out.append(f"- {LABEL.get(c, c)}: no events")
            continue
        parts = [f"`{k}` x{len(ts)} (first at {min(ts):.3f} s)" for k, ts in kinds.items()]
        out.append(f"- {LABEL.get(c, c)}: " + ", ".join(parts))
    return out


def _recording_lines(d: Path, ctrls: Sequence[str]) -> list[str]:
    """What the bags say of messages that never reached the recorder (nothing for bags that keep
    no such record)."""
    from dualarm_recording.bag import bag_lost

    out = []
    for c in ctrls:
        lost = bag_lost(d / "bag" / c) if (d / "bag" / c).is_dir() else None
        if lost is None:
            continue
        if lost:
            out.append(
                f"**Warning:** `bag/{c}` lacks {sum(lost.values())} messages that never reached "
                f"the recorder "
                "(gaps in the publication sequence numbers): "
                + ", ".join(f"`{t}` {n}" for t, n in sorted(lost.items()))
                + "."
            )
        else:
            out.append(
                f"`bag/{c}`: every message published on its reliable topics reached the recorder."
            )
    return [""] + out if out else []


def _limit_cycle_lines(metrics: Mapping) -> list[str]:
    """The limit-cycle criterion of ``metrics.json``, in words (nothing for older files)."""
    c = metrics.get("limit_cycle_criterion")
    if not c:
        return []
    return [
        "",
        "*Sample-rate limit cycle*: yes when abs(u(k+1) - u(k)) > "
        f"{fmt(c['max_abs_torque_step_Nm'])} N m on any joint, after the first "
        f"{fmt(c['skip_start_s'] * 1e3)} ms and outside the "
        f"{fmt(c['skip_after_grasp_s'] * 1e3)} ms after t_grasp (the 'checked' steps). A "
        "sign-reversal fraction near 1 means the torque changes direction on every sample; the "
        "torque noise alone gives about 0.5.",
    ]


def write_run_animation(run: RunData, controller: str | None = None) -> Animation:
    """``run.directory/animation.gif`` (and ``.mp4`` where ffmpeg exists) of the run's first
    controller (PI+PD when it is there); of ``controller``: ``animation_<controller>.gif``."""
    c = controller or _controllers(run)[0]
    return write_animation(
        run.series[c],
        run.events[c],
        run.robot,
        run.task,
        run.directory / (animation_name(c) if controller else ANIMATION),
        title=f"{run.plant_model} plant model, {LABEL.get(c, c)} ({c})",
        slip_tolerance_N=run.slip_tolerance_N,
    )


def animation_name(controller: str) -> str:
    """File name of the animation of a directory's other runs (``animation.gif``: the first)."""
    return f"animation_{controller}.gif"


def _controllers(run: RunData) -> list[str]:
    return [c for c in CONTROLLER_TYPES if c in run.series] + [
        c for c in run.series if c not in CONTROLLER_TYPES
    ]


def write_run_report(run: RunData, animation: bool = True) -> Path:
    """Figures into ``run.directory/figures/``, the animation (unless ``animation`` is false) and
    ``run.directory/report.md``; returns the report path."""
    d = run.directory
    m = run.metrics
    ctrls = _controllers(run)
    closed = run.plant_model == "closed_chain" or any(
        e.get("kind") in SLIP_KINDS for evs in run.events.values() for e in evs
    )
    figs = save_all(
        run.series,
        d / "figures",
        robot=run.robot,
        mg_over_2mu=float(m.get("mg_over_2mu_N", run.robot.min_grip_force_N)),
        events=run.events,
        closed_chain=closed,
        t_grasp=run.task.t_grasp,
        mujoco=run.plant_model == "mujoco",
    )
    grip_figs = save_grip_figure(run.series, d / "figures", run.robot, run.task)
    lines = [f"# dualarm run report: `{run.plant_model}` plant model", ""]
    lines.append(
        f"Scenario `{m.get('scenario')}`, engine `{m.get('engine')}`, dt = {fmt(m.get('dt'))} s, "
        f"t_end = {fmt(m.get('t_end'))} s, Mg/2mu = {fmt(m.get('mg_over_2mu_N'))} N, "
        f"t_grasp = {fmt(run.task.t_grasp)} s."
    )
    lines.append("")
    lines.append(
        "Controllers: "
        + ", ".join(f"{LABEL.get(c, c)} (`{c}`, data from `{run.sources[c]}`)" for c in ctrls)
        + "."
    )
    missing = [c for c in CONTROLLER_TYPES if c not in ctrls]
    if missing:
        lines.append(f"Not in this run: {', '.join(f'`{c}`' for c in missing)}.")
    lines += _recording_lines(d, ctrls)
    lines += ["", "## Metrics", ""]
    lines.append(
        f"Every number is `{run.metrics_file}` rounded to 4 significant digits and to what the "
        f"model resolves ({_resolution_text()} show as 0); a load that left the grasp shows "
        "when it dropped instead of how far. The last column gives its key (`<c>` = the "
        "controller)."
    )
    lines.append("")
    lines += metrics_table(m, ctrls, run.metrics_file)
    lines += _limit_cycle_lines(m)
    lines += ["", "## Events", ""] + _events_lines({c: run.events[c] for c in ctrls})
    if animation:
        anim = write_run_animation(run)
        c0 = ctrls[0]
        lines += ["", "## Animation", ""]
        lines.append(
            f"The {LABEL.get(c0, c0)} run, one frame per {FRAME_PERIOD_S * 1e3:g} ms of sim time "
            f"at {FPS} frames/s (real time): arms, tips, the load coloured by its friction state "
            "(held / at the limit / slipping), the tip forces on the load, the load reference "
            f"and its path; {anim.frames} frames"
            + (f", also as [MP4]({anim.mp4.name})" if anim.mp4 else "")
            + "."
        )
        lines += ["", f"![animation of the {LABEL.get(c0, c0)} run]({ANIMATION})"]
        # every other run of the directory too (PD only, the grip-force runs), to compare
        for c in ctrls[1:]:
            a = write_run_animation(run, c)
            lines += [
                "",
                f"The {LABEL.get(c, c)} run ({a.frames} frames): "
                f"![animation of the {LABEL.get(c, c)} run]({a.gif.name})",
            ]
    lines += ["", "## Figures", ""]
    for name, path in figs.items():
        lines += [f"### {FIGURES[name]}", "", f"![{FIGURES[name]}](figures/{path.name})", ""]
    for name, path in grip_figs.items():
        lines += [f"### {GRIP_CAPTION}", "", f"![{GRIP_CAPTION}](figures/{path.name})", ""]
    report = d / "report.md"
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report


def write_parent_report(
    parent: Path, reports: Mapping[str, Path], runs: Mapping[str, RunData]
) -> Path:
    """``parent/report.md`` linking every plant model's report, with a short summary table."""
    lines = ["# dualarm run report", "", "One report per plant model:", ""]
    for model, rep in reports.items():
        lines.append(f"- [`{model}` plant model]({rep.relative_to(parent).as_posix()})")
    lines += [
        "",
        "## Summary",
        "",
    ]
    lines += table(
        (
            "plant model",
            "controller",
            "max abs(e(t_end)) (rad)",
            "F1(t_end) (N)",
            "F2(t_end) (N)",
            "min friction margin (N)",
            "grasp held",
            "slip events",
            "load drop",
        ),
        [
            (
                model,
                LABEL.get(c, c),
                fmt(max(r["final_abs_error_rad"]), "rad"),
                fmt(r["final_forces_N"]["F1"], "N"),
                fmt(r["final_forces_N"]["F2"], "N"),
                fmt(r.get("min_friction_margin_N"), "N"),
                r.get("grasp_held"),
                r.get("slip_events"),
                load_drop(r, " m"),
            )
            for model, run in runs.items()
            for c, r in run.metrics["runs"].items()
        ],
    )
    anims = [(m, r) for m, r in reports.items() if (r.parent / ANIMATION).exists()]
    if anims:
        lines += ["", "## Animations", ""]
    for model, rep in anims:
        gif = (rep.parent / ANIMATION).relative_to(parent).as_posix()
        lines += [f"`{model}` model:", "", f"![animation, {model} model]({gif})", ""]
    lines += ["", "## Interaction forces", ""]
    for model, rep in reports.items():
        fig = (
            (rep.parent / "figures" / "fig11_interaction_forces.png")
            .relative_to(parent)
            .as_posix()
        )
        lines += [f"`{model}` model:", "", f"![Fig. 11, {model} model]({fig})", ""]
    out = parent / "report.md"
    out.write_text("\n".join(lines).rstrip() + "\n")
    return out


def _is_run_dir(d: Path) -> bool:
    return (d / "metrics.json").exists() or any(d.glob("timeseries_*.csv")) or (d / "bag").is_dir()


def build_report(
    directory: str | Path, params: Sequence[Path] = (), animation: bool = True
) -> Path:
    """Report a run directory, or a parent of plant-model run directories; returns the top
    report.md. ``animation``: write each run directory's ``animation.gif`` too."""
    d = Path(directory)
    if not d.is_dir():
        raise ReportError(f"{d}: not a directory")
    if _is_run_dir(d):
        return write_run_report(load_run(d, params), animation)
    subs = [d / m for m in PLANT_MODELS if _is_run_dir(d / m)]
    if not subs:
        raise ReportError(
            f"{d}: neither a run directory (metrics.json, timeseries_*.csv, bag/) nor a parent "
            f"of {', '.join(f'{m}/' for m in PLANT_MODELS)}"
        )
    runs, reports = {}, {}
    if len(subs) == 1 or (os.cpu_count() or 1) == 1:
        for s in subs:
            reports[s.name], runs[s.name] = _report_one(s, params, animation)
    else:
        # One process per plant model: the figures and animations are CPU-bound and independent.
        import concurrent.futures as cf
        import multiprocessing as mp

        n = min(len(subs), os.cpu_count() or 1)
        with cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
            futures = {s.name: pool.submit(_report_one, s, params, animation) for s in subs}
            for name, fut in futures.items():
                reports[name], runs[name] = fut.result()
    return write_parent_report(d, reports, runs)


def _report_one(d: Path, params: Sequence[Path], animation: bool) -> tuple[Path, RunData]:
    run = load_run(d, params)
    return write_run_report(run, animation), run


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dualarm-report", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "dir", type=Path, help="run directory (or a parent with paper/ and closed_chain/)"
    )
    p.add_argument(
        "--params",
        type=Path,
        action="append",
        default=[],
        help="params file with the run's robot/task values (default: the scenario's files)",
    )
    p.add_argument(
        "--no-animation",
        action="store_true",
        help="do not write animation.gif (the figures and report.md only)",
    )
    a = p.parse_args(argv)
    try:
        report = build_report(a.dir, a.params, animation=not a.no_animation)
    except (ReportError, FileNotFoundError, ValueError) as exc:
        print(f"dualarm-report: error: {exc}", file=sys.stderr)
        return 2
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
