"""dualarm-sweep --optimize: Optuna over the spec's axes with the trials on a real Dask
LocalCluster; the best parameters as a params file that dualarm-run takes and that reproduces the
best trial's objective; a stopped search resumes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dualarm_engine.schemas import graph_schemas
from dualarm_studies.sweep.cli import main
from dualarm_studies.sweep.optimize import objective_value, parse_objective
from dualarm_studies.sweep.results import ResultsStore, columns
from dualarm_studies.sweep.runner import flat_metrics
from dualarm_studies.sweep.spec import SpecError
from dualarm_engine.timeseries import read_csv
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import check_files
from dualarm_msgs_util.robot import TaskParams

VENV_BIN = Path(sys.executable).parent
T_END = 2.2
OBJECTIVE = "rms_error_rad + 1e-8*torque_tv_N_m_per_s"
SPEC = f"""
base: {{scenario: paper, plant: paper, controller: pi_pd, t_end_s: {T_END}}}
seed: 3
axes:
  /**.pd_sf_e: {{uniform: [5.0, 20.0]}}
  /**.pi_sf_du_N_m: {{uniform: [5.0, 40.0]}}
"""


def test_objective_terms():
    assert parse_objective("rms_error_rad + 0.5*torque_tv_N_m_per_s - 2*max_abs_torque_N_m") == [
        (1.0, "rms_error_rad"),
        (0.5, "torque_tv_N_m_per_s"),
        (-2.0, "max_abs_torque_N_m"),
    ]
    assert parse_objective("1e-3 * torque_tv_N_m_per_s") == [(1e-3, "torque_tv_N_m_per_s")]
    with pytest.raises(SpecError, match="unknown metric 'rms_err'"):
        parse_objective("rms_err")
    row = {"status": "ok", "rms_error_rad": 0.5, "torque_tv_N_m_per_s": 10.0, "grasp_held": True}
    assert objective_value(row, parse_objective("rms_error_rad + 0.1*torque_tv_N_m_per_s")) == 1.5
    assert objective_value(row, parse_objective("grasp_held")) == 1.0
    assert objective_value({**row, "status": "error"}, parse_objective("rms_error_rad")) is None
    assert (
        objective_value({**row, "rms_error_rad": None}, parse_objective("rms_error_rad")) is None
    )


def test_bad_objective_exits_2(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    assert (
        main([str(spec), "--out", str(tmp_path / "o"), "--optimize", "nope", "--trials", "2"]) == 2
    )
    assert "unknown metric 'nope'" in capsys.readouterr().err


@pytest.mark.slow
def test_optimize_writes_a_params_file_that_reproduces_the_best_trial(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    out = tmp_path / "opt"
    args = [
        str(spec),
        "--out",
        str(out),
        "--workers",
        "2",
        "--no-progress",
        "--optimize",
        OBJECTIVE,
    ]
    assert main(args + ["--minimize", "--trials", "6"]) == 0
    keys = ["/**.pd_sf_e", "/**.pi_sf_du_N_m"]
    store = ResultsStore(out / "trials.csv", columns(keys) + ["objective"])
    rows = store.rows()
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert len({r["/**.pd_sf_e"] for r in rows}) == 6  # six different points were tried
    best = json.loads((out / "best.json").read_text())
    assert best["value"] == min(r["objective"] for r in rows)
    pf = out / "best_params.yaml"
    check_files(default_param_files("paper") + [pf], graph_schemas())

    # dualarm-run with the params file gives the best trial's objective, bit for bit
    run = tmp_path / "run"
    cmd = [
        str(VENV_BIN / "dualarm-run"),
        "--engine",
        "inprocess",
        "--plant",
        "paper",
        "--controller",
        "pi_pd",
        "--params",
        str(pf),
        "--t-end",
        repr(T_END),
        "--out",
        str(run),
        "--no-report",
        "--no-progress",
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    task = TaskParams.from_files(default_param_files("paper"), overrides={"t_end_s": T_END})
    m = flat_metrics(
        read_csv(run / "timeseries_pi_pd.csv"),
        json.loads((run / "events_pi_pd.json").read_text()),
        task,
    )
    assert objective_value({"status": "ok", **m}, parse_objective(OBJECTIVE)) == best["value"]

    # resume: two more trials; the first six are kept as they were
    assert main(args + ["--minimize", "--trials", "8"]) == 0
    again = {r["run_id"]: r for r in store.rows()}
    assert len(again) == 8
    for r in rows:
        assert again[r["run_id"]] == r
