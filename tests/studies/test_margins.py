"""Issue 9 item 5: the discrete-time margins (`dualarm-margins`): the linearised gains against the
controller itself, the rate-loop pole against a simulated sampled loop, the inertias against the
closed-form mass matrix, and the command on the paper's factors at 1 ms and on paper_1khz."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_fuzzy_control.controller import FuzzyJointController
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.params import WILDCARD
from dualarm_engine.inprocess import Components
from dualarm_studies.margins import joint_margins, linear_gains, rate_loop_pole, surface_slopes

BIN = Path(sys.executable).parent


def _comp(scenario="paper", dt=None):
    ov = {WILDCARD: {"dt_s": dt}} if dt is not None else {}
    return Components.from_files(default_param_files(scenario), ov)


def test_linear_gains_are_what_the_controller_does_near_the_origin():
    """A small error (1e-4 rad, then 1e-3 rad/s): the PD part's output is K_P e (then K_D de) and
    the PI part's first increment K_I dt e (then K_PI dt de), to 1 %."""
    p = _comp().controller_params[0]
    g = linear_gains(p)
    assert 0.6 < g.s_e == g.s_de < 0.8  # the paper's table is symmetric in e_N and de_N
    e, de = 1e-4, 1e-3
    c = FuzzyJointController(p)
    out = c.step(e, 0.0)
    assert out.u_pd == pytest.approx(g.kp_pd_N_m_rad * e, rel=0.01)
    assert out.u_pi == pytest.approx(g.ki_pi_N_m_rad_s * p.dt * e, rel=0.01)
    c.reset()
    out = c.step(0.0, de)
    assert out.u_pd == pytest.approx(g.kd_pd_N_m_s_rad * de, rel=0.01)
    assert out.u_pi == pytest.approx(g.kp_pi_N_m_rad * p.dt * de, rel=0.01)
    # K_I and K_PI scale with 1/dt (Eq. 15: SFdu per sample); K_P, K_D do not
    g2 = linear_gains(_comp(dt=p.dt / 2).controller_params[0])
    assert g2.ki_pi_N_m_rad_s == pytest.approx(2 * g.ki_pi_N_m_rad_s, rel=1e-12)
    assert g2.kd_pd_N_m_s_rad == pytest.approx(g.kd_pd_N_m_s_rad, rel=1e-12)


def test_surface_slope_fit_is_stable_in_its_interval():
    f = _comp().controller_params[0].fuzzy_system()
    a = surface_slopes(f, 0.01)[0]
    b = surface_slopes(f, 0.005, 41)[0]
    assert a == pytest.approx(b, rel=0.01)


@pytest.mark.parametrize(
    "kd,b,m,dt",
    [
        (1058.0, 90.0, 0.297, 1e-3),
        (423.0, 90.0, 0.394, 1e-3),
        (1058.0, 90.0, 0.297, 5e-4),
        (500.0, 0.0, 0.3, 1e-3),
    ],
)
def test_rate_loop_pole_matches_a_simulated_sampled_loop(kd, b, m, dt):
    """m dv/dt = -b v - kd v(k), the torque held over dt, integrated with 2000 RK4 substeps."""
    v = 1.0
    h = dt / 2000
    tau = -kd * v
    for _ in range(2000):
        f = lambda x: (tau - b * x) / m  # noqa: E731
        k1 = f(v)
        k2 = f(v + h / 2 * k1)
        k3 = f(v + h / 2 * k2)
        k4 = f(v + h * k3)
        v += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert rate_loop_pole(kd, b, m, dt) == pytest.approx(v, abs=1e-9)


def test_inertias_are_the_closed_form_mass_matrix_at_the_initial_configuration():
    comp = _comp()
    robot = comp.robot
    A1, A2, A3 = robot.A(0)
    q2 = comp.task.q0[1]
    m11, m12 = A1 + A2 + 2 * A3 * math.cos(q2), A2 + A3 * math.cos(q2)
    ms = joint_margins(robot, comp.task, comp.controller_params)  # no trajectory: q0 only
    assert ms[0].inertia_held_kg_m2 == pytest.approx(m11, rel=1e-12)
    assert ms[1].inertia_held_kg_m2 == pytest.approx(A2, rel=1e-12)
    assert ms[1].inertia_free_kg_m2 == pytest.approx(A2 - m12 * m12 / m11, rel=1e-12)
    assert ms[0].inertia_free_kg_m2 == pytest.approx(m11 - m12 * m12 / A2, rel=1e-12)
    kd = linear_gains(comp.controller_params[1]).kd_pd_N_m_s_rad
    assert ms[1].kd_dt_over_m_held == pytest.approx(kd * comp.task.dt / A2, rel=1e-12)
    assert np.isclose(
        ms[1].pole_free, rate_loop_pole(kd, 90.0, ms[1].inertia_free_kg_m2, comp.task.dt)
    )


def _margins(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / "dualarm-margins"), *args], capture_output=True, text=True, timeout=120
    )


def test_cli_flags_the_paper_factors_at_1ms_and_passes_paper_1khz():
    bad = _margins("--dt", "0.001")
    assert bad.returncode == 0, bad.stderr
    assert "dt = 1 ms" in bad.stdout and "Worst joint: arm1_joint2" in bad.stdout
    assert "unstable" in bad.stdout
    good = _margins("--scenario", "paper_1khz")
    assert good.returncode == 0 and "unstable" not in good.stdout, good.stdout
    default = _margins()
    assert "dt = 0.5 ms" in default.stdout and "unstable" not in default.stdout
    rows = [ln for ln in good.stdout.splitlines() if ln.startswith("| arm")]
    assert len(rows) == 4


def test_cli_rejects_a_bad_dt():
    r = _margins("--dt", "0")
    assert r.returncode == 2 and "dt_s" in r.stderr, r.stderr
