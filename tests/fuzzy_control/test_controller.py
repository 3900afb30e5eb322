"""PI+PD / PD fuzzy joint controller, and the controller parameters (schema, files, validation)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from dualarm_fuzzy_control.controller import ControlOutput, FuzzyJointController
from dualarm_fuzzy_control.fuzzy import FuzzySystem
from dualarm_fuzzy_control.params import (
    CONTROLLER_NODES,
    CONTROLLER_SCHEMA,
    ControllerParams,
    controller_schemas,
)
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, check_files, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA
from dualarm_msgs_util.param_files import params_dir

PARAMS = params_dir()
FILES = [PARAMS / "robot.yaml", PARAMS / "controllers.yaml", PARAMS / "scenarios" / "paper.yaml"]


def paper_params(**kw) -> ControllerParams:
    return dataclasses.replace(ControllerParams.from_files(FILES), **kw)


# ------------------------------------------------------------------------------------ controller
def test_pd_part_is_scaled_fuzzy_output():
    p = paper_params(pd_sf_e=7.0, pd_sf_de=0.5, pd_sf_u=1200.0)  # distinct from the PI part's
    c = FuzzyJointController(p)
    F = FuzzySystem()
    for e, de in [(0.01, 0.0), (-0.03, 0.4), (0.2, -2.0), (0.0, 0.0)]:
        out = c.step(e, de)
        assert out.u_pd == pytest.approx(1200.0 * float(F.evaluate(7.0 * e, 0.5 * de)), abs=1e-9)
    # saturation: |u_PD| <= SFu max|F|
    assert abs(c.step(10.0, 100.0).u_pd) <= 1200.0


def test_pi_part_is_sum_of_increments_once_per_sample():
    p = paper_params(
        pi_sf_e=6.0, pi_sf_de=0.7, pi_sf_du=25.0
    )  # PI inputs differ from the PD part's
    c = FuzzyJointController(p)
    F = FuzzySystem()
    rng = np.random.default_rng(7)
    e, de = rng.normal(0, 0.05, 300), rng.normal(0, 0.5, 300)
    incs = []
    for k in range(300):
        out = c.step(e[k], de[k])
        incs.append(25.0 * float(F.evaluate(6.0 * e[k], 0.7 * de[k])))
        # u_PI(k) includes the current increment (Eq. 15)
        assert out.u_pi == pytest.approx(math.fsum(incs), abs=1e-9)
        assert out.u == out.u_pd + out.u_pi + out.u_ff
    assert c.u_pi == out.u_pi and c.samples == 300 and c.state == {"u_pi": c.u_pi, "samples": 300}
    assert abs(c.u_pi) > 1.0  # the test exercised a real sum
    c.reset()
    assert c.u_pi == 0.0 and c.samples == 0
    assert c.step(0.0, 0.0).u_pi == 0.0


def test_constant_error_ramps_pi_part():
    c = FuzzyJointController(paper_params())
    inc = 20.0 * float(FuzzySystem().evaluate(10 * 0.02, 0.0))
    outs = [c.step(0.02, 0.0) for _ in range(50)]
    assert [o.u_pi for o in outs] == pytest.approx([inc * (k + 1) for k in range(50)], rel=1e-12)
    assert all(o.u_pd == outs[0].u_pd for o in outs)


def test_pd_only_and_feed_forward():
    c = FuzzyJointController(paper_params(controller_type="pd"))
    for k in range(20):
        out = c.step(0.05, -0.1, u_ff=3.5)
        assert isinstance(out, ControlOutput) and out.u_pi == 0.0 and out.u_ff == 3.5
        assert out.u == pytest.approx(out.u_pd + 3.5, abs=1e-12)
    assert c.u_pi == 0.0
    assert all(isinstance(v, float) for v in out)


def test_same_inputs_same_bits():
    a, b = FuzzyJointController(paper_params()), FuzzyJointController(paper_params())
    rng = np.random.default_rng(2)
    for e, de in rng.normal(0, 0.05, (200, 2)):
        assert a.step(e, de) == b.step(e, de)


class DampedInertia:
    """J q'' + b q' = u + d with u, d held over each step (ZOH), integrated exactly (linear
    ODE)."""

    def __init__(self, J, b, q0=0.0, v0=0.0):
        self.J, self.b, self.q, self.v = J, b, q0, v0

    def step(self, torque, dt):
        a = self.b / self.J
        v_inf = torque / self.b
        ex = math.exp(-a * dt)
        self.q += v_inf * dt + (self.v - v_inf) * (1.0 - ex) / a
        self.v = v_inf + (self.v - v_inf) * ex


def test_damped_inertia_integrator_is_exact():
    # against the nearly undamped limit q = u t^2 / (2 J) (damping correction ~ b t / (3 J) = 3e-4)
    # and a fine explicit integration
    p = DampedInertia(1.0, 1e-3)
    for _ in range(1000):
        p.step(2.0, 1e-3)
    assert p.q == pytest.approx(0.5 * 2.0 * 1.0**2, rel=1e-3)
    p, q, v = DampedInertia(2.0, 3.0, 0.1, -0.4), 0.1, -0.4
    for _ in range(10):
        p.step(5.0, 0.01)
    h = 1e-6
    for _ in range(100000):  # semi-implicit Euler, O(h)
        v += h * (5.0 - 3.0 * v) / 2.0
        q += h * v
    assert p.q == pytest.approx(q, abs=1e-6) and p.v == pytest.approx(v, abs=1e-5)


def run_loop(controller_type, d, T=3.0, dt=1e-3, J=1.0, b=5.0, q0=0.0):
    """Regulate q to q_ref = 0 under a constant disturbance torque d (N m)."""
    c = FuzzyJointController(paper_params(controller_type=controller_type))
    plant = DampedInertia(J, b, q0=q0)
    es = []
    for _ in range(int(round(T / dt)) + 1):
        out = c.step(0.0 - plant.q, 0.0 - plant.v)
        es.append(-plant.q)
        plant.step(out.u + d, dt)
    return np.array(es), c, plant


@pytest.mark.parametrize("d", [50.0, -120.0])
def test_pi_pd_removes_steady_state_error_pd_does_not(d):
    F = FuzzySystem()
    # PD-only equilibrium: at rest the PD torque balances d: 1500 F(10 e, 0) + d = 0
    e_ss = brentq(lambda e: 1500.0 * F.evaluate_scalar(10.0 * e, 0.0) + d, -0.1, 0.1, xtol=1e-15)
    assert abs(e_ss) > 1e-3  # a visible steady-state error (~5 mrad for 50 N m)
    e_pd, c_pd, pl_pd = run_loop("pd", d)
    assert e_pd[-1] == pytest.approx(e_ss, rel=1e-6)
    assert np.sign(e_pd[-1]) == -np.sign(d)
    assert abs(pl_pd.v) < 1e-9
    e_pipd, c_pipd, pl = run_loop("pi_pd", d)
    assert abs(e_pipd[-1]) < 1e-8  # vs ~5e-3 rad for PD-only
    assert abs(pl.v) < 1e-8
    # the integrator holds the disturbance at the end: u_PI -> -d, u_PD -> 0
    assert c_pipd.u_pi == pytest.approx(-d, rel=1e-6)
    # and PI+PD is better during the transient too
    assert np.max(np.abs(e_pipd)) <= np.max(np.abs(e_pd)) + 1e-12


def test_pi_pd_converges_from_initial_error_without_disturbance():
    e, c, plant = run_loop("pi_pd", 0.0, q0=0.05)
    assert abs(e[-1]) < 1e-8 and abs(e[0]) == 0.05
    e_pd, _, _ = run_loop("pd", 0.0, q0=0.05)
    assert abs(e_pd[-1]) < 1e-8  # no disturbance: PD alone also gets there


# ------------------------------------------------------------------------------------ parameters
def test_params_from_project_files():
    for node, joint in zip(CONTROLLER_NODES, JOINT_NAMES):
        p = ControllerParams.from_files(FILES, node=node)
        assert p.joint == joint
        assert (p.pd_sf_e, p.pd_sf_de, p.pd_sf_u, p.pi_sf_e, p.pi_sf_de, p.pi_sf_du) == (
            10.0,
            1.0,
            1500.0,
            10.0,
            1.0,
            20.0,
        )
        # dt is the scenario's (issue 9: 0.5 ms); the schema default stays 1 ms
        assert p.controller_type == "pi_pd" and p.dt == 0.0005 and p.universe_points == 201
    # the files hold the schema defaults (the paper's values), plus the effort limit the paper
    # does not give (params/controllers.yaml: an assumption, never reached in its scenario)
    from_files = ControllerParams.from_files(FILES)
    assert from_files.effort_limit == 2000.0 and ControllerParams.default().effort_limit == 0.0
    assert dataclasses.replace(from_files, effort_limit=0.0) == dataclasses.replace(
        ControllerParams.default(), dt=0.0005
    )
    assert (
        ControllerParams.from_files(FILES, overrides={"controller_type": "pd"}).controller_type
        == "pd"
    )
    assert ControllerParams.default().pi_integral_gain_N_m_s == pytest.approx(20000.0)
    # the dt spec is the task's own object, not a copy
    assert next(s for s in CONTROLLER_SCHEMA if s.name == "dt_s") is next(
        s for s in TASK_SCHEMA if s.name == "dt_s"
    )
    # params/controllers.yaml also holds the grip controller's section
    from dualarm_fuzzy_control.params import GRIP_NODE_SCHEMA
    from dualarm_msgs_util.names import GRIP_NODE

    check_files(
        FILES,
        {**controller_schemas(), GRIP_NODE: GRIP_NODE_SCHEMA, "plant": ROBOT_SCHEMA + TASK_SCHEMA},
    )


def write(tmp_path: Path, text: str, name="c.yaml") -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    "body, key, value",
    [
        ("pd_sf_e: 10", "pd_sf_e", "10"),  # int for a double
        ("pd_sf_e: -1.0", "pd_sf_e", "-1.0"),  # range
        ("pi_sf_de: 0.0", "pi_sf_de", "0.0"),  # exclusive minimum
        ("universe_points: 2", "universe_points", "2"),  # range
        ("universe_points: 201.0", "universe_points", "201.0"),  # double for an int
        ("controller_type: pid", "controller_type", "pid"),  # choices
        ("joint: arm3_joint1", "joint", "arm3_joint1"),
        (
            "input_term_sigmas: [0.2, 0.2, 0.2, 0.2]",
            "input_term_sigmas",
            "[0.2, 0.2, 0.2, 0.2]",
        ),  # length
        (
            "output_term_centers: [-1.0, -0.6, -0.3, 0.0, 0.3, 0.6, 1.5]",
            "output_term_centers",
            "1.5",
        ),
        ("input_term_centers: 0.5", "input_term_centers", "0.5"),  # scalar for an array
        ("dt_s: 0.5", "dt_s", "0.5"),  # the task's range (<= 0.1)
    ],
)
def test_bad_values_name_file_key_value(tmp_path, body, key, value):
    f = write(tmp_path, f"/**:\n  ros__parameters:\n    {body}\n")
    with pytest.raises(ParamError) as ei:
        ControllerParams.from_files([f])
    msg = str(ei.value)
    assert str(f) in msg and key in msg and value in msg
    with pytest.raises(ParamError) as ei:
        check_files([f], controller_schemas())
    assert str(f) in str(ei.value) and key in str(ei.value)
    # the same in the node's own section
    g = write(tmp_path, f"arm1_joint1_controller:\n  ros__parameters:\n    {body}\n", "n.yaml")
    with pytest.raises(ParamError, match=key):
        resolve_node_params([g], "arm1_joint1_controller", CONTROLLER_SCHEMA)


def test_unknown_keys(tmp_path):
    f = write(tmp_path, "arm2_joint1_controller:\n  ros__parameters:\n    pd_sf_ee: 10.0\n")
    with pytest.raises(ParamError) as ei:
        ControllerParams.from_files([f], node="arm2_joint1_controller")
    assert str(f) in str(ei.value) and "pd_sf_ee" in str(ei.value) and "10.0" in str(ei.value)
    with pytest.raises(ParamError, match="pd_sf_ee"):
        check_files([f], controller_schemas())
    # an unknown key under /** is ignored by one node but refused by the whole-file check
    g = write(tmp_path, "/**:\n  ros__parameters:\n    sf_typo: 1.0\n", "g.yaml")
    ControllerParams.from_files([g])
    with pytest.raises(ParamError, match=r"/\*\*\.sf_typo = 1\.0"):
        check_files([g], controller_schemas())
    h = write(
        tmp_path, "arm3_joint1_controller:\n  ros__parameters:\n    joint: arm1_joint1\n", "h.yaml"
    )
    with pytest.raises(ParamError, match="arm3_joint1_controller"):
        check_files([h], controller_schemas())


def test_centres_must_increase_and_joint_must_match_node(tmp_path):
    f = write(
        tmp_path, "/**:\n  ros__parameters:\n    input_term_centers: [-1.0, 0.0, -0.5, 0.5, 1.0]\n"
    )
    with pytest.raises(ParamError) as ei:
        ControllerParams.from_files([f])
    assert (
        str(f) in str(ei.value)
        and "input_term_centers" in str(ei.value)
        and "-0.5" in str(ei.value)
    )
    g = write(
        tmp_path, "arm1_joint2_controller:\n  ros__parameters:\n    joint: arm2_joint2\n", "g.yaml"
    )
    with pytest.raises(ParamError) as ei:
        ControllerParams.from_files([g], node="arm1_joint2_controller")
    assert str(g) in str(ei.value) and "arm2_joint2" in str(ei.value)


def test_later_file_and_node_section_win(tmp_path):
    a = write(
        tmp_path,
        "/**:\n  ros__parameters:\n    pd_sf_u_N_m: 1000.0\n    universe_points: 101\n",
        "a.yaml",
    )
    b = write(
        tmp_path,
        "/**:\n  ros__parameters:\n    pd_sf_u_N_m: 900.0\n"
        "arm2_joint2_controller:\n  ros__parameters:\n    joint: arm2_joint2\n    pd_sf_u_N_m: "
        "800.0\n",
        "b.yaml",
    )
    assert ControllerParams.from_files([a, b]).pd_sf_u == 900.0
    p = ControllerParams.from_files([a, b], node="arm2_joint2_controller")
    assert p.pd_sf_u == 800.0 and p.universe_points == 101 and p.joint == "arm2_joint2"
    assert FuzzyJointController(p).fuzzy.universe_points == 101


# ------------------------------------------------------------------- effort limit, anti-windup
def _errors(n: int, seed: int, scale: float = 0.05):
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, scale, n), rng.normal(0.0, 10 * scale, n), rng.normal(0.0, 5.0, n)


def test_an_effort_limit_never_reached_changes_nothing_bit_for_bit():
    free = FuzzyJointController(paper_params(effort_limit=0.0))
    high = FuzzyJointController(paper_params(effort_limit=1e6))
    for e, de, ff in zip(*_errors(300, 1)):
        assert tuple(free.step(e, de, ff)) == tuple(high.step(e, de, ff))
    assert high.saturated_samples == high.windup_held_samples == 0
    assert free.effort_limit == math.inf and high.effort_limit == 1e6


def test_a_saturated_command_is_the_limit_and_the_pi_part_stops_integrating():
    # e = 0.5 rad, de = 0: both fuzzy inputs at the edge of the universe, so u_PD ~ SFu F(1, 0)
    # alone exceeds a 300 N m limit and every PI increment points further into saturation.
    lim = 300.0
    c = FuzzyJointController(paper_params(effort_limit=lim))
    free = FuzzyJointController(paper_params())
    for _ in range(200):
        out = c.step(0.5, 0.0)
        ref = free.step(0.5, 0.0)
        assert out.u == lim and c.saturated and c.windup_held
        assert out.u_pi == 0.0  # held at its value before saturation
    assert c.saturated_samples == c.windup_held_samples == 200
    assert ref.u_pi > ref.u_pd  # without the limit the PI part wound up 200 increments
    # The error reverses: the limited controller answers at once (u_PI was not wound up); the
    # unlimited one still pushes the old way.
    back = c.step(-0.5, 0.0)
    back_free = free.step(-0.5, 0.0)
    assert back.u == -lim and back_free.u > 0.0


def test_conditional_integration_equals_an_independent_implementation():
    """The rule written out plainly (Astrom and Hagglund's conditional integration on the
    incremental PI part) against the controller, on a random run that saturates now and then."""
    lim = 400.0
    p = paper_params(effort_limit=lim)
    c = FuzzyJointController(p)
    F = FuzzySystem()
    u_pi = 0.0
    n_sat = 0
    for e, de, ff in zip(*_errors(400, 7, scale=0.08)):
        f = F.evaluate_scalar(p.pd_sf_e * e, p.pd_sf_de * de)
        u_pd = p.pd_sf_u * f
        step = p.pi_sf_du * F.evaluate_scalar(p.pi_sf_e * e, p.pi_sf_de * de)
        u = u_pd + (u_pi + step) + ff
        if abs(u) > lim and step * u > 0.0:  # the increment would deepen the saturation
            step = 0.0
        u_pi += step
        want = min(max(u_pd + u_pi + ff, -lim), lim)
        n_sat += abs(u_pd + u_pi + ff) > lim
        got = c.step(e, de, ff)
        assert got.u == pytest.approx(want, abs=1e-9) and got.u_pi == pytest.approx(u_pi, abs=1e-9)
        assert abs(got.u) <= lim
    assert n_sat > 10 and c.saturated_samples == n_sat


def test_the_effort_limit_is_a_parameter_of_the_controller_section(tmp_path):
    f = tmp_path / "limit.yaml"
    f.write_text("arm1_joint1_controller:\n  ros__parameters:\n    effort_limit_N_m: 250.0\n")
    p = ControllerParams.from_files(FILES + [f], node="arm1_joint1_controller")
    assert p.effort_limit == 250.0
    assert ControllerParams.from_files(FILES).effort_limit == 2000.0  # params/controllers.yaml
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    effort_limit_N_m: -1.0\n")
    with pytest.raises(ParamError, match=r"bad.yaml.*effort_limit_N_m"):
        ControllerParams.from_files(FILES + [bad])
