"""Issue 3 item 6: the paper's claims, reproduced by the in-process engine with the paper's
parameters; issue 9: the same claims, and no sample-rate limit cycle, in ``paper_1khz`` (the
paper's task at dt = 1 ms with the scaling factors retuned for that rate).

These are the paper's (Section 3) and MODEL-NOTES' statements turned into assertions; nothing is
tuned to pass them. The closed-chain model's grasp failure is asserted as the physics says it is,
and its friction margin is recomputed here from the force columns (an independent check of the
plant's slip bookkeeping).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm_msgs_util.param_files import default_param_files
from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_engine.metrics import run_metrics
from dualarm_engine.timeseries import joint_columns

#: Every claim below is asserted in each of these scenarios.
SCENARIOS = ("paper", "paper_1khz")
#: Scenarios whose torques must be free of a sample-rate limit cycle (metrics.chatter_metrics).
NO_LIMIT_CYCLE = ("paper", "paper_1khz")


def _run(scenario: str, plant: str, controller: str, overrides=None):
    ov = node_overrides(plant, controller)
    for node, values in (overrides or {}).items():
        ov.setdefault(node, {}).update(values)
    comp = Components.from_files(default_param_files(scenario), ov)
    res = run_inprocess(comp)
    return comp, res, run_metrics(res.series, res.events, comp.task)


@pytest.fixture(scope="module", params=SCENARIOS)
def scenario(request):
    return request.param


@pytest.fixture(scope="module")
def paper(scenario):
    return {c: _run(scenario, "paper", c) for c in ("pi_pd", "pd")}


@pytest.fixture(scope="module")
def closed_chain(scenario):
    return {c: _run(scenario, "closed_chain", c) for c in ("pi_pd", "pd")}


def test_paper_pi_pd_final_error_below_1e_3(paper):
    _, _, m = paper["pi_pd"]
    assert max(m["final_abs_error_rad"]) < 1e-3, m["final_abs_error_rad"]


def test_paper_pd_only_keeps_a_steady_state_error_on_joint1(paper):
    e_pd = paper["pd"][2]["final_abs_error_rad"][0]
    e_pipd = paper["pi_pd"][2]["final_abs_error_rad"][0]
    assert e_pd > 5.0 * e_pipd, (e_pd, e_pipd)


def test_paper_pd_only_error_largest_on_joint1(paper):
    """The elastic element acts on arm1_joint1: the PD-only steady-state error is largest there."""
    e = paper["pd"][2]["final_abs_error_rad"]
    assert int(np.argmax(e)) == 0, e


def test_paper_pi_pd_transport_max_error_below_pd_on_every_joint(paper):
    a = paper["pi_pd"][2]["max_abs_error_rad"]["transport"]
    b = paper["pd"][2]["max_abs_error_rad"]["transport"]
    assert all(x < y for x, y in zip(a, b)), (a, b)


@pytest.mark.parametrize("controller", ["pi_pd", "pd"])
def test_paper_forces_zero_before_grasp_and_mg_over_2mu_at_end(paper, controller):
    comp, res, m = paper[controller]
    s = res.series
    before = s["t_s"] < comp.task.t_grasp - 0.5 * comp.task.dt
    assert np.all(s["F1_N"][before] == 0.0) and np.all(s["F2_N"][before] == 0.0)
    target = comp.robot.load_mass * comp.robot.g / (2 * comp.robot.mu)
    for k in ("F1", "F2"):
        assert abs(m["final_forces_N"][k] - target) < 0.01 * target, (
            k,
            m["final_forces_N"][k],
            target,
        )
    # Forces rise when transport starts (the reference acceleration jumps at t_grasp).
    at = np.searchsorted(s["t_s"], comp.task.t_grasp - 0.5 * comp.task.dt)
    assert s["F1_N"][at] > 2 * target


def test_paper_grasp_mismatch_is_of_tracking_error_size(paper):
    """The paper model does not keep the tips on the load; the drift must stay small (MODEL-NOTES
    §1)."""
    for c in ("pi_pd", "pd"):
        assert paper[c][2]["max_grasp_mismatch_m"] < 0.05


@pytest.mark.parametrize("controller", ["pi_pd", "pd"])
def test_closed_chain_friction_margin_matches_force_columns(closed_chain, controller):
    comp, res, m = closed_chain[controller]
    s = res.series
    g = s["grasped"] > 0.5
    robot = comp.robot
    half_w = 0.5 * robot.load_mass * robot.g
    m1 = robot.mu * s["F1_N"][g] - np.hypot(s["Fs1y_N"][g], half_w)
    m2 = robot.mu * s["F2_N"][g] - np.hypot(s["Fs2y_N"][g], half_w)
    recomputed = np.minimum(m1, m2)
    np.testing.assert_allclose(s["friction_margin_N"][g], recomputed, rtol=1e-9, atol=1e-9)
    slipping = recomputed < -comp.plant_params.slip_tolerance_N
    # Bookkeeping: grasp_held is false exactly when the margin went negative somewhere.
    assert m["grasp_held"] == (not slipping.any())
    if slipping.any():
        assert m["slip_events"] >= 1


def test_closed_chain_tracks_but_the_grasp_fails(closed_chain):
    """MODEL-NOTES §2: tracking as good as the paper claims, yet the internal force is uncontrolled
    and the friction condition is violated. This asserts what the physics says; if a change ever
    makes the grasp hold, that is news to check, not a test to relax."""
    _, _, m = closed_chain["pi_pd"]
    assert max(m["final_abs_error_rad"]) < 1e-3
    assert m["min_friction_margin_N"] < 0.0
    assert not m["grasp_held"]
    assert math.isfinite(m["final_forces_N"]["F1"])


def test_columns_complete(paper):
    _, res, _ = paper["pi_pd"]
    for prefix in ("q", "q_ref", "u", "u_pd", "u_pi", "u_ff", "tau_noise", "tau_elastic"):
        for c in joint_columns(prefix):
            assert np.all(np.isfinite(res.series[c])), c
    assert len(res.series["t_s"]) == res_rows(paper["pi_pd"][0])


def res_rows(comp) -> int:
    return int(round(comp.task.t_end / comp.task.dt)) + 1


def _max_checked_step(comp, series) -> float:
    """Largest abs(u(k+1) - u(k)) over every joint, after the first 10 ms and outside the 10 ms
    after t_grasp, recomputed from the series (not the metrics code)."""
    t = series["t_s"]
    dt, tg = comp.task.dt, comp.task.t_grasp
    worst = 0.0
    for c in joint_columns("u"):
        du = np.abs(np.diff(series[c]))
        t1 = t[1:]
        keep = (t1 > 0.010 + dt / 2) & ~((t1 > tg - dt / 2) & (t1 < tg + 0.010 + dt / 2))
        worst = max(worst, float(du[keep].max()))
    return worst


def test_no_sample_rate_limit_cycle(scenario, paper, closed_chain):
    """Issue 9 item 3: abs(u(k+1) - u(k)) <= 60 N m on every joint, both controllers, both plant
    models, noise on (outside the two start transients)."""
    if scenario not in NO_LIMIT_CYCLE:
        pytest.skip(f"{scenario}: not (yet) a limit-cycle-free scenario")
    for runs in (paper, closed_chain):
        for c, (comp, res, m) in runs.items():
            step = _max_checked_step(comp, res.series)
            assert step <= 60.0, (scenario, comp.plant_params.model, c, step)
            assert m["limit_cycle"] is False
            assert max(m["max_abs_torque_step_checked_Nm"]) == pytest.approx(step, rel=1e-12)


def test_paper_gains_limit_cycle_at_1ms():
    """The finding behind issue 9: the paper's gains at dt = 1 ms chatter at the sample rate from
    the start (the torque reverses direction on nearly every sample, steps of hundreds of N m)."""
    comp, res, m = _run("paper", "paper", "pi_pd", {"/**": {"dt_s": 0.001, "t_end_s": 0.5}})
    assert comp.controller_params[0].pd_sf_de == 1.0 and comp.task.dt == 0.001
    assert m["limit_cycle"] is True
    assert _max_checked_step(comp, res.series) > 500.0
    assert min(m["torque_sign_reversal_fraction"]) > 0.9, m["torque_sign_reversal_fraction"]
