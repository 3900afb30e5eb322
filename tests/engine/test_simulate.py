"""``dualarm_engine.simulate``: the in-process engine in one call, resolved as ``dualarm-run
--engine inprocess`` resolves a run -- the same bits as ``run_inprocess`` on the same RunConfig,
the same ``metrics.json`` as the command, and errors that name the bad argument."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_engine import (
    Components,
    RunConfig,
    Simulation,
    node_overrides,
    read_csv,
    run_inprocess,
    simulate,
)
from dualarm_msgs_util import ParamError, default_param_files
from dualarm_msgs_util.params import merge_overrides

ROOT = Path(__file__).resolve().parents[2]
#: past t_grasp (2 s) of the paper scenario: a grasp to hold
T_GRASPED = 2.1
#: overrides of a node and of the shared values
MORE = {"disturbance": {"noise_std_N_m": 1.5}, "/**": {"load_mass_kg": 2.0}}


def _reference(plant, controller, t_end, grip=False, overrides=None):
    """The run as dualarm-run builds it, by hand: its files, its overrides, then the caller's."""
    files = default_param_files("paper", plant)
    ov = merge_overrides(node_overrides(plant, controller, t_end, grip=grip), overrides)
    cfg = RunConfig.from_files(files, ov, grip=grip)
    return cfg, run_inprocess(Components.from_config(cfg))


def _assert_same_run(sim: Simulation, res) -> None:
    assert list(sim.series) == list(res.series)
    for c, v in res.series.items():
        assert np.array_equal(sim[c], v, equal_nan=True), c
    assert list(sim.events) == res.events
    assert np.array_equal(sim.t, res.series["t_s"])


@pytest.mark.parametrize(
    "plant, controller, grip",
    [("paper", "pd", False), ("closed_chain", "pi_pd", True)],  # the fused and step-wise paths
)
def test_simulate_is_run_inprocess_on_the_same_run_config_to_the_last_bit(plant, controller, grip):
    sim = simulate("paper", plant, controller, grip=grip, overrides=MORE, t_end_s=T_GRASPED)
    cfg, res = _reference(plant, controller, T_GRASPED, grip, MORE)
    _assert_same_run(sim, res)
    assert sim.config.files == cfg.files and sim.config.overrides == cfg.overrides
    assert sim.config.robot.load_mass == 2.0 and sim.config.disturbance.noise_std == 1.5
    assert sim.t.shape == (round(T_GRASPED / cfg.task.dt) + 1,) and sim.t[-1] == T_GRASPED
    assert sim.joints("e").shape == (len(sim.t), 4)
    # the metrics of the same series (and the engine's info, as dualarm-run adds it)
    assert sim.metrics["n_rows"] == len(sim.t)
    assert sim.metrics["saturation"] == res.info["saturation"]


def test_grip_on_gives_what_dualarm_run_grip_on_writes(tmp_path):
    """The command (the worktree's code: -m from the repository root) and simulate(grip=True):
    the same metrics.json but its wall time, the same series as its CSV; the grip run is named
    pi_pd_grip, has the grip columns and holds the grasp that the run without it loses."""
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_bringup.run", "--engine", "inprocess"]
        + ["--plant", "closed_chain", "--controller", "pi_pd", "--grip", "on"]
        + ["--t-end", repr(T_GRASPED), "--out", str(out), "--no-report", "--no-progress"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    sim = simulate("paper", "closed_chain", "pi_pd", grip=True, t_end_s=T_GRASPED)
    assert sim.name == "pi_pd_grip" and sim.grip
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["runs"]) == [sim.name]
    assert doc["runs"][sim.name].pop("wall_s") > 0.0
    assert json.loads(json.dumps(sim.metrics_document())) == doc
    csv = read_csv(out / f"timeseries_{sim.name}.csv")
    assert list(csv) == sim.columns
    for c in csv:
        assert np.array_equal(csv[c], sim[c], equal_nan=True), c
    assert "u_grip_arm1_joint1" in sim.columns and "squeeze_des_N" in sim.columns
    off = simulate("paper", "closed_chain", "pi_pd", t_end_s=T_GRASPED)
    assert off.name == "pi_pd" and "squeeze_des_N" not in off.columns
    assert sim.metrics["grasp_held"] and not off.metrics["grasp_held"]
    assert sim.metrics["min_friction_margin_N"] > 0.0 > off.metrics["min_friction_margin_N"]


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"controller": "fuzzy"}, "controller = 'fuzzy'"),
        ({"plant": "wobbly"}, "plant = 'wobbly'"),
        ({"overrides": {"plant": {"dt_x": 1}}}, "override plant.dt_x = 1"),
        ({"overrides": {"plant": {"dt_s": -1.0}}}, r"override plant.dt_s = -1.0: must be > 0"),
        ({"overrides": {"plantx": {"dt_s": 1e-3}}}, "override plantx: names no node"),
        ({"overrides": {"/**": {"load_mass_kg": "heavy"}}}, "override /\\*\\*.load_mass_kg"),
        ({"overrides": {"dt_s": 0.001}}, r"overrides\['dt_s'\] = 0.001: expected \{param"),
        ({"overrides": {"plant": {"model": "mujoco"}}}, r"set by simulate\(plant=...\)"),
        ({"t_end_s": -1.0}, r"override /\*\*.t_end_s = -1.0"),
        ({"scenario": "nosuch"}, "nosuch.yaml: cannot read"),
    ],
)
def test_a_bad_argument_is_a_param_error_naming_it(kwargs, named):
    with pytest.raises(ParamError, match=named):
        simulate(**kwargs)


def test_grip_on_the_paper_model_is_refused_and_a_bad_column_is_named():
    with pytest.raises(ValueError, match="paper model prescribes its contact forces"):
        simulate(grip=True)
    sim = simulate(t_end_s=0.01)
    with pytest.raises(KeyError, match="no column 'F3_N' in run pi_pd"):
        sim["F3_N"]
