"""dualarm-sweep on real Dask clusters: a LocalCluster, and a scheduler and two workers started
with the ``dask`` CLIs; results as runs finish, failing runs as rows, kill and resume, a lost
worker's run retried, and each row equal to what ``dualarm-run --engine inprocess`` gives it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from dualarm_engine.timeseries import read_csv
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.robot import TaskParams
from dualarm_studies.sweep.results import ResultsStore, columns
from dualarm_studies.sweep.runner import METRIC_COLUMNS, flat_metrics
from dualarm_studies.sweep.cli import main
from dualarm_bringup.supervisor import keep_niceness

VENV_BIN = Path(sys.executable).parent
T_END = 2.2  # past the grasp (2 s): friction margins, slips and the elastic element's onset exist

SPEC = f"""
base:
  scenario: paper
  plant: closed_chain
  controller: pi_pd
  t_end_s: {T_END}
samples: 24
seed: 7
axes:
  /**.load_mass_kg: {{uniform: [0.5, 3.0]}}
  /**.friction_coefficient: {{uniform: [0.25, 0.6]}}
  disturbance.noise_seed: {{integers: [0, 100000]}}
  # 3 m: the pre-run check refuses it
  trajectory.workspace_margin_m: {{values: [0.02, 0.02, 0.02, 3.0]}}
"""

pytestmark = pytest.mark.slow


def comparable(rows):
    """Rows without the wall and CPU times (the columns that depend on the machine's load)."""
    return sorted(
        ({k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows),
        key=lambda r: r["run_id"],
    )


def read_rows(out: Path):
    meta = json.loads((out / "sweep.json").read_text())
    return ResultsStore(out / "results.csv", columns(meta["axes"]), meta["axis_kinds"]).rows()


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "spec.yaml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def local(spec_file, tmp_path_factory):
    """One uninterrupted sweep on a LocalCluster of two worker processes."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert main([str(spec_file), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    return out, read_rows(out)


def test_every_run_is_a_row_and_a_failing_run_is_a_row_with_its_error(local):
    out, rows = local
    assert len(rows) == 24
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header == columns(
        [
            "/**.load_mass_kg",
            "/**.friction_coefficient",
            "disturbance.noise_seed",
            "trajectory.workspace_margin_m",
        ]
    )
    bad = [r for r in rows if r["trajectory.workspace_margin_m"] == 3.0]
    good = [r for r in rows if r["trajectory.workspace_margin_m"] == 0.02]
    assert bad and good
    for r in bad:
        assert (
            r["status"] == "error" and "TrajectoryError" in r["error"] and "margin" in r["error"]
        )
        assert all(r[m] is None for m in METRIC_COLUMNS)
    for r in good:
        assert r["status"] == "ok" and r["error"] == ""
        assert r["max_final_abs_error_rad"] > 0.0 and r["min_friction_margin_N"] is not None
    # every run has its own margin (the axes matter)
    assert len({r["min_friction_margin_N"] for r in good}) == len(good)
    assert (out / "summary.md").is_file() and (out / "figures" / "held_fraction.png").is_file()
    assert sorted(p.name for p in (out / "params").iterdir()) == [
        f"r{i:04d}.yaml" for i in range(24)
    ]


def test_summary_counts_what_the_table_holds(local):
    """summary.md: the held count of the table, the per-value bins of the values axis, the worst
    run by margin first, the failed runs listed, and a scatter figure per metric."""
    out, rows = local
    text = (out / "summary.md").read_text()
    ok = [r for r in rows if r["status"] == "ok"]
    held = sum(r["grasp_held"] for r in ok)
    assert f"Grasp held in {held} of {len(ok)} runs" in text
    n_bad = sum(r["status"] != "ok" for r in rows)
    assert text.count("TrajectoryError") == n_bad > 0
    worst = min(ok, key=lambda r: r["min_friction_margin_N"])
    section = text.split("## Worst runs (smallest minimum friction margin)")[1]
    first_row = [line for line in section.splitlines() if line.startswith("| r0")][0]
    assert first_row.startswith(f"| {worst['run_id']} |")
    n002 = sum(r["trajectory.workspace_margin_m"] == 0.02 for r in ok)
    assert f"0.02: {100 * held / max(1, n002):.0f} % of {n002}" in text
    for m in ("min_friction_margin_N", "max_final_abs_error_rad", "torque_tv_N_m_per_s"):
        assert (out / "figures" / f"scatter_{m}.png").stat().st_size > 1000


def test_three_rows_equal_dualarm_run_inprocess(local, tmp_path):
    """Each run gets exactly the parameters dualarm-run gives it: re-run three rows with the CLI
    and its params file; every metric column is equal (bit for bit)."""
    out, rows = local
    good = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: r["run_id"])
    for r in (good[0], good[len(good) // 2], good[-1]):
        run_dir = tmp_path / r["run_id"]
        cmd = [
            str(VENV_BIN / "dualarm-run"),
            "--engine",
            "inprocess",
            "--scenario",
            "paper",
            "--plant",
            "closed_chain",
            "--controller",
            "pi_pd",
            "--params",
            str(out / "params" / f"{r['run_id']}.yaml"),
            "--t-end",
            repr(T_END),
            "--out",
            str(run_dir),
            "--no-report",
            "--no-progress",
        ]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
        series = read_csv(run_dir / "timeseries_pi_pd.csv")
        events = json.loads((run_dir / "events_pi_pd.json").read_text())
        doc = json.loads((run_dir / "metrics.json").read_text())
        task = TaskParams.from_files(default_param_files("paper"), overrides={"t_end_s": T_END})
        again = flat_metrics(series, events, task)
        assert {m: r[m] for m in METRIC_COLUMNS} == again
        assert doc["runs"]["pi_pd"]["min_friction_margin_N"] == r["min_friction_margin_N"]
        assert max(doc["runs"]["pi_pd"]["final_abs_error_rad"]) == r["max_final_abs_error_rad"]
        assert doc["mg_over_2mu_N"] == pytest.approx(
            r["/**.load_mass_kg"] * 9.81 / (2 * r["/**.friction_coefficient"])
        )


def _count_rows(path: Path) -> int:
    try:
        return max(0, path.read_text().count("\n") - 1)
    except OSError:
        return 0


def test_killed_sweep_resumes_to_the_uninterrupted_table(local, spec_file, tmp_path):
    """SIGKILL the whole sweep (client, scheduler, workers) midway; the same command then runs only
    the unfinished runs, and the final table equals the uninterrupted sweep's."""
    out = tmp_path / "sweep"
    cmd = [
        str(VENV_BIN / "dualarm-sweep"),
        str(spec_file),
        "--out",
        str(out),
        "--workers",
        "2",
        "--no-progress",
        "--no-summary",
    ]
    p = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    keep_niceness(p.pid)  # its own session: keep the suite's nice (tools/suite.py)
    try:
        deadline = time.monotonic() + 120
        while _count_rows(out / "results.csv") < 6:
            assert p.poll() is None, p.stderr.read().decode()
            assert time.monotonic() < deadline, "no rows after 120 s"
            time.sleep(0.05)
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
    before = {r["run_id"]: r for r in read_rows(out)}
    assert 6 <= len(before) < 24
    assert (
        main(
            [str(spec_file), "--out", str(out), "--workers", "2", "--no-progress", "--no-summary"]
        )
        == 0
    )
    after = read_rows(out)
    assert comparable(after) == comparable(local[1])
    for r in after:  # the finished runs were not run again
        if r["run_id"] in before:
            assert r["wall_s"] == before[r["run_id"]]["wall_s"]


def test_another_sweep_in_the_same_out_is_refused(local, spec_file, tmp_path, capsys):
    other = tmp_path / "other.yaml"
    other.write_text(spec_file.read_text().replace("seed: 7", "seed: 8"))
    assert main([str(other), "--out", str(local[0]), "--no-progress"]) == 2
    assert "holds another sweep" in capsys.readouterr().err


def _start(cmd, log: Path) -> subprocess.Popen:
    fh = log.open("w")
    p = subprocess.Popen(cmd, start_new_session=True, stdout=fh, stderr=subprocess.STDOUT)
    keep_niceness(p.pid)  # its own session: keep the suite's nice (tools/suite.py)
    return p


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=15)


def test_dask_cli_cluster_gives_the_local_results_and_retries_a_lost_worker(
    local, spec_file, tmp_path
):
    """A scheduler and two workers started with the dask CLIs on localhost; one worker is killed
    (SIGKILL, nanny and all) while it runs a sweep run: that run is retried on the other worker,
    and the table equals the LocalCluster's."""
    from dask.distributed import Client

    sched_file = tmp_path / "scheduler.json"
    dask = str(VENV_BIN / "dask")
    procs = [
        _start(
            [
                dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            tmp_path / "scheduler.log",
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(2):
            procs.append(
                _start(
                    [
                        dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                        "--name",
                        f"w{i}",
                    ],
                    tmp_path / f"worker{i}.log",
                )
            )
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
            workers = {info["name"]: addr for addr, info in c.scheduler_info()["workers"].items()}
            out = tmp_path / "sweep"
            result: dict = {}
            t = threading.Thread(
                target=lambda: result.update(
                    rc=main(
                        [
                            str(spec_file),
                            "--out",
                            str(out),
                            "--scheduler",
                            address,
                            "--no-progress",
                            "--no-summary",
                        ]
                    )
                )
            )
            t.start()
            # kill worker w0 while it is running a sweep task
            deadline = time.monotonic() + 60
            while not c.processing(workers=[workers["w0"]]).get(workers["w0"]):
                assert time.monotonic() < deadline and t.is_alive()
                time.sleep(0.01)
            victim = procs[1]
            os.killpg(victim.pid, signal.SIGKILL)
            victim.wait(timeout=30)
            t.join(timeout=300)
            assert not t.is_alive() and result["rc"] == 0
        rows = read_rows(out)
        assert comparable(rows) == comparable(local[1])
        assert all(r["status"] in ("ok", "error") for r in rows)
    finally:
        for p in reversed(procs):
            _stop(p)
