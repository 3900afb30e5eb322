"""``make bench``: how fast the graph runs and how well it keeps up with a robot. Not a test.

    python -m tools.bench [--out DIR] [--repeat N] [--scenario paper_1khz] [--skip PART ...]

Parts, all at dt = 1 ms (``params/scenarios/paper_1khz.yaml``: the paper's task with factors
retuned for 1 kHz), results side by side in ``DIR/bench.json``, ``DIR/bench.md`` (the tables of
docs/results.md) and ``DIR/latency.png``:

* ``lockstep``: control steps per second of the 4 s scenario per engine -- the in-process loop,
  the ROS graph as separate processes and composed, with the per-joint controller side and with
  the controller manager -- every ROS run checked bit-identical to the in-process one (a fast but
  wrong configuration cannot look good); with the no-compute probe of the per-joint graph's shape
  (``tools/lockstep_probe.py``, its floor) and the in-process engine as ratios. Targets: the
  manager separate (plant, manager, disturbance) >= 1,500 steps/s, composed >= 3,000.
* ``realtime``: ``--composed --timing realtime --real-time-factor 1.0``, both controller sides:
  missed deadlines (target < 1 % with the manager).
* ``hardware``: ``dualarm-run --engine hardware`` against the free-running stand-in robot (its own
  process at SCHED_FIFO 10) over the approach (0-2 s, free arms): the controller manager at 1 kHz
  (its normal policy, SCHED_FIFO, and SCHED_FIFO with two CPU-bound processes beside it), at
  2 kHz (the default dt of 0.5 ms), with a recorder, and the per-joint side composed for the
  ratio: the share of robot updates with a fresh command (targets at 1 kHz: >= 99.5 %, >= 99 %
  beside the two processes; goal at 2 kHz >= 99 %), the applied command's age (p99 <= 2
  updates), the max approach error against the one-update-delay ideal (the same cores with
  exactly one update of delay, computed here; target within 2x).

* ``live``: what the live view (``dualarm-run --live``) costs a lockstep run with one Foxglove
  client subscribed to every topic (``tools/foxglove_client.py``), for the per-joint graph as
  separate processes and for the manager composed: steps per second with and without, runs
  alternated, best of ``repeat`` each, every run checked bit-identical to the in-process one.
  Target: <= 10 % fewer steps per second.

* ``plant_cost``: the cost of one control step of each plant model (``interaction`` + ``step``),
  side by side: the torques of an in-process run of that model are replayed into a fresh plant (the
  same states, bit for bit, checked) and only the plant calls are timed; best of ``max(3,
  repeat)``.
  In the paper's defaults the mujoco load drops at 2.15 s (fewer contacts after), so the held grasp
  (``grip_safety_factor`` 10) is measured for closed_chain and mujoco too. ``--plant-cost-only``
  skips the engine runs (``DIR/plant_cost.json``).

The machine's load average is recorded with every part: on a shared machine it decides much.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.timeseries import joint_columns
from dualarm_msgs_util.names import JOINT_NAMES, PLANT_MODELS
from dualarm_msgs_util.param_files import default_param_files, params_dir
from dualarm_reporting.markdown import table

TARGETS = {
    "manager_separate_steps_per_s": 1500.0,
    "manager_composed_steps_per_s": 3000.0,
    "realtime_missed_fraction": 0.01,
    "manager_fresh_1khz": 0.995,
    "manager_fresh_loaded": 0.99,
    "manager_fresh_2khz": 0.99,
    "age_p99_periods": 2.0,
    "error_over_ideal": 2.0,
    "live_cost_fraction": 0.10,
}
#: The manager's SCHED_FIFO priority in the bench: above the stand-in robot's 10 (a robot's
#: controller_manager runs its update at 50; here the robot is the lower one, so that our update,
#: once woken, is not preempted by the robot's own loop on the same core).
MANAGER_FIFO = 20
APPROACH_S = 2.0


def _same(a: dict, b: dict) -> float:
    """Largest absolute difference of two series (inf if shapes or NaN positions differ)."""
    worst = 0.0
    for c in a:
        x, y = np.asarray(a[c]), np.asarray(b[c])
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            return float("inf")
        m = ~np.isnan(x) & (x != y)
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
    from dualarm_sim.plants import make_plant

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


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _domain(i: int) -> int:
    return 150 + (os.getpid() + 7 * i) % 60


# -- lockstep -----------------------------------------------------------------------------------
ENGINES = (
    "inprocess",
    "ros separate",
    "ros composed",
    "manager separate",
    "manager composed",
    "probe separate",
    "probe composed",
)


def bench_lockstep(files, repeat: int, plant: str, controller: str) -> dict:
    from dualarm_bringup.orchestrator import run_ros_graph

    ov = node_overrides(plant, controller)
    rows, ref = [], None
    for rep in range(repeat):
        res = run_inprocess(Components.from_files(files, ov))
        ref = res.series if ref is None else ref
        n = len(ref["t_s"]) - 1
        rows.append(
            {
                "engine": "inprocess",
                "loop_wall_s": res.wall_s,
                "load": _load(),
                "max_diff": _same(res.series, ref),
            }
        )
        for controllers in ("per_joint", "manager"):
            for composed in (False, True):
                with tempfile.TemporaryDirectory() as tmp:
                    r = run_ros_graph(
                        files,
                        plant,
                        controller,
                        tmp,
                        overrides=ov,
                        composed=composed,
                        record=False,
                        progress=False,
                        domain_id=_domain(rep + (10 if controllers == "manager" else 0)),
                        controllers=controllers,
                    )
                eng = ("manager " if controllers == "manager" else "ros ") + (
                    "composed" if composed else "separate"
                )
                rows.append(
                    {
                        "engine": eng,
                        "loop_wall_s": r.wall_s,
                        "load": _load(),
                        "max_diff": _same(r.series, ref),
                        "cpu_s": r.info["ros"].get("cpu_s"),
                    }
                )
        for composed in (False, True):
            out = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "tools.lockstep_probe",
                    "--steps",
                    str(n),
                    "--domain-id",
                    str(_domain(rep + 20)),
                ]
                + (["--composed"] if composed else []),
                capture_output=True,
                text=True,
                timeout=600,
            )
            probe = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(
                {
                    "engine": "probe composed" if composed else "probe separate",
                    "loop_wall_s": probe["wall_s"],
                    "load": _load(),
                }
            )
    n = len(ref["t_s"]) - 1
    summary = {}
    for eng in ENGINES:
        best = min(r["loop_wall_s"] for r in rows if r["engine"] == eng)
        summary[eng] = {
            "loop_wall_s_best": best,
            "steps_per_s": n / best,
            "max_diff": max(
                (r.get("max_diff", 0.0) for r in rows if r["engine"] == eng), default=0.0
            ),
        }
    for eng in ("ros separate", "ros composed", "manager separate", "manager composed"):
        probe = summary["probe " + eng.split()[1]]
        summary[eng]["over_inprocess"] = (
            summary[eng]["steps_per_s"] / summary["inprocess"]["steps_per_s"]
        )
        summary[eng]["over_probe"] = summary[eng]["steps_per_s"] / probe["steps_per_s"]
    return {"steps": n, "summary": summary, "runs": rows}


# -- live view ----------------------------------------------------------------------------------
LIVE_SHAPES = (("per_joint", False), ("manager", True))
#: The clients of the live part: none (the baseline), Foxglove showing the layout of
#: docs/foxglove/ (it subscribes to the topics the panels read), and one subscribed to every topic.
LIVE_CLIENTS = ("none", "layout", "all")


def _watch(address_file: Path, topics, clients: list, stop: threading.Event) -> None:
    """Connect one client as soon as the live view listens (``topics``: None = every one)."""
    from tools.foxglove_client import FoxgloveClient, wait_for_url

    url = wait_for_url(address_file, stop=stop)
    if url is None:
        return
    c = FoxgloveClient(url)
    c.subscribe(topics)
    clients.append(c)


def bench_live(files, repeat: int, plant: str, controller: str) -> dict:
    import socket

    from dualarm_bringup.orchestrator import run_ros_graph
    from dualarm_recording.foxglove import layout_topics
    from dualarm_recording.live import LiveAddress

    ov = node_overrides(plant, controller)
    ref = run_inprocess(Components.from_files(files, ov)).series
    n = len(ref["t_s"]) - 1
    rows = []
    for rep in range(repeat):
        for i, (controllers, composed) in enumerate(LIVE_SHAPES):
            for j, client in enumerate(LIVE_CLIENTS):
                with tempfile.TemporaryDirectory() as tmp:
                    clients: list = []
                    stop = threading.Event()
                    address = None
                    if client != "none":
                        with socket.socket() as sk:
                            sk.bind(("127.0.0.1", 0))
                            address = LiveAddress("127.0.0.1", sk.getsockname()[1])
                        topics = layout_topics() if client == "layout" else None
                        watcher = threading.Thread(
                            target=_watch,
                            args=(
                                Path(tmp) / "logs" / controller / "live.json",
                                topics,
                                clients,
                                stop,
                            ),
                            daemon=True,
                        )
                        watcher.start()
                    try:
                        r = run_ros_graph(
                            files,
                            plant,
                            controller,
                            tmp,
                            overrides=ov,
                            composed=composed,
                            record=False,
                            progress=False,
                            domain_id=_domain(30 + 6 * rep + 3 * i + j),
                            controllers=controllers,
                            live=address,
                        )
                    finally:
                        stop.set()
                        got = sum(len(c.received(t)) for c in clients for t in c.topics())
                        for c in clients:
                            c.close()
                cpu = r.info["ros"].get("cpu_s") or {}
                rows.append(
                    {
                        "shape": f"{controllers} {'composed' if composed else 'separate'}",
                        "client": client,
                        "client_messages": got,
                        "loop_wall_s": r.wall_s,
                        "cpu_s_total": sum(v for v in cpu.values() if v is not None),
                        "load": _load(),
                        "max_diff": _same(r.series, ref),
                    }
                )
                print(
                    f"  {rows[-1]['shape']}, client {client}: {n / r.wall_s:.0f} steps/s, "
                    f"{rows[-1]['cpu_s_total']:.1f} s CPU, the client got {got} messages, "
                    f"load {rows[-1]['load']}",
                    flush=True,
                )
    summary = {}
    for shape in {r["shape"] for r in rows}:
        mine = [r for r in rows if r["shape"] == shape]
        best = {c: min(r["loop_wall_s"] for r in mine if r["client"] == c) for c in LIVE_CLIENTS}
        cpu = {
            c: float(np.median([r["cpu_s_total"] for r in mine if r["client"] == c]))
            for c in LIVE_CLIENTS
        }
        med = {
            c: float(np.median([r["loop_wall_s"] for r in mine if r["client"] == c]))
            for c in LIVE_CLIENTS
        }
        summary[shape] = {
            "steps_per_s": {c: n / best[c] for c in LIVE_CLIENTS},
            "cost_fraction": {c: 1.0 - best["none"] / best[c] for c in LIVE_CLIENTS[1:]},
            # this VM's speed swings by up to 2x from run to run: the medians say more
            "steps_per_s_median": {c: n / med[c] for c in LIVE_CLIENTS},
            "cost_fraction_median": {c: 1.0 - med["none"] / med[c] for c in LIVE_CLIENTS[1:]},
            "cpu_s_median": cpu,
            "max_diff": max(r["max_diff"] for r in mine),
        }
    return {"steps": n, "summary": summary, "runs": rows}


# -- realtime -----------------------------------------------------------------------------------
def bench_realtime(files, plant: str, controller: str, controllers: str = "manager") -> dict:
    from dualarm_bringup.orchestrator import run_ros_graph

    ov = node_overrides(plant, controller)
    ov.setdefault("plant", {})["real_time_factor"] = 1.0
    with tempfile.TemporaryDirectory() as tmp:
        r = run_ros_graph(
            files,
            plant,
            controller,
            tmp,
            overrides=ov,
            composed=True,
            timing_mode="realtime",
            record=False,
            progress=False,
            domain_id=_domain(40 + (controllers == "manager")),
            controllers=controllers,
        )
    rt = r.info["ros"]["realtime"]
    n = len(r.series["t_s"]) - 1
    e = np.column_stack([r.series[f"e_{j}"] for j in JOINT_NAMES])
    return {
        **rt,
        "controllers": controllers,
        "steps": n,
        "missed_fraction": rt["missed_deadlines"] / n,
        "load": _load(),
        "final_abs_error_rad": np.abs(e[-1]).tolist(),
    }


# -- hardware -----------------------------------------------------------------------------------
def ideal_errors(files) -> dict:
    """Max approach error (rad, per joint) of the same cores with 0 and 1 update of delay
    (``files``: the scenario's)."""
    from dualarm_hardware.free_running import one_update_delay_run

    ov = node_overrides("paper", "pi_pd", APPROACH_S)
    ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    comp = Components.from_files(files, ov)
    out = {}
    for delay in (0, 1):
        d = one_update_delay_run(
            comp.robot,
            comp.task,
            comp.plant_params,
            comp.trajectory_params,
            comp.controller_params,
            delay=delay,
        )
        out[delay] = np.abs(d["q_ref"] - d["q"]).max(axis=0).tolist()
    return {"lockstep": out[0], "one_update_delay": out[1]}


#: The hardware configurations: (label, scenario, controllers, composed, record, fifo, hogs).
HARDWARE_CONFIGS = (
    ("manager, 1 kHz", "paper_1khz", "manager", True, False, 0, 0),
    ("manager, 1 kHz, SCHED_FIFO", "paper_1khz", "manager", True, False, MANAGER_FIFO, 0),
    (
        "manager, 1 kHz, SCHED_FIFO, 2 CPU hogs",
        "paper_1khz",
        "manager",
        True,
        False,
        MANAGER_FIFO,
        2,
    ),
    ("manager, 2 kHz, SCHED_FIFO", "paper", "manager", True, False, MANAGER_FIFO, 0),
    (
        "manager, 1 kHz, SCHED_FIFO, paper_1khz_robot",
        "paper_1khz_robot",
        "manager",
        True,
        False,
        MANAGER_FIFO,
        0,
    ),
    (
        "manager + recorder, 1 kHz, SCHED_FIFO",
        "paper_1khz",
        "manager",
        True,
        True,
        MANAGER_FIFO,
        0,
    ),
    ("per-joint composed, 1 kHz", "paper_1khz", "per_joint", True, False, 0, 0),
    (
        "per-joint composed, 1 kHz, SCHED_FIFO",
        "paper_1khz",
        "per_joint",
        True,
        False,
        MANAGER_FIFO,
        0,
    ),
)


def _hogs(n: int) -> list[subprocess.Popen]:
    """``n`` CPU-bound processes (a busy loop each) beside the run."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def bench_hardware(cfg: tuple, i: int) -> dict:
    from dualarm_bringup.hardware import run_hardware_graph
    from dualarm_msgs_util.dds import graph_env

    label, scenario, controllers, composed, record, fifo, hogs = cfg
    files = default_param_files(scenario)
    domain = _domain(50 + i)
    env = graph_env(domain)
    hog_procs = _hogs(hogs)
    with tempfile.TemporaryDirectory() as tmp:
        robot_out = Path(tmp) / "robot.json"
        robot = subprocess.Popen(
            [sys.executable, "-m", "dualarm_hardware.free_running_robot"]
            + [
                a
                for f in files + [params_dir() / "hardware.yaml"]
                for a in ("--params-file", str(f))
            ]
            + ["--t-end", repr(APPROACH_S), "--out", str(robot_out), "--max-wall-s", "120"]
            + ["--answers-from", controllers],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            robot.stdout.readline()
            res = run_hardware_graph(
                files,
                "pi_pd",
                Path(tmp) / "run",
                overrides={"/**": {"t_end_s": APPROACH_S}},
                domain_id=domain,
                controllers=controllers,
                composed=composed,
                record=record,
                progress=False,
                fifo_priority=fifo,
            )
            load = _load()
            out, _ = robot.communicate(timeout=60)
        finally:
            for p in [robot, *hog_procs]:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        rec = json.loads(robot_out.read_text())
    ages = np.array([a for a in rec["age"] if a is not None], dtype=float)
    hw = res.info["hardware"]
    # the raw applied torques over the approach, every robot update (a chatter at the sample rate
    # hides behind a small tracking error)
    i0 = rec["i0"] or 0
    u = np.array(rec["applied"])[i0 : i0 + int(round(APPROACH_S * rec["rate_hz"]))]
    du = np.abs(np.diff(u, axis=0)) if len(u) > 1 else np.zeros((1, 4))
    return {
        "max_abs_torque_N_m": float(np.abs(u).max()) if u.size else None,
        "max_torque_step_N_m": float(du.max()),
        "p99_torque_step_N_m": float(np.percentile(du, 99)),
        "label": label,
        "scenario": scenario,
        "rate_hz": rec["rate_hz"],
        "controllers": controllers,
        "composed": composed,
        "record": record,
        "fifo_priority": fifo,
        "hogs": hogs,
        "load": load,
        "summary": rec["summary"],
        "scheduler": rec["scheduler"],
        "robot_period_p99_s": rec["period_p99_s"],
        "late_updates": rec["late_updates"],
        "relay": hw["relay"],
        "bridge": hw["bridge"],
        "manager": {
            k: (hw.get("manager") or {}).get(k)
            for k in ("update_mean_s", "update_max_s", "overruns", "not_answered")
        },
        "age_histogram": np.bincount(np.clip(ages.astype(int), 0, 50)).tolist()
        if ages.size
        else [],
        "controllers_counts": hw["controllers"],
    }


# -- report -------------------------------------------------------------------------------------
def markdown(doc: dict) -> str:
    """The tables of docs/results.md."""
    L = []
    lv = doc.get("live")
    if lv:
        L += [
            f"Live view, {lv['steps']} lockstep steps, best of {doc['repeat']} (target: <= "
            f"{TARGETS['live_cost_fraction']:.0%} fewer steps/s with one client); client "
            "'layout' subscribes to the topics of docs/foxglove/dualarm.json, 'all' to every "
            "topic; CPU: the graph's processes, median:",
            "",
        ]
        rows = []
        for shape, r in sorted(lv["summary"].items()):
            cpu = r["cpu_s_median"]
            for how, sps, cost in (
                ("best", r["steps_per_s"], r["cost_fraction"]),
                ("median", r.get("steps_per_s_median"), r.get("cost_fraction_median")),
            ):
                if sps is None:
                    continue
                rows.append(
                    (
                        f"{shape}, {how}",
                        f"{sps['none']:.0f}",
                        f"{sps['layout']:.0f} ({cost['layout']:.1%})",
                        f"{sps['all']:.0f} ({cost['all']:.1%})",
                        " / ".join(f"{cpu[c]:.1f}" for c in LIVE_CLIENTS),
                        f"{r['max_diff']:.1e}",
                    )
                )
        L += table(
            (
                "graph",
                "steps/s, no --live",
                "layout client (cost)",
                "all-topics client (cost)",
                "CPU s none / layout / all",
                "max diff",
            ),
            rows,
            align="lrrrrr",
        )
        L += [""]
    ls = doc.get("lockstep")
    if ls:
        s = ls["summary"]
        L += [
            f"Lockstep, {ls['steps']} steps of dt = 1 ms ({doc['scenario']}), best of "
            f"{doc['repeat']}:",
            "",
        ]
        rows = []
        for eng in ENGINES:
            r = s[eng]
            over_in = r.get("over_inprocess", 1.0 if eng == "inprocess" else None)
            over_probe = r.get("over_probe")
            rows.append(
                (
                    eng,
                    f"{r['steps_per_s']:.0f}",
                    "-" if over_in is None else f"{over_in:.2f}",
                    "-" if over_probe is None else f"{over_probe:.2f}",
                    f"{r['max_diff']:.1e}" if eng.split()[0] != "probe" else "-",
                )
            )
        L += table(
            (
                "engine",
                "steps/s",
                "x in-process",
                "x no-compute probe",
                "max |diff| vs in-process",
            ),
            rows,
        )
        L.append("")
    for rt in doc.get("realtime") or ():
        L += [
            f"Realtime, composed, {rt['controllers']}, real-time factor 1.0: "
            f"{rt['missed_deadlines']} missed deadlines of {rt['steps']} "
            f"({100 * rt['missed_fraction']:.1f} %), period mean "
            f"{rt['period_mean_s'] * 1e3:.3f} ms, max {rt['period_max_s'] * 1e3:.1f} ms; "
            f"load {rt['load']}.",
            "",
        ]
    hw = doc.get("hardware")
    if hw:
        L += [
            "Against the free-running stand-in robot (SCHED_FIFO 10), approach (0-2 s):",
            "",
        ]
        rows = []
        for r in hw:
            ideal = doc["ideal"][r["scenario"]]
            sm = r["summary"] or {}
            err = sm.get("max_abs_error_rad") or [float("nan")] * 4
            ratio = max(e / i for e, i in zip(err, ideal["one_update_delay"]))
            b = r["bridge"]
            lat = "/".join(
                "-" if b.get(k) is None else f"{b[k] * 1e3:.2f}"
                for k in ("latency_p50_s", "latency_p99_s")
            )
            ages = f"{sm.get('age_p50')} / {sm.get('age_p99')} / {sm.get('age_max')}"
            rows.append(
                (
                    r["label"],
                    f"{100 * (sm.get('fresh_fraction') or 0):.1f} %",
                    ages,
                    f"{max(err):.2e}",
                    f"{ratio:.2f}",
                    lat,
                    f"{r['max_abs_torque_N_m']:.0f} / {r['max_torque_step_N_m']:.1f}, "
                    f"{r['p99_torque_step_N_m']:.1f}",
                    str(r["load"]),
                )
            )
        for f in doc.get("hardware_failed") or ():
            rows.append((f["label"], f"failed: {f['error'][:200]}", "", "", "", "", "", f["load"]))
        L += table(
            (
                "controller side",
                "fresh commands",
                "age p50 / p99 / max (updates)",
                "max |e| approach (rad)",
                "x one-update-delay ideal",
                "latency p50 / p99 (ms)",
                "max |u| / torque step max, p99 (N m)",
                "load",
            ),
            rows,
        )
        L.append("")
        for sc, ideal in doc["ideal"].items():
            L += [
                f"One-update-delay ideal ({sc}): max \\|e\\| "
                f"{max(ideal['one_update_delay']):.2e} rad; lockstep (no delay): "
                f"{max(ideal['lockstep']):.2e} rad.",
            ]
        L.append("")
    return "\n".join(L) + "\n"


def figure(doc: dict, path: Path) -> Path | None:
    hw = doc.get("hardware")
    if not hw:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for r in hw:
        label = r["label"]
        h = np.array(r["age_histogram"], dtype=float)
        if h.size:
            axes[0].step(np.arange(h.size), h / h.sum(), where="mid", label=label)
        b = r["bridge"].get("latency_histogram") or {}
        if b.get("counts"):
            c = np.array(b["counts"], dtype=float)
            edges = np.array(b["edges_s"]) * 1e3
            axes[1].step(edges[:-1], c / max(c.sum(), 1), where="post", label=label)
    axes[0].set_xlabel("applied command's age at the robot (robot updates)")
    axes[0].set_ylabel("share of robot updates")
    axes[0].set_yscale("log")
    axes[0].set_xlim(0, 20)
    axes[1].set_xlabel("command latency: state taken -> vector sent (ms)")
    axes[1].set_ylabel("share of vectors")
    axes[1].set_yscale("log")
    axes[1].set_xlim(0, 10)
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("dualarm-run --engine hardware against the free-running stand-in", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--scenario", default="paper_1khz")
    ap.add_argument("--plant", default="paper")
    ap.add_argument("--controller", default="pi_pd")
    ap.add_argument(
        "--skip",
        nargs="*",
        default=(),
        choices=("plant_cost", "lockstep", "live", "realtime", "hardware"),
    )
    ap.add_argument(
        "--plant-cost-only", action="store_true", help="only the per-step cost of each plant model"
    )
    a = ap.parse_args(argv)
    files = default_param_files(a.scenario)
    doc = {
        "scenario": a.scenario,
        "repeat": a.repeat,
        "targets": TARGETS,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "load_at_start": _load(),
        },
    }
    a.out.mkdir(parents=True, exist_ok=True)
    if a.plant_cost_only or "plant_cost" not in a.skip:
        doc["plant_cost"] = _plant_costs(a.controller, max(3, a.repeat))
        if a.plant_cost_only:
            (a.out / "plant_cost.json").write_text(json.dumps(doc["plant_cost"], indent=2) + "\n")
            print(f"written: {a.out / 'plant_cost.json'}")
            return 0
    if "lockstep" not in a.skip:
        print("lockstep ...", flush=True)
        doc["lockstep"] = bench_lockstep(files, a.repeat, a.plant, a.controller)
    if "live" not in a.skip:
        print("live view ...", flush=True)
        doc["live"] = bench_live(files, a.repeat, a.plant, a.controller)
    if "realtime" not in a.skip:
        print("realtime ...", flush=True)
        doc["realtime"] = [
            bench_realtime(files, a.plant, a.controller, side) for side in ("manager", "per_joint")
        ]
    if "hardware" not in a.skip:
        print("hardware ...", flush=True)
        doc["ideal"] = {
            sc: ideal_errors(default_param_files(sc)) for sc in {c[1] for c in HARDWARE_CONFIGS}
        }
        doc["hardware"] = []
        for i, cfg in enumerate(HARDWARE_CONFIGS):
            for rep in range(a.repeat):
                try:
                    r = bench_hardware(cfg, 2 * i + rep)
                except Exception as exc:  # noqa: BLE001 - a failed run is a result too
                    print(f"  {cfg[0]}: failed: {exc}", flush=True)
                    doc.setdefault("hardware_failed", []).append(
                        {"label": cfg[0], "error": str(exc), "load": _load()}
                    )
                    continue
                doc["hardware"].append(r)
                sm = r["summary"] or {}
                print(
                    f"  {cfg[0]}: fresh {sm.get('fresh_fraction')}, age p99 {sm.get('age_p99')}, "
                    f"load {r['load']}",
                    flush=True,
                )
    (a.out / "bench.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    md = markdown(doc)
    (a.out / "bench.md").write_text(md)
    fig = figure(doc, a.out / "latency.png")
    print(md)
    print(f"written: {a.out / 'bench.json'}, {a.out / 'bench.md'}" + (f", {fig}" if fig else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
