"""Issue 9 item 4: `dualarm-tune-rate`, the search behind params/scenarios/paper_1khz.yaml."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dualarm_fuzzy_control.params import ControllerParams
from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import check_files, read_params_file
from dualarm_msgs_util.robot import TaskParams
from dualarm_studies import tune_rate
from dualarm_engine.schemas import graph_schemas

BIN = Path(sys.executable).parent


def _m(final=(1e-5,) * 4, transport=(0.01,) * 4, step=10.0, cycle=False, F=18.39):
    return {
        "final_abs_error_rad": list(final),
        "max_abs_error_rad": {"transport": list(transport)},
        "max_abs_torque_step_checked_Nm": [step] * 4,
        "limit_cycle": cycle,
        "forces_zero_before_grasp": True,
        "mg_over_2mu_N": 18.39,
        "final_forces_N": {"F1": F, "F2": F},
    }


def _runs(**paper_pi_pd):
    pd = _m(final=(7e-3, 1e-4, 1e-5, 1e-4), transport=(0.02,) * 4)
    return {
        ("paper", "pi_pd"): _m(**paper_pi_pd),
        ("paper", "pd"): pd,
        ("closed_chain", "pi_pd"): _m(F=-4.0),
        ("closed_chain", "pd"): _m(F=-2.0),
    }


def test_claims_hold_for_a_good_candidate_and_each_failure_is_named():
    # The closed chain's squeeze is negative in _runs(): its failing grasp is the physics
    # (MODEL-NOTES §2), not a condition of the search.
    assert all(tune_rate.claims(_runs()).values())
    cases = {
        "no_limit_cycle.paper.pi_pd": dict(step=61.0, cycle=True),
        "pi_pd_final_error_below_1e-3_rad": dict(final=(2e-3, 0, 0, 0)),
        "pd_arm1_joint1_final_error_over_5x_pi_pd": dict(final=(2e-3 - 1e-9, 0, 0, 0)),
        "pi_pd_transport_max_below_pd_every_joint": dict(transport=(0.01, 0.01, 0.03, 0.01)),
        "paper_forces.pi_pd": dict(F=18.39 * 1.02),
    }
    for name, bad in cases.items():
        verdict = tune_rate.claims(_runs(**bad))
        assert not verdict[name], (name, verdict)
    # The step margin: 40 N m is no limit cycle, but above half the criterion.
    assert all(tune_rate.claims(_runs(step=40.0), step_margin=1.0).values())
    assert not tune_rate.claims(_runs(step=40.0), step_margin=0.5)["no_limit_cycle.paper.pi_pd"]


def test_scenario_text_is_a_valid_scenario_with_the_winners_factors(tmp_path):
    gains = tune_rate.candidate_gains(10.0, 0.2, 3000.0, 40.0)
    base = default_param_files("paper")[-1]
    path = tmp_path / "s.yaml"
    path.write_text(tune_rate.scenario_text(base, 0.001, gains, "dualarm-tune-rate --dt 0.001"))
    files = default_param_files(path)
    check_files(files, graph_schemas())
    assert TaskParams.from_files(files).dt == 0.001
    base_task = read_params_file(base)["/**"]
    new_task = read_params_file(path)["/**"]
    for k, v in base_task.items():
        if k != "dt_s":
            assert new_task[k] == v, k
    for node in CONTROLLER_NODES:
        p = ControllerParams.from_files(files, node=node)
        assert (p.pd_sf_e, p.pi_sf_e, p.pd_sf_de, p.pi_sf_de) == (10.0, 10.0, 0.2, 0.2)
        assert (p.pd_sf_u, p.pi_sf_du, p.dt) == (3000.0, 40.0, 0.001)
    assert "#   dualarm-tune-rate --dt 0.001" in path.read_text()


def test_paper_1khz_records_the_command_that_found_it():
    text = (default_param_files("paper_1khz")[-1]).read_text()
    assert "dualarm-tune-rate --dt 0.001" in text
    p = ControllerParams.from_files(default_param_files("paper_1khz"), node=CONTROLLER_NODES[1])
    assert p.dt == 0.001 and (p.pd_sf_e, p.pd_sf_de) == (p.pi_sf_e, p.pi_sf_de)


def test_cli_reports_an_infeasible_grid_and_its_reason(tmp_path):
    """The paper's own factors at 1 ms: the first run limit-cycles, the candidate stops there."""
    out = tmp_path / "t"
    r = subprocess.run(
        [str(BIN / "dualarm-tune-rate"), "--dt", "0.001", "--sf-de", "1.0", "--sf-u", "1500"]
        + ["--sf-du", "20", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert "no feasible candidate" in r.stderr
    doc = json.loads((out / "search.json").read_text())
    (cand,) = doc["candidates"]
    assert cand["feasible"] is False and "no_limit_cycle.paper.pi_pd" in cand["failed"]
    assert list(cand["runs"]) == ["paper/pi_pd"]


@pytest.mark.parametrize(
    "args,needle",
    [(["--dt", "0"], "--dt"), (["--dt", "0.001", "--step-margin", "2"], "--step-margin")],
)
def test_cli_rejects_bad_input_before_running(tmp_path, args, needle):
    r = subprocess.run(
        [str(BIN / "dualarm-tune-rate"), *args, "--out", str(tmp_path / "t")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not (tmp_path / "t").exists()
