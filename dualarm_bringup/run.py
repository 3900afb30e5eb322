"""``dualarm-run``: run the paper scenario, through the ROS graph (default) or in-process.

    dualarm-run [--engine ros|inprocess] [--controller pi_pd|pd|both]
                [--plant paper|closed_chain|mujoco|all|both] [--grip off|on|both]
                [--out DIR] [--scenario NAME|FILE] [--params FILE ...] [--t-end S] ...

Writes, per plant model, ``metrics.json``, ``timeseries_<controller>.csv`` and
``events_<controller>.json`` (docs/architecture.md, "Run directory"), then the report.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from dualarm_msgs_util.names import CONTROLLER_TYPES, PLANT_MODELS
from dualarm_msgs_util.names import check_namespace, run_name
from dualarm_msgs_util.params import ParamError, load_documents
from dualarm_msgs_util.progress import Bar
from dualarm_msgs_util.param_files import default_param_files

from dualarm_engine.config import RunConfig, check_documents, node_overrides
from dualarm_engine.metrics import build_metrics, run_metrics, run_metrics_csv, write_metrics
from dualarm_engine.timeseries import write_csv, write_events

if TYPE_CHECKING:
    from dualarm_engine.inprocess import EngineResult


def graph_schemas() -> dict:
    """Node name -> full parameter schema of every node of the graph (what params files may
    set)."""
    from dualarm_engine.schemas import graph_schemas as _gs

    return _gs()


#: ``--plant`` values that name several models, run one after the other.
PLANT_GROUPS = {"all": PLANT_MODELS, "both": ("paper", "closed_chain")}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="dualarm-run",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_what_runs(p)
    _add_how_it_runs(p)
    return p.parse_args(argv)


def _add_what_runs(p: argparse.ArgumentParser) -> None:
    """The options that say what runs: engine, controllers, plant models, grip, inputs, output."""
    p.add_argument(
        "--engine",
        choices=("ros", "inprocess", "hardware"),
        default="ros",
        help="ros: every node its own process over DDS (default); inprocess: the same core "
        "classes in one loop; hardware: the controller side only (relay, trajectory, four "
        "controllers, bridge) against a running robot (docs/hardware.md)",
    )
    p.add_argument(
        "--controller",
        choices=CONTROLLER_TYPES + ("both",),
        default="both",
        help="pi_pd, pd (the paper's conventional controller) or both, one after the other "
        "(default both)",
    )
    p.add_argument(
        "--plant",
        choices=PLANT_MODELS + tuple(PLANT_GROUPS),
        default="all",
        help="plant model: paper, closed_chain, mujoco, all (every model, the default) or both "
        "(paper and closed_chain)",
    )
    p.add_argument(
        "--grip",
        choices=GRIP_MODES,
        default="off",
        help="grip-force control (grip_controller): off (default, the paper's open-loop grip "
        "feed-forward), on, or both; a run with it is named <controller>_grip. The paper model "
        "prescribes its forces, so it always runs without",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="run directory (default results/<date>-<time>); one holding an earlier run is "
        "refused unless --overwrite",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="--out may hold an earlier run: it is cleared first",
    )
    p.add_argument(
        "--scenario",
        default="paper",
        help="scenario name in params/scenarios/ or a YAML file (default paper)",
    )
    p.add_argument(
        "--params",
        type=Path,
        action="append",
        default=[],
        help="extra ROS 2 params file applied after the defaults, the plant model's grasp file "
        "(params/grasps/) and the scenario (repeatable)",
    )


def _add_how_it_runs(p: argparse.ArgumentParser) -> None:
    """The options that say how it runs: length, timing, graph shape, DDS, recording, output."""
    p.add_argument("--t-end", type=float, default=None, help="override the scenario's t_end_s (s)")
    p.add_argument(
        "--composed",
        action="store_true",
        help="ros engine: all nodes in one process on one executor",
    )
    p.add_argument(
        "--timing",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="ros engine: plant timing mode (default lockstep)",
    )
    p.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        help="ros engine, realtime: sim seconds per wall second (plant parameter "
        "real_time_factor)",
    )
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ros engine: ROS_DOMAIN_ID, 0..232, that must be free (default: a free one of "
        "100..199)",
    )
    p.add_argument(
        "--namespace",
        default="/",
        help="ros engine: ROS namespace of the whole graph (e.g. /cell1); relative topic names "
        "resolve under it (default /)",
    )
    p.add_argument(
        "--no-record", action="store_true", help="ros and hardware engines: do not record a bag"
    )
    p.add_argument(
        "--live",
        metavar="[HOST:]PORT",
        default=None,
        help="ros and hardware engines: show the run live in Foxglove, a WebSocket server on "
        "PORT (host 127.0.0.1, this machine only, unless given; Foxglove: Open connection -> "
        "ws://HOST:PORT); docs/recording.md",
    )
    p.add_argument(
        "--live-rate-hz",
        type=float,
        default=None,
        help="--live: messages per topic per wall second (default 30)",
    )
    p.add_argument(
        "--controllers",
        choices=("manager", "per_joint"),
        default=None,
        help="the controller side: manager (controller_manager_node: the four controllers and "
        "the reference in one node and one update loop, as a ros2_control controller_manager; "
        "the hardware engine's default) or per_joint (one fuzzy_controller_node per joint and a "
        "trajectory_node; the ros engine's default, as the design card asks)",
    )
    p.add_argument(
        "--separate",
        action="store_true",
        help="hardware engine, --controllers per_joint: every node its own process (default: "
        "composed in one process, each its own rclpy node)",
    )
    p.add_argument(
        "--fifo-priority",
        type=int,
        default=0,
        help="hardware engine: SCHED_FIFO priority of the controller manager's process (or of "
        "the composed per-joint process), as a ros2_control controller_manager's update thread "
        "(default 0: the normal policy)",
    )
    p.add_argument(
        "--robot-timeout",
        type=float,
        default=60.0,
        help="hardware engine: wall time (s) to wait for the robot's first state (default 60)",
    )
    p.add_argument(
        "--no-report", action="store_true", help="do not build report.md and the figures"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _reach_error(exc, config: RunConfig) -> str:
    """The trajectory check's error with the parameters (value and file) that put the target
    there (the trajectory node's values as its process resolves them, from the run's documents
    and overrides)."""
    from dualarm_msgs_util.names import TRAJECTORY_NODE

    res = config.node_params(TRAJECTORY_NODE)
    keys = ["link_length_m", "base_distance_m", "load_width_m"]
    if getattr(exc, "time", None) is not None and exc.time < res.values["t_grasp_s"]:
        keys += ["initial_joint_positions_rad", "load_initial_m", "t_grasp_s"]
    else:
        keys += ["load_initial_m", "load_final_m", "transport_rate_1_s2"]
    if getattr(exc, "kind", "") == "singularity":
        keys.append("singularity_margin_min_abs_sin")
    else:
        keys.append("workspace_margin_m")
    named = "; ".join(
        f"{k} = {res.values[k]!r} ({res.origin.get(k, 'default')})"
        for k in keys
        if k in res.values
    )
    return f"{TRAJECTORY_NODE}: reference out of reach: {exc}; set by: {named}"


def check_options(args) -> None:
    """Every option on its own, before anything starts (UsageError: exit 2)."""
    from .preflight import UsageError, check_domain_id, check_positive

    check_positive("--t-end", args.t_end)
    check_positive("--real-time-factor", args.real_time_factor)
    if args.real_time_factor is not None and args.timing != "realtime":
        raise UsageError(
            f"--real-time-factor {args.real_time_factor!r}: applies to --timing realtime only "
            f"(--timing is {args.timing})"
        )
    if args.engine == "inprocess":
        for opt, given in (
            ("--composed", args.composed),
            ("--domain-id", args.domain_id is not None),
            ("--timing realtime", args.timing == "realtime"),
        ):
            if given:
                raise UsageError(f"{opt}: applies to --engine ros only")
    if args.engine == "inprocess" and args.controllers is not None:
        raise UsageError("--controllers: applies to --engine ros and --engine hardware only")
    if args.separate and args.engine == "hardware" and args.controllers != "per_joint":
        raise UsageError(
            "--separate: applies to --controllers per_joint (the controller manager is one "
            "process)"
        )
    if args.domain_id is not None:
        check_domain_id(args.domain_id)
    check_live(args)


def check_live(args) -> None:
    """``--live`` and ``--live-rate-hz``: parsed into ``args.live_address`` / ``args.live_rate``
    (UsageError naming the value; a port another program listens on is refused here)."""
    from dualarm_recording.live import DISPLAY_RATE_HZ, check_rate, parse_address

    from .launch import check_live_address
    from .preflight import UsageError

    args.live_address, args.live_rate = None, DISPLAY_RATE_HZ
    if args.live is None:
        if args.live_rate_hz is not None:
            raise UsageError("--live-rate-hz: applies with --live only")
        return
    if args.engine == "inprocess":
        raise UsageError("--live: applies to --engine ros and --engine hardware only")
    try:
        args.live_address = parse_address(args.live)
        check_live_address(args.live_address)
        if args.live_rate_hz is not None:
            args.live_rate = check_rate(args.live_rate_hz)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not args.live_address.loopback:
        print(
            f"dualarm-run: warning: --live {args.live_address}: anyone who reaches this address "
            "sees the run (the server has no authentication and no TLS)",
            file=sys.stderr,
        )


#: Values of ``--grip``.
GRIP_MODES = ("off", "on", "both")


def grip_variants(mode: str, plant: str) -> list[bool]:
    """Whether each run of a controller has grip-force control, for ``--grip mode`` and
    ``plant``. The paper model prescribes its contact forces: no internal force to control."""
    if plant == "paper":
        return [False]
    return {"off": [False], "on": [True], "both": [False, True]}[mode]


def run_one(
    engine: str,
    files,
    plant: str,
    controller: str,
    out_dir: Path,
    args,
    grip: bool = False,
    config: RunConfig | None = None,
) -> EngineResult:
    """One run. ``config``: the run's configuration as ``main`` resolved it (the in-process
    engine runs it as it is; None: resolved here from ``files``)."""
    overrides = node_overrides(plant, controller, args.t_end, grip=grip)
    if args.real_time_factor is not None:
        overrides.setdefault("plant", {})["real_time_factor"] = float(args.real_time_factor)
    if engine == "inprocess":
        # the compiled core (numba) only for an in-process run: a graph's runs do without it
        from dualarm_engine.inprocess import Components, run_inprocess

        if config is None:
            config = RunConfig.from_files(files, overrides, grip=grip, cache=True)
        comp = Components.from_config(config)
        name = run_name(controller, grip)
        bar = Bar(comp.task.t_end, f"{plant}/{name}", enabled=not args.no_progress)
        try:
            return run_inprocess(comp, progress=bar.update_to)
        finally:
            bar.close()
    from .orchestrator import run_ros_graph

    return run_ros_graph(
        files,
        plant,
        controller,
        out_dir,
        overrides=overrides,
        domain_id=args.domain_id,
        composed=args.composed,
        timing_mode=args.timing,
        record=not args.no_record,
        progress=not args.no_progress,
        namespace=args.namespace,
        load_series=False,  # the collector streamed it to the run directory: metrics from the file
        run_name=run_name(controller, grip),
        controllers=args.controllers or "per_joint",
        live=args.live_address,
        live_rate_hz=args.live_rate,
    )


def summary_lines(doc: dict) -> list[str]:
    """The run's summary for the terminal: one line per controller, its numbers as report.md
    shows them (``dualarm_reporting.markdown``: 4 significant digits, a value below what the
    model resolves as 0, a load that left the grasp as when it dropped)."""
    from dualarm_reporting.markdown import fmt, load_drop

    lines = [
        f"{doc['plant_model']} model ({doc['engine']}), t_end {doc['t_end']:g} s, dt "
        f"{doc['dt']:g} s, "
        f"Mg/2mu = {doc['mg_over_2mu_N']:.2f} N"
    ]
    lines.append(
        f"  {'controller':<10} {'max |e(t_end)| rad':>18} {'F1(t_end) N':>12} {'F2(t_end) N':>12} "
        f"{'min margin N':>13} {'grasp held':>10} {'slips':>6}  load drop"
    )
    for c, m in doc["runs"].items():
        lines.append(
            f"  {c:<10} {fmt(max(m['final_abs_error_rad']), 'rad'):>18} "
            f"{fmt(m['final_forces_N']['F1'], 'N'):>12} "
            f"{fmt(m['final_forces_N']['F2'], 'N'):>12} "
            f"{fmt(m['min_friction_margin_N'], 'N'):>13} "
            f"{fmt(m['grasp_held']):>10} {fmt(m['slip_events']):>6}  {load_drop(m, ' m')}"
        )
    return lines


def _interrupt(signum, _frame):
    # SIGTERM / SIGHUP end the run like Ctrl-C: every started process is stopped and reaped.
    raise KeyboardInterrupt


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    # `kill -USR1`: where is it stuck? (to the real stderr, whatever sys.stderr is now)
    faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)
    from dualarm_trajectory.reference import TrajectoryError, TrajectoryGenerator

    from .preflight import PendingClaim, check_out_dir, prepare_out_dir, run_bytes

    files = default_param_files(args.scenario) + list(args.params)
    claim = pending = None
    try:
        check_options(args)
        args.namespace = check_namespace(args.namespace)
        if args.engine == "ros":
            from dualarm_msgs_util.dds import graph_env

            # The domain probe listens (1.5 s) while the files are read and checked below.
            pending = PendingClaim(args.domain_id, graph_env)
        # Every params file is read, parsed and checked once (cache: the plant models' runs
        # share the node files and the scenario).
        check_documents(load_documents(files, cache=True))
        # Resolve every run's configuration up front: every bad value is reported before
        # anything runs.
        plants = list(PLANT_GROUPS.get(args.plant, (args.plant,)))
        # Each plant model's runs also read its grasp file (params/grasps/), before the
        # scenario and the --params files.
        plant_files = {
            p: default_param_files(args.scenario, p) + list(args.params) for p in plants
        }
        controllers = list(CONTROLLER_TYPES) if args.controller == "both" else [args.controller]
        comps: dict[tuple, RunConfig] = {}
        if args.grip != "off" and (args.engine == "hardware" or args.timing != "lockstep"):
            raise ValueError(
                f"--grip {args.grip}: grip-force control runs in the in-process engine and in "
                "the lockstep ROS graph only (the plant waits for the grip torques like for "
                "every other torque; docs/interfaces.md, grip/torques), not with "
                + ("--engine hardware" if args.engine == "hardware" else "--timing realtime")
            )
        for plant in plants:
            for c in controllers:
                for grip in grip_variants(args.grip, plant):
                    ov = node_overrides(plant, c, args.t_end, grip=grip)
                    cfg = comps[plant, c, grip] = RunConfig.from_files(
                        plant_files[plant], ov, grip=grip, cache=True
                    )
                    try:
                        TrajectoryGenerator(cfg.robot, cfg.task, cfg.trajectory).check()
                    except TrajectoryError as exc:
                        raise ParamError(_reach_error(exc, cfg)) from None
        task = next(iter(comps.values())).task
        out = args.out or Path("results") / time.strftime("%Y%m%d-%H%M%S")
        need = run_bytes(task.n_steps, len(comps))
        check_out_dir(out, overwrite=args.overwrite, need_bytes=need)
        if pending is not None:
            claim, pending = pending.finish(), None
            args.domain_id = claim.domain
    except (ParamError, ValueError) as exc:  # preflight's UsageError is a ValueError
        print(f"dualarm-run: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dualarm-run: interrupted before the run started", file=sys.stderr)
        return 130
    finally:
        if pending is not None:  # a bad file or option: the probe is not needed
            pending.cancel()
    if task.t_end < task.t_grasp:
        src = "--t-end" if args.t_end is not None else "t_end_s"
        print(
            f"dualarm-run: warning: {src} = {task.t_end:g} s ends before the grasp (t_grasp_s = "
            f"{task.t_grasp:g} s): no transport phase, grasp_held is False and the transport "
            "metrics are null",
            file=sys.stderr,
        )
    try:
        prepare_out_dir(out, overwrite=args.overwrite, argv=["dualarm-run", *argv])
        return _run(args, files, plant_files, plants, controllers, comps, out)
    finally:
        if claim is not None:
            claim.release()


def _run(args, files, plant_files, plants, controllers, comps, out: Path) -> int:
    if args.engine == "hardware":
        return hardware_main(args, files, controllers, next(iter(comps.values())).task, out)
    scenario = Path(args.scenario).stem
    summary = {}
    for plant in plants:
        pdir = out / plant if len(plants) > 1 else out
        runs = {}
        for c, grip in [(c, g) for c in controllers for g in grip_variants(args.grip, plant)]:
            name = run_name(c, grip)
            try:
                res = run_one(
                    args.engine,
                    plant_files[plant],
                    plant,
                    c,
                    pdir,
                    args,
                    grip=grip,
                    config=comps[plant, c, grip],
                )
            except KeyboardInterrupt:
                print("dualarm-run: interrupted; every process was stopped", file=sys.stderr)
                return 130
            except Exception as exc:  # noqa: BLE001 - report any failure of the run plainly
                print(f"dualarm-run: {plant}/{name} failed: {exc}", file=sys.stderr)
                return 1
            lost = res.info.get("ros", {}).get("bag_lost_messages")
            if lost:
                print(
                    f"dualarm-run: warning: {plant}/{name}: {sum(lost.values())} messages never "
                    f"reached the recorder "
                    f"(the bag lacks them; the time series is complete): "
                    + ", ".join(f"{t} {n}" for t, n in lost.items()),
                    file=sys.stderr,
                )
            if res.series_path is None:
                write_csv(res.series, pdir / f"timeseries_{name}.csv")
            write_events(res.events, pdir / f"events_{name}.json")
            task_c = comps[plant, c, grip].task
            if res.series is not None:
                runs[name] = run_metrics(res.series, res.events, task_c)
            else:
                runs[name] = run_metrics_csv(res.series_path, res.events, task_c)
            runs[name]["wall_s"] = res.wall_s
            runs[name].update(res.info)
        comp = comps[plant, controllers[0], grip_variants(args.grip, plant)[0]]
        doc = build_metrics(
            runs,
            scenario=scenario,
            plant_model=plant,
            engine=args.engine,
            robot=comp.robot,
            task=comp.task,
        )
        write_metrics(doc, pdir / "metrics.json")
        summary[plant] = str(pdir / "metrics.json")
        print("\n".join(summary_lines(doc)))
    if len(plants) > 1:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_report:
        try:
            from dualarm_reporting.report import build_report

            report = build_report(out)
            print(f"report: {report}")
        except ImportError:
            pass
    print(f"results: {out}")
    return 0


def hardware_main(args, files, controllers, task, out: Path) -> int:
    """``--engine hardware``: one run per controller against the running robot (docs/hardware.md);
    ``metrics.json``, the time series from the bag, ``report_hardware.md``."""
    from .hardware import hardware_metrics, run_hardware_graph
    from dualarm_reporting.hardware_report import write_hardware_report

    runs = {}
    ov = {"/**": {"t_end_s": float(args.t_end)}} if args.t_end is not None else {}
    side = args.controllers or "manager"
    for c in controllers:
        try:
            res = run_hardware_graph(
                files,
                c,
                out,
                overrides=ov,
                domain_id=args.domain_id,
                controllers=side,
                composed=not args.separate,
                record=not args.no_record,
                progress=not args.no_progress,
                robot_timeout_s=args.robot_timeout,
                fifo_priority=args.fifo_priority,
                live=args.live_address,
                live_rate_hz=args.live_rate,
            )
        except KeyboardInterrupt:
            print("dualarm-run: interrupted; every process was stopped", file=sys.stderr)
            return 130
        except Exception as exc:  # noqa: BLE001 - report any failure of the run plainly
            print(f"dualarm-run: hardware/{c} failed: {exc}", file=sys.stderr)
            return 1
        if res.series is not None:
            write_csv(res.series, out / f"timeseries_{c}.csv")
        runs[c] = hardware_metrics(res.series, res.info["hardware"], task)
    doc = {
        "scenario": Path(args.scenario).stem,
        "engine": "hardware",
        "dt": task.dt,
        "t_end": task.t_end,
        "runs": runs,
    }
    write_metrics(doc, out / "metrics.json")
    for c, m in runs.items():
        r, b = m["relay"], m["bridge"]
        err = (m.get("max_abs_error_rad") or {}).get("approach")
        lat = [b.get(k) for k in ("latency_p50_s", "latency_p99_s")]
        how = "manager" if side == "manager" else ("separate" if args.separate else "composed")
        print(
            f"hardware ({how}), {c}: "
            f"{r.get('published')} states forwarded ({r.get('not_forwarded')} not), "
            f"{b.get('sent')} vectors; command latency p50/p99 "
            + "/".join("-" if x is None else f"{x * 1e3:.2f}" for x in lat)
            + " ms"
            + (f"; max |e| approach {max(err):.3g} rad" if err else "")
        )
    if not args.no_report:
        print(f"report: {write_hardware_report(out, doc)}")
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
