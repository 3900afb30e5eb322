"""Grip-force control in the in-process engine (dualarm-run --grip): the closed-chain grasp
holds, the joint motion is left alone, and the run's files and metrics carry it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.metrics import run_metrics
from dualarm_bringup.run import grip_variants
from dualarm_engine.timeseries import GRIP_COLUMNS, read_csv, write_csv
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files, grasp_param_file


T_GRASP = 1.0


def _run(
    grip: bool,
    dt: float,
    t_end: float,
    model: str = "closed_chain",
    ff: bool = True,
    timestep_s: float | None = None,
):
    # The paper's task with a 1 s approach (grasp at 1 s instead of 2 s), to keep the tests short.
    ov = node_overrides(model, "pi_pd", t_end, grip=grip)
    if timestep_s is not None:
        ov["plant"]["mujoco_timestep_s"] = timestep_s
    ov["/**"].update({"dt_s": dt, "t_grasp_s": T_GRASP})
    ov["disturbance"] = {"elastic_onset_s": T_GRASP + 0.2}  # the spring 0.2 s after the grasp
    if not ff:
        ov.setdefault("trajectory", {})["grip_feedforward_enabled"] = False
    comp = Components.from_files(default_param_files("paper", model), ov, grip=grip)
    res = run_inprocess(comp)
    return comp, res, run_metrics(res.series, res.events, comp.task)


@pytest.fixture(scope="module")
def held():
    """Closed chain, noise and spring on (paper defaults), dt = 0.5 ms, to t_grasp + 0.35 s."""
    return _run(True, 0.0005, T_GRASP + 0.35)


def test_closed_chain_grasp_holds_with_grip_control(held):
    comp, res, m = held
    assert m["grasp_held"] and m["slip_events"] == 0
    assert m["min_friction_margin_N"] > 0.0
    g = m["grip"]
    # squeeze within 10 % of F_des (RMS) from 0.3 s after the engagement
    assert g["squeeze_rel_rms_error"] < 0.1
    # the grip torques are those of an internal force pair: zero before the grasp
    s = res.series
    before = s["t_s"] < comp.task.t_grasp - 1e-9
    for j in JOINT_NAMES:
        assert np.all(s[f"u_grip_{j}"][before] == 0.0)
        assert np.abs(s[f"u_grip_{j}"][~before]).max() > 1.0


def test_without_grip_control_the_same_grasp_slips():
    _, _, m = _run(False, 0.0005, T_GRASP + 0.05)
    assert not m["grasp_held"] and m["min_friction_margin_N"] < -10.0
    assert "grip" not in m


def test_grip_torques_leave_the_joint_motion_alone():
    """In the closed chain the grip torques J_i(q_i)^T h_i, h_1 = -h_2, at the measured joint
    angles are internal forces: the joints move as without them (MODEL-NOTES item 2), up to what
    holding them over a period leaks while J changes (about 1.7e-7 rad here, against tracking
    errors of ~5e-3 rad). (The open-loop feed-forward, evaluated at the reference angles, is not
    exactly internal: it is off in both runs.)"""
    _, on, _ = _run(True, 0.0005, T_GRASP + 0.1)
    _, off, _ = _run(False, 0.0005, T_GRASP + 0.1, ff=False)
    for j in JOINT_NAMES:
        assert np.abs(on.series[f"q_{j}"] - off.series[f"q_{j}"]).max() < 1e-6
        assert np.abs(on.series[f"u_{j}"] - off.series[f"u_{j}"]).max() < 0.05  # of ~230 N m


def test_grip_columns_round_trip(held, tmp_path):
    _, res, _ = held
    path = write_csv(res.series, tmp_path / "ts.csv")
    back = read_csv(path)
    for c in GRIP_COLUMNS:
        assert np.array_equal(back[c], res.series[c], equal_nan=True)


def test_paper_model_runs_without_grip_control():
    assert grip_variants("on", "paper") == [False]
    assert grip_variants("both", "closed_chain") == [False, True]
    assert grip_variants("off", "closed_chain") == [False]


@pytest.mark.parametrize(
    "extra, where",
    [
        (["--engine", "ros", "--timing", "realtime"], "--timing realtime"),
        (["--engine", "hardware"], "--engine hardware"),
    ],
)
def test_grip_outside_lockstep_is_refused_before_anything_starts(tmp_path, extra, where):
    exe = Path(sys.executable).parent / "dualarm-run"
    out = tmp_path / "out"
    r = subprocess.run(
        [str(exe), *extra, "--grip", "on", "--out", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "--grip on" in r.stderr and where in r.stderr
    assert not out.exists()


def test_grip_figure_and_report(held, tmp_path):
    """The report of a run with a grip run draws the grip figure (squeeze, shear, margin)."""
    from dualarm_reporting.grip_figures import GRIP_FIGURE, grip_runs, save_grip_figure

    comp, res, _ = held
    runs = {"pi_pd_grip": res.series, "pd": res.series}
    assert grip_runs(runs) == [("pi_pd_grip", None)]
    assert save_grip_figure({"pd": res.series}, tmp_path, comp.robot, comp.task) == {}
    paths = save_grip_figure(runs, tmp_path, comp.robot, comp.task)
    png = paths[GRIP_FIGURE]
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("timestep_s", [0.000125, 0.0000625])
def test_mujoco_load_is_carried_with_grip_control(timestep_s):
    """MuJoCo, where friction alone holds the load after t_grasp: with grip control it sags less
    than 2 mm (without it, at dt = 0.5 ms, it slides about 10 mm in the full run), no tip slides
    or loses contact through the transport's acceleration peak, and the friction margin is
    positive at every grasped sample; the same at half the physics timestep (with the contact
    impedance 0.99 the slip events went from 6 to 36 when it was halved: docs/plant.md). The
    squeeze starts before the support goes, once both tips feel the load."""
    comp, res, m = _run(True, 0.0005, T_GRASP + 0.35, model="mujoco", timestep_s=timestep_s)
    assert m["load_drop_m"] < 2e-3
    assert m["grasp_held"] and m["slip_events"] == 0, res.events
    assert m["min_friction_margin_N"] > 0.0
    assert m["grip"]["squeeze_rel_rms_error"] < 0.1
    assert m["grip"]["shear_rms_N"] < 2.0
    s = res.series
    before = s["t_s"] < comp.task.t_grasp - 1e-9
    assert any(np.abs(s[f"u_grip_{j}"][before]).max() > 1.0 for j in JOINT_NAMES)


def test_mujoco_grip_run_meets_every_criterion_of_the_grip_issue():
    """`dualarm-run --plant mujoco --grip on` (the whole default scenario: noise, spring, dt =
    0.5 ms, PI+PD): held with no slip event, margin > 0 at every grasped sample, sag < 2 mm,
    squeeze within 10 % RMS of F_des and shear < 2 N RMS from t_grasp + 0.3 s, every joint's
    final error < 1e-3 rad, no sample-rate chatter."""
    ov = node_overrides("mujoco", "pi_pd", None, grip=True)
    comp = Components.from_files(default_param_files("paper", "mujoco"), ov, grip=True)
    res = run_inprocess(comp)
    m = run_metrics(res.series, res.events, comp.task)
    assert m["grasp_held"] and m["slip_events"] == 0, res.events
    assert m["min_friction_margin_N"] > 0.0
    assert m["load_drop_m"] < 2e-3
    assert m["grip"]["squeeze_rel_rms_error"] < 0.1
    assert m["grip"]["shear_rms_N"] < 2.0
    assert max(m["final_abs_error_rad"]) < 1e-3
    assert not m["limit_cycle"]


def test_study_tool_overrides_are_parsed_as_yaml_and_bad_ones_named():
    from dualarm_engine.inprocess import add_cli_overrides

    ov = add_cli_overrides(
        {"plant": {"model": "mujoco"}},
        [
            "plant.mujoco_solimp:=[0.9, 0.95, 0.001, 0.5, 2.0]",
            "grip_controller.pregrasp_squeeze_enabled:=false",
        ],
    )
    assert ov == {
        "plant": {"model": "mujoco", "mujoco_solimp": [0.9, 0.95, 0.001, 0.5, 2.0]},
        "grip_controller": {"pregrasp_squeeze_enabled": False},
    }
    for bad in ("plant.mujoco_solimp=1", "mujoco_solimp:=1", ".x:=1"):
        with pytest.raises(ValueError, match="expected NODE.KEY:=VALUE"):
            add_cli_overrides({}, [bad])


def _full_run(model: str, files) -> dict:
    comp = Components.from_files(files, node_overrides(model, "pi_pd", None, grip=True), grip=True)
    res = run_inprocess(comp)
    return run_metrics(res.series, res.events, comp.task)


def test_closed_chain_grip_run_meets_every_criterion_of_the_grip_issue():
    """`dualarm-run --plant closed_chain --grip on`: the whole default scenario with the files
    dualarm-run reads for the closed chain, its grasp file (params/grasps/closed_chain.yaml: the
    rigid grasp's command decoupling, kappa = 1) among them. Held with no slip event, margin > 0
    at every grasped sample, squeeze within 10 % RMS of F_des and the shear < 2 N RMS from
    t_grasp + 0.3 s (2.06 N with the node files' defaults, kappa = 0), every joint's final error
    < 1e-3 rad, no sample-rate chatter."""
    files = default_param_files("paper", "closed_chain")
    assert grasp_param_file("closed_chain") in files
    m = _full_run("closed_chain", files)
    assert m["grasp_held"] and m["slip_events"] == 0 and m["min_friction_margin_N"] > 0.0
    assert m["grip"]["squeeze_rel_rms_error"] < 0.1
    assert m["grip"]["shear_rms_N"] < 2.0
    assert max(m["final_abs_error_rad"]) < 1e-3 and not m["limit_cycle"]


def test_the_rigid_grasps_settings_lose_mujocos_load():
    """The closed chain's grasp file on the MuJoCo plant (docs/results.md, "Command
    decoupling"): where the load can turn between the point contacts, cancelling the joint loops'
    shear removes what holds the turn back, and the load is lost. Why mujoco has no such file."""
    assert grasp_param_file("mujoco") is None
    m = _full_run("mujoco", default_param_files("paper") + [grasp_param_file("closed_chain")])
    assert not m["grasp_held"] and m["slip_events"] > 0
