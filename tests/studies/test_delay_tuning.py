"""Tuning for a robot that applies each command N updates late: the shared core loop
(``dualarm_hardware.free_running.delayed_loop``), ``engine.run_delayed``, ``dualarm-tune-rate
--delay-updates``, ``dualarm-margins --delay-updates`` and params/scenarios/paper_1khz_robot.yaml
(docs/results.md, "Tuning for one update of delay")."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from dualarm_studies import tune_rate
from dualarm_engine.inprocess import Components, _build, node_overrides, run_delayed, run_inprocess
from dualarm_studies.margins import (
    delay_margin,
    delayed_loop_matrix,
    linear_gains,
    spectral_radius,
)
from dualarm_engine.metrics import run_metrics
from dualarm_engine.schemas import graph_schemas
from dualarm_fuzzy_control.params import ControllerParams
from dualarm_hardware.free_running import delayed_loop
from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import check_files

ROBOT = "paper_1khz_robot"


def _comp(scenario=ROBOT, plant="paper", controller="pi_pd", t_end=None, quiet=False):
    ov = node_overrides(plant, controller, t_end)
    if quiet:
        ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    return Components.from_files(default_param_files(scenario, plant), ov)


def _same(a, b):
    return [c for c in a if not np.array_equal(a[c], b[c], equal_nan=True)]


@pytest.mark.parametrize("plant", ["paper", "closed_chain"])
def test_the_delayed_loop_with_no_delay_is_the_engine_bit_for_bit(plant):
    """Full 4 s task, noise and elastic element on, grasp included: every column, every event."""
    comp = _comp(plant=plant)
    lock = run_inprocess(comp)
    d0 = run_delayed(comp, 0)
    assert _same(lock.series, d0.series) == []
    assert d0.events == lock.events and len(lock.events) >= 1  # the grasp's engagement


class _Const:
    """A controller stub: the same torque on every answer."""

    def __init__(self, u):
        self.u = u

    def step(self, e, de, u_ff=0.0):
        return SimpleNamespace(u=self.u, u_pd=self.u, u_pi=0.0, u_ff=0.0)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_a_delay_of_n_shifts_the_motion_by_n_updates_and_applies_the_answer_to_state_i_minus_n(
    delay,
):
    n = 60
    comp = _comp(t_end=0.06, quiet=True)

    def motion(d, controllers=None):
        traj, plant, _, ctrls = _build(comp)
        ups = list(delayed_loop(traj, plant, controllers or ctrls, d, n))
        return ups

    # analytic: a constant torque from the first answer on; the free arm is time-invariant, so
    # with N updates of delay the motion is that of no delay, N updates later (brakes before)
    const = [_Const(u) for u in (3.0, -2.0, 1.5, -1.0)]
    q0 = np.array([up.state.q for up in motion(0, const)])
    qn_ups = motion(delay, [_Const(u) for u in (3.0, -2.0, 1.5, -1.0)])
    qn = np.array([up.state.q for up in qn_ups])
    assert np.array_equal(qn[delay:], q0[: n + 1 - delay])
    assert np.array_equal(qn[: delay + 1], np.repeat(q0[:1], delay + 1, axis=0))  # braked
    # the robot's clock goes on while braked: s_i is stamped t_i
    assert [up.state.k for up in qn_ups] == list(range(n + 1))
    assert all(up.t == up.state.t for up in qn_ups)
    # the real controllers: the torque applied at update i is their answer to state i - N
    ups = motion(delay)
    for up in ups:
        if up.i < delay:
            assert up.applied is None and np.array_equal(up.u, np.zeros(4))
        else:
            answer = ups[up.i - delay].answer
            assert up.applied is answer
            assert np.array_equal(up.u, [o.u for o in answer])
    assert any(abs(o.u) > 1.0 for o in ups[-1].answer)  # the check is not of zeros


def test_run_delayed_records_the_applied_torques():
    comp = _comp(t_end=0.05, quiet=True)
    s0 = run_delayed(comp, 0).series
    s2 = run_delayed(comp, 2).series
    assert np.array_equal(s2["u_arm1_joint2"][:2], [0.0, 0.0])
    assert np.array_equal(s2["q_arm1_joint2"][:3], np.repeat(s0["q_arm1_joint2"][0], 3))
    # the answer to s_0 (the same state at rest in both) is applied two updates late
    assert s2["u_arm1_joint2"][2] == s0["u_arm1_joint2"][0]
    for c in ("u_pd_arm1_joint2", "u_pi_arm1_joint2", "u_ff_arm1_joint2"):
        assert s2[c][2] == s0[c][0] and np.array_equal(s2[c][:2], [0.0, 0.0])


def test_delay_zero_is_todays_tuning_and_the_cli_writes_the_same_search(tmp_path):
    """`--delay-updates 0` runs the lockstep engine, as the tuner did before: the same candidate
    numbers as the default, and no delay key in search.json."""
    files = default_param_files("paper")
    gains = tune_rate.candidate_gains(10.0, 0.2, 3000.0, 40.0)  # paper_1khz
    today = tune_rate.evaluate(files, 0.001, gains, 0.5)
    zero = tune_rate.evaluate(files, 0.001, gains, 0.5, delay_updates=0)
    for r in (today, zero):
        for m in r["runs"].values():
            m.pop("wall_s")
    assert zero == today and today["feasible"]
    # the same numbers from the delayed loop at delay 0 (a different code path: run_delayed)
    m = tune_rate.run_candidate(files, 0.001, "paper", "pi_pd", gains, 0)
    ov = {"/**": {"dt_s": 0.001}, "plant": {"model": "paper"}}
    for n in CONTROLLER_NODES:
        ov[n] = {"controller_type": "pi_pd", **gains}
    comp = Components.from_files(files, ov)
    res = run_delayed(comp, 0)
    md = run_metrics(res.series, res.events, comp.task)
    for k in ("final_abs_error_rad", "max_abs_error_rad", "max_abs_torque_step_checked_Nm"):
        assert md[k] == m[k], k
    out = tmp_path / "t"
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_studies.tune_rate", "--dt", "0.001", "--sf-de", "0.2"]
        + ["--sf-u", "3000", "--sf-du", "40", "--delay-updates", "0", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((out / "search.json").read_text())
    assert set(doc) == {"dt_s", "step_margin", "candidates"}
    (cand,) = doc["candidates"]
    for m in cand["runs"].values():
        m.pop("wall_s")
    assert json.loads(json.dumps(today)) == cand


def test_the_search_with_a_delay_rejects_what_limit_cycles_there():
    """paper_1khz's factors pass in lockstep and limit-cycle with one update of delay; the
    robot scenario's pass with 1 and, checked too, with 0 and 2."""
    files = default_param_files("paper")
    old = tune_rate.candidate_gains(10.0, 0.2, 3000.0, 40.0)
    r = tune_rate.evaluate(files, 0.001, old, 0.5, delay_updates=1)
    assert not r["feasible"] and "no_limit_cycle.paper.pi_pd" in r["failed"]
    assert list(r["runs"]) == ["paper/pi_pd"]
    # a candidate feasible with one update but not with three: named delay3:...
    new = tune_rate.candidate_gains(10.0, 0.05, 4500.0, 320.0)
    r = tune_rate.evaluate_robust(files, 0.001, new, 0.5, 1, (3,))
    assert not r["feasible"] and "delay3:no_limit_cycle.paper.pi_pd" in r["failed"]
    assert r["also_delay_updates"]["3"]["feasible"] is False


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--delay-updates", "-1"], "--delay-updates"),
        (["--also-delay-updates", "0", "-2"], "--also-delay-updates"),
    ],
)
def test_cli_rejects_a_negative_delay(tmp_path, args, needle):
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_studies.tune_rate", "--dt", "0.001", *args]
        + ["--out", str(tmp_path / "t")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not (tmp_path / "t").exists()


def test_the_robot_scenario_is_valid_records_its_command_and_meets_the_paper_claims():
    files = default_param_files(ROBOT)
    check_files(files, graph_schemas())
    text = files[-1].read_text()
    assert "#   dualarm-tune-rate --dt 0.001 --delay-updates 1 --also-delay-updates 0 2" in text
    p = ControllerParams.from_files(files, node=CONTROLLER_NODES[1])
    assert p.dt == 0.001 and (p.pd_sf_e, p.pd_sf_de) == (p.pi_sf_e, p.pi_sf_de)
    # in process, lockstep, as the scenario is: every claim, with the search's step margin
    runs = {
        (plant, c): tune_rate.run_candidate(files, 0.001, plant, c, {})
        for plant, c in tune_rate.RUN_ORDER
    }
    verdict = tune_rate.claims(runs, step_margin=0.5)
    assert all(verdict.values()), verdict
    assert len(verdict) == 9


def test_the_robot_scenario_meets_its_targets_with_one_and_two_updates_of_delay():
    def approach(res, comp):
        return max(run_metrics(res.series, res.events, comp.task)["max_abs_error_rad"]["approach"])

    old = _comp("paper_1khz")
    base = approach(run_inprocess(old), old)
    comp = _comp(ROBOT)
    m1 = run_delayed(comp, 1)
    assert approach(m1, comp) <= 1.3 * base
    res = run_delayed(comp, 2)
    m2 = run_metrics(res.series, res.events, comp.task)
    assert not m2["limit_cycle"] and max(m2["max_abs_torque_step_checked_Nm"]) <= 30.0
    assert max(m2["final_abs_error_rad"]) < 1e-3


def _simulate(g, inertia, b, dt, delay, x0, steps):
    """The linearised joint loop by its recursion, not by the matrix (margins' module doc)."""
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0, 0.0], [0.0, -b / inertia, 1.0 / inertia], [0.0, 0.0, 0.0]])
    ed = expm(a * dt)
    q, v, w = x0
    cmds = [0.0] * delay
    out = []
    for _ in range(steps):
        w = w - dt * (g.ki_pi_N_m_rad_s * q + g.kp_pi_N_m_rad * v)
        u = -(g.kp_pd_N_m_rad * q + g.kd_pd_N_m_s_rad * v) + w
        cmds.append(u)
        applied = cmds.pop(0)
        q, v = ed[:2, :2] @ [q, v] + ed[:2, 2] * applied
        out.append((q, v))
    return np.array(out)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_the_margins_loop_matrix_is_the_recursion_with_z_to_the_minus_n(delay):
    comp = _comp("paper_1khz")
    g = linear_gains(comp.controller_params[1])
    inertia, b, dt = 0.3, float(comp.robot.b[1]), comp.task.dt
    m = delayed_loop_matrix(g, inertia, b, dt, delay)
    x = np.zeros(3 + delay)
    x[:3] = (1e-3, 0.0, 0.0)
    rows = []
    for _ in range(40):
        x = m @ x
        rows.append(x[:2].copy())
    np.testing.assert_allclose(rows, _simulate(g, inertia, b, dt, delay, (1e-3, 0, 0), 40),
                               rtol=1e-9, atol=1e-15)  # fmt: skip
    # paper_1khz's joint 2 (K_D dt / M = 1.4): stable in lockstep, unstable with one update
    rho0 = spectral_radius(delayed_loop_matrix(g, inertia, b, dt, 0))
    rho1 = spectral_radius(delayed_loop_matrix(g, inertia, b, dt, 1))
    assert rho0 < 1.0 < rho1 and delay_margin(g, inertia, b, dt) == 1


def test_margins_cli_with_a_delay():
    def run(*args):
        r = subprocess.run(
            [sys.executable, "-m", "dualarm_studies.margins", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 0, r.stderr
        return r.stdout

    old = run("--scenario", "paper_1khz", "--delay-updates", "1")
    assert (
        "With 1 update of delay: worst joint arm1_joint2" in old
        and "(unstable, from 1 update" in old
    )
    new = run("--scenario", ROBOT, "--delay-updates", "2")
    assert "(stable; gain margin" in new and "unstable from 3 updates of delay" in new
    assert "delay margin" not in run("--scenario", ROBOT)  # without the option: as before
