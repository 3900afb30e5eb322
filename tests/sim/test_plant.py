"""Plant models (dualarm_sim.plant): integration accuracy, conservation, constraint, symmetry,
forces,
engagement, slip policy, parameters. References are independent: analytic formulas typed here, a
Lagrange-multiplier (KKT) formulation of the closed chain, scipy's adaptive integrator, mirror
runs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dualarm_msgs_util.params import ParamError, check_files
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.param_files import params_dir
from dualarm_sim.dynamics import bias, damping, forward_dynamics, kinetic_energy, mass_matrix
from dualarm_sim.params import PLANT_SCHEMA, PlantParams
from dualarm_sim.plant import ClosedChainPlant, Event, PaperPlant, PlantState
from dualarm_sim.plants import make_plant
from dualarm_model.kinematics import fk, ik, jacobian, jacobian_dot
from dualarm_model.load_reference import LoadReference

ROBOT = RobotParams.default()
TASK = TaskParams.default()
DEFAULT = PlantParams.default()
MODELS = ("paper", "closed_chain")
ZERO4 = np.zeros(4)
MG2MU = 1.5 * 9.81 / (2 * 0.4)


# ---------------------------------------------------------------------------------------------
# a fixed smooth closed loop: joint PD on a reference computed once per control step
def _reference_table(robot: RobotParams, task: TaskParams):
    """q_r, dq_r (N+1, 4): quintic in joint space to the IK of the load faces at t_grasp, then the
    IK of
    the load reference (Eqs. 29-30)."""
    ref = LoadReference(task)
    off = np.array([robot.d1 / 2, 0.0])
    p0 = np.asarray(task.load_initial, dtype=float)
    qg = np.concatenate([ik(robot, 0, p0 + off), ik(robot, 1, p0 - off)])
    N = task.n_steps
    Q, DQ = np.zeros((N + 1, 4)), np.zeros((N + 1, 4))
    for k in range(N + 1):
        t = k * task.dt
        if t < task.t_grasp:
            s = t / task.t_grasp
            f = 10 * s**3 - 15 * s**4 + 6 * s**5
            df = (30 * s**2 - 60 * s**3 + 30 * s**4) / task.t_grasp
            Q[k], DQ[k] = task.q0 + (qg - task.q0) * f, (qg - task.q0) * df
        else:
            p, v = ref.position(t), ref.velocity(t)
            q = np.concatenate([ik(robot, 0, p + off), ik(robot, 1, p - off)])
            Q[k] = q
            DQ[k] = np.concatenate(
                [
                    np.linalg.solve(jacobian(robot, 0, q[:2]), v),
                    np.linalg.solve(jacobian(robot, 1, q[2:]), v),
                ]
            )
    return Q, DQ


def _record(plant, tau_of_k, n_steps):
    """Run n_steps; tau_of_k(k, state) -> (4,) torque. Returns dict of arrays (rows k =
    0..n_steps)."""
    X, L, F, MM, U, G, events, T = [], [], [], [], [], [], [], []
    for k in range(n_steps + 1):
        s = plant.state
        u = tau_of_k(k, s) if k < n_steps else ZERO4
        it = plant.interaction(u, ZERO4)
        X.append(np.concatenate([s.q, s.dq]))
        L.append(np.concatenate([s.load_pos, s.load_vel]))
        F.append([it.F1, it.F2, it.Fs1y, it.Fs2y, it.friction_margin])
        MM.append(it.mismatch)
        U.append(u)
        G.append(s.grasped)
        T.append((s.t, s.k))
        if k < n_steps:
            events += plant.step(u, ZERO4)
    return {
        "x": np.array(X),
        "load": np.array(L),
        "forces": np.array(F),
        "mismatch": np.array(MM),
        "u": np.array(U),
        "grasped": np.array(G),
        "events": events,
        "t": T,
    }


def _pd_run(model, substeps, robot=ROBOT, task=TASK, table=None, slip_policy="warn"):
    Q, DQ = table if table is not None else _reference_table(robot, task)
    plant = make_plant(
        robot, task, PlantParams(model=model, substeps=substeps, slip_policy=slip_policy)
    )
    kp, kd = 3000.0, 150.0
    return _record(plant, lambda k, s: kp * (Q[k] - s.q) + kd * (DQ[k] - s.dq), task.n_steps)


@pytest.fixture(scope="module")
def table():
    return _reference_table(ROBOT, TASK)


@pytest.fixture(scope="module")
def runs(table):
    """Closed-loop runs at the default substeps and at twice as many, both models."""
    n = DEFAULT.substeps
    return {(m, s): _pd_run(m, s, table=table) for m in MODELS for s in (n, 2 * n)}


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_step_halving(runs, model):
    """Halving the internal step changes the state at t = 4 s by < 1e-8, and anywhere in the run
    too."""
    a, b = runs[(model, DEFAULT.substeps)], runs[(model, 2 * DEFAULT.substeps)]
    d = np.abs(a["x"] - b["x"])
    assert d[-1].max() < 1e-8
    assert d.max() < 1e-8, f"max over run {d.max():.3e}"
    # the run is not trivial: the arms moved and the grasp engaged
    assert np.abs(a["x"][:, :4] - TASK.q0).max() > 0.5
    assert a["grasped"][-1] and not a["grasped"][1999]
    # forces converge as well
    assert np.abs(a["forces"][:, :4] - b["forces"][:, :4]).max() < 1e-6


def test_step_halving_is_a_real_check(table):
    """One substep versus two differs far more than 8 vs 16: the comparison resolves integration
    error."""
    a, b = _pd_run("closed_chain", 1, table=table), _pd_run("closed_chain", 2, table=table)
    assert np.abs(a["x"] - b["x"]).max() > 1e-9


@pytest.mark.parametrize("model", MODELS)
def test_time_grid_and_grasp_timing(runs, model):
    r = runs[(model, DEFAULT.substeps)]
    for t, k in r["t"]:
        assert t == k * TASK.dt
    k_g = int(round(TASK.t_grasp / TASK.dt))
    assert not r["grasped"][k_g - 1] and r["grasped"][k_g]
    assert r["grasped"][k_g:].all()  # the warn policy keeps the load attached
    # F1 = F2 = 0 and infinite margin strictly before t_grasp; load at rest at load_initial
    assert np.all(r["forces"][:k_g, :4] == 0.0) and np.all(np.isinf(r["forces"][:k_g, 4]))
    np.testing.assert_array_equal(r["load"][:k_g], np.tile([0.3, 0.8, 0.0, 0.0], (k_g, 1)))
    kinds = [(e.t, e.kind) for e in r["events"]]
    assert kinds[0] == (TASK.t_grasp, "grasp_engaged")


def _ref_acc(t):
    """Eqs. 29-30 differentiated twice by hand: p_f + (p_i - p_f) exp(-20 s^2)."""
    s = t - 2.0
    e = math.exp(-20.0 * s * s)
    return np.array([0.6, -0.4]) * (1600.0 * s * s - 40.0) * e


def test_paper_forces_are_the_minimum_grip_law(runs):
    r = runs[("paper", DEFAULT.substeps)]
    M, mu, hz = 1.5, 0.4, 1.5 * 9.81 / 2
    k_g = 2000
    for k in range(k_g, len(r["t"])):
        t = r["t"][k][0]
        F1, F2, Fs1y, Fs2y, margin = r["forces"][k]
        a = _ref_acc(t)
        assert F2 - F1 == pytest.approx(M * a[0], abs=1e-9)  # Eq. 10
        assert Fs1y == Fs2y == pytest.approx(M * a[1] / 2, abs=1e-9)  # Eqs. 11 and 1
        assert min(F1, F2) == pytest.approx(
            math.hypot(Fs1y, hz) / mu, abs=1e-9
        )  # at the friction limit
        assert abs(margin) < 1e-9
    F1, F2 = r["forces"][-1][:2]
    assert F1 == pytest.approx(MG2MU, abs=1e-9) and F2 == pytest.approx(MG2MU, abs=1e-9)
    # at 2 s the reference acceleration jumps to -2a(p_i - p_f) = (-24, 16) m/s^2
    F1, F2, Fs1y, _, _ = r["forces"][k_g]
    assert Fs1y == pytest.approx(12.0) and F1 - F2 == pytest.approx(36.0)
    # no slip events: the law sits exactly at the limit, within the tolerance
    assert [e.kind for e in r["events"]] == ["grasp_engaged"]
    # reported load = reference; mismatch = tip geometry
    ref = LoadReference(TASK)
    for k in (1999, 2000, 2100, 4000):
        np.testing.assert_allclose(r["load"][k, :2], ref.position(k * TASK.dt), atol=0)
        q = r["x"][k, :4]
        t1, t2 = fk(ROBOT, 0, q[:2]), fk(ROBOT, 1, q[2:])
        np.testing.assert_allclose(
            r["mismatch"][k], [t1[0] - t2[0] - 0.15, t1[1] - t2[1]], atol=1e-15
        )


def test_paper_model_against_scipy(runs):
    """The paper plant over 2.0-2.1 s against solve_ivp (DOP853, rtol 1e-12) of forward_dynamics
    with the
    minimum-grip forces, same held torques."""
    from dualarm_model.load_reference import min_grip_forces

    r = runs[("paper", DEFAULT.substeps)]
    ref = LoadReference(TASK)

    def f(t, x, u):
        g = min_grip_forces(ROBOT, ref.acceleration(t))
        d1 = forward_dynamics(ROBOT, 0, x[0:2], x[4:6], u[0:2], (g.F1, -g.Fs1y))
        d2 = forward_dynamics(ROBOT, 1, x[2:4], x[6:8], u[2:4], (-g.F2, -g.Fs2y))
        return np.concatenate([x[4:8], d1, d2])

    x = r["x"][2000].copy()
    for k in range(2000, 2100):
        sol = solve_ivp(
            f,
            (k * TASK.dt, (k + 1) * TASK.dt),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            args=(r["u"][k],),
        )
        x = sol.y[:, -1]
        np.testing.assert_allclose(x, r["x"][k + 1], atol=2e-9)


# ---------------------------------------------------------------------------------------------
# closed chain: an independent formulation with Lagrange multipliers in full coordinates (q, p)
def _kkt(robot, q, dq, dp, tau):
    """Full-coordinate constrained dynamics: [[Mf, -G^T], [G, 0]] [ddX; lam] = [Q; -Gdot dX].
    X = (q1..q4, px, py); constraints tip_i(q_i) - face_i(p) = 0. lam_i is the force the load
    exerts on
    tip i (the arm gets J_i^T lam_i, the load -lam_1 - lam_2). Returns ddq (4,), ddp (2,), lam (2,
    2)."""
    M = robot.load_mass
    Mf = np.zeros((6, 6))
    Mf[0:2, 0:2] = mass_matrix(robot, 0, q[0:2])
    Mf[2:4, 2:4] = mass_matrix(robot, 1, q[2:4])
    Mf[4:6, 4:6] = M * np.eye(2)
    Q = np.zeros(6)
    for i in range(2):
        s = slice(2 * i, 2 * i + 2)
        Q[s] = tau[s] - bias(robot, i, q[s], dq[s]) - damping(robot, i) @ dq[s]
    G = np.zeros((4, 6))
    G[0:2, 0:2] = jacobian(robot, 0, q[0:2])
    G[2:4, 2:4] = jacobian(robot, 1, q[2:4])
    G[0:2, 4:6] = -np.eye(2)
    G[2:4, 4:6] = -np.eye(2)
    gd = np.concatenate(
        [
            jacobian_dot(robot, 0, q[0:2], dq[0:2]) @ dq[0:2],
            jacobian_dot(robot, 1, q[2:4], dq[2:4]) @ dq[2:4],
        ]
    )
    A = np.block([[Mf, -G.T], [G, np.zeros((4, 4))]])
    sol = np.linalg.solve(A, np.concatenate([Q, -gd]))
    return sol[0:4], sol[4:6], sol[6:10].reshape(2, 2)


def _grasped_state(p, v, k=0):
    off = np.array([ROBOT.d1 / 2, 0.0])
    q = np.concatenate([ik(ROBOT, 0, p + off), ik(ROBOT, 1, p - off)])
    dq = np.concatenate(
        [
            np.linalg.solve(jacobian(ROBOT, 0, q[:2]), v),
            np.linalg.solve(jacobian(ROBOT, 1, q[2:]), v),
        ]
    )
    return PlantState(
        t=k * TASK.dt,
        k=k,
        q=q,
        dq=dq,
        load_pos=np.array(p, float),
        load_vel=np.array(v, float),
        grasped=True,
        released=False,
    )


def test_closed_chain_forces_match_lagrange_multipliers():
    plant = ClosedChainPlant(ROBOT, TASK, DEFAULT)
    rng = np.random.default_rng(2)
    for _ in range(30):
        p = np.array([rng.uniform(-0.35, 0.35), rng.uniform(0.7, 1.3)])
        v = rng.uniform(-1.0, 1.0, 2)
        tau = rng.uniform(-800.0, 800.0, 4)
        st = _grasped_state(p, v)
        plant.set_state(st)
        it = plant.interaction(tau[:], ZERO4)
        ddq, ddp, lam = _kkt(ROBOT, st.q, st.dq, v, tau)
        # phi_1 = (F1, -Fs1y), phi_2 = (-F2, -Fs2y)
        expect = [lam[0, 0], -lam[1, 0], -lam[0, 1], -lam[1, 1]]
        np.testing.assert_allclose([it.F1, it.F2, it.Fs1y, it.Fs2y], expect, rtol=1e-9, atol=1e-7)
        # load's Newton equations (Eqs. 10-11)
        assert ROBOT.load_mass * ddp[0] == pytest.approx(it.F2 - it.F1, abs=1e-7)
        assert ROBOT.load_mass * ddp[1] == pytest.approx(it.Fs1y + it.Fs2y, abs=1e-7)
        mu, hz = ROBOT.mu, 0.5 * ROBOT.load_mass * ROBOT.g
        assert it.friction_margin == pytest.approx(
            min(mu * it.F1 - math.hypot(it.Fs1y, hz), mu * it.F2 - math.hypot(it.Fs2y, hz)),
            abs=1e-9,
        )


def test_closed_chain_against_scipy_kkt(runs):
    """Closed-chain plant over 2.0-2.1 s against solve_ivp of the KKT formulation, same held
    torques."""
    r = runs[("closed_chain", DEFAULT.substeps)]

    def f(t, x, u):
        ddq, ddp, _ = _kkt(ROBOT, x[0:4], x[6:10], x[10:12], u)
        return np.concatenate([x[6:12], ddq, ddp])

    x = np.concatenate(
        [r["x"][2000, :4], r["load"][2000, :2], r["x"][2000, 4:], r["load"][2000, 2:]]
    )
    for k in range(2000, 2100):
        sol = solve_ivp(
            f,
            (k * TASK.dt, (k + 1) * TASK.dt),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-13,
            args=(r["u"][k],),
        )
        x = sol.y[:, -1]
        np.testing.assert_allclose(x[0:4], r["x"][k + 1, :4], atol=1e-9)
        np.testing.assert_allclose(x[4:6], r["load"][k + 1, :2], atol=1e-9)
        np.testing.assert_allclose(x[6:10], r["x"][k + 1, 4:], atol=1e-7)


def test_closed_chain_constraint_drift(runs):
    r = runs[("closed_chain", DEFAULT.substeps)]
    off = np.array([ROBOT.d1 / 2, 0.0])
    worst = 0.0
    for k in range(2000, len(r["t"])):
        q, p = r["x"][k, :4], r["load"][k, :2]
        worst = max(
            worst,
            np.abs(fk(ROBOT, 0, q[:2]) - (p + off)).max(),
            np.abs(fk(ROBOT, 1, q[2:]) - (p - off)).max(),
        )
        # velocities consistent too: J_i dq_i = dp
        dq, v = r["x"][k, 4:], r["load"][k, 2:]
        assert np.abs(jacobian(ROBOT, 0, q[:2]) @ dq[:2] - v).max() < 1e-10
        assert np.abs(jacobian(ROBOT, 1, q[2:]) @ dq[2:] - v).max() < 1e-10
    assert worst < 1e-9
    assert np.abs(r["mismatch"][2000:]).max() < 1e-9
    assert np.abs(r["load"][-1, :2] - [-0.3, 1.2]).max() < 0.05  # it did carry the load


def test_internal_force_changes_no_motion():
    """Adding J_1^T h to arm 1 and J_2^T (-h) to arm 2 changes the contact forces by exactly h,
    not the motion."""
    rng = np.random.default_rng(4)
    h = np.array([-40.0, 7.0])
    for _ in range(5):
        st = _grasped_state(
            np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.8, 1.2)]), rng.uniform(-0.5, 0.5, 2)
        )
        tau = rng.uniform(-300, 300, 4)
        extra = np.concatenate(
            [jacobian(ROBOT, 0, st.q[:2]).T @ h, jacobian(ROBOT, 1, st.q[2:]).T @ (-h)]
        )
        a, b = ClosedChainPlant(ROBOT, TASK, DEFAULT), ClosedChainPlant(ROBOT, TASK, DEFAULT)
        a.set_state(st)
        b.set_state(st)
        ia, ib = a.interaction(tau, ZERO4), b.interaction(tau, extra)
        # phi_1 -> phi_1 - h, phi_2 -> phi_2 + h
        assert ib.F1 == pytest.approx(ia.F1 - h[0], abs=1e-8)
        assert ib.F2 == pytest.approx(ia.F2 - h[0], abs=1e-8)
        assert ib.Fs1y == pytest.approx(ia.Fs1y + h[1], abs=1e-8)
        assert ib.Fs2y == pytest.approx(ia.Fs2y - h[1], abs=1e-8)
        # the same through the independent KKT form: accelerations equal, multipliers shifted by h
        ddq_a, ddp_a, lam_a = _kkt(ROBOT, st.q, st.dq, st.load_vel, tau)
        ddq_b, ddp_b, lam_b = _kkt(ROBOT, st.q, st.dq, st.load_vel, tau + extra)
        np.testing.assert_allclose(ddp_b, ddp_a, atol=1e-9)
        np.testing.assert_allclose(ddq_b, ddq_a, atol=1e-9)
        np.testing.assert_allclose(lam_b, lam_a + np.array([-h, h]), atol=1e-9)
        # over one held step the torque stays J(q_k)^T h while J(q) moves, so the motion differs
        # only at
        # second order in dt (measured: ~1e-9 m, ~5e-6 m/s after 1 ms)
        a.step(tau, ZERO4)
        b.step(tau, extra)
        assert np.abs(b.state.load_pos - a.state.load_pos).max() < 1e-8
        assert np.abs(b.state.load_vel - a.state.load_vel).max() < 1e-4
        # but the same torque on a free arm does move it: the test is not vacuous
        assert (
            np.abs(forward_dynamics(ROBOT, 0, st.q[:2], st.dq[:2], extra[:2], ZERO4[:2])).max()
            > 1.0
        )


# ---------------------------------------------------------------------------------------------
def _ke_arms(x):
    return kinetic_energy(ROBOT0, 0, x[0:2], x[4:6]) + kinetic_energy(ROBOT0, 1, x[2:4], x[6:8])


ROBOT0 = replace(ROBOT, b=np.zeros(4))


@pytest.mark.parametrize("model", MODELS)
def test_energy_free_arms(model):
    """b = 0, no torques, no grasp in the run: kinetic energy conserved to < 1e-9 relative over 4
    s."""
    task = replace(TASK, t_grasp=100.0)
    plant = make_plant(ROBOT0, task, DEFAULT)
    dq0 = np.array([1.2, -2.0, -0.7, 1.6])
    plant.set_state(replace(plant.state, dq=dq0))
    r = _record(plant, lambda k, s: ZERO4, task.n_steps)
    E = np.array([_ke_arms(x) for x in r["x"]])
    assert E[0] > 1.0
    assert np.abs(E / E[0] - 1.0).max() < 1e-9
    assert np.abs(r["x"][-1, :4] - r["x"][0, :4]).max() > 1.0  # the arms really moved
    assert not r["events"] and not r["grasped"].any()


def test_energy_closed_chain():
    """b = 0, no torques, grasped from the start with a consistent moving state: arms + load
    kinetic
    energy conserved to < 1e-9 relative over 4 s; constraint drift < 1e-9 m."""
    plant = ClosedChainPlant(ROBOT0, TASK, DEFAULT)
    plant.set_state(_grasped_state(np.array([0.0, 1.0]), np.array([0.06, -0.04])))
    r = _record(plant, lambda k, s: ZERO4, TASK.n_steps)
    M = ROBOT.load_mass
    E = np.array(
        [_ke_arms(x) + 0.5 * M * (ld[2] ** 2 + ld[3] ** 2) for x, ld in zip(r["x"], r["load"])]
    )
    assert np.abs(E / E[0] - 1.0).max() < 1e-9
    assert np.abs(r["load"][-1, :2] - r["load"][0, :2]).max() > 0.05  # the load moved
    off = np.array([ROBOT.d1 / 2, 0.0])
    drift = max(
        max(
            np.abs(fk(ROBOT, 0, x[0:2]) - (ld[:2] + off)).max(),
            np.abs(fk(ROBOT, 1, x[2:4]) - (ld[:2] - off)).max(),
        )
        for x, ld in zip(r["x"], r["load"])
    )
    assert drift < 1e-9
    assert r["grasped"].all()


# ---------------------------------------------------------------------------------------------
def _mirror_q(x):
    """Mirror x -> -x of the joint state (q1..q4, dq1..dq4): arm 1 <-> arm 2,
    (q1, q2, q3, q4) -> (pi - q3, -q4, pi - q1, -q2), velocities (and torques) -> (-v3, -v4, -v1,
    -v2)."""
    q, dq = x[:4], x[4:]
    return np.concatenate([[math.pi - q[2], -q[3], math.pi - q[0], -q[1]], -dq[[2, 3, 0, 1]]])


def _mirror_tau(u):
    return -u[[2, 3, 0, 1]]


@pytest.mark.parametrize("model", MODELS)
def test_mirrored_inputs_give_mirrored_motion(runs, model):
    """The mirrored task (load x negated) driven by the mirrored torque table moves as the mirror
    image."""
    a = runs[(model, DEFAULT.substeps)]
    task_m = replace(TASK, load_initial=np.array([-0.3, 0.8]), load_final=np.array([0.3, 1.2]))
    np.testing.assert_allclose(
        _mirror_q(np.concatenate([TASK.q0, ZERO4]))[:4], TASK.q0, atol=1e-15
    )
    params = replace(DEFAULT, model=model)
    plant = make_plant(ROBOT, task_m, params)
    b = _record(plant, lambda k, s: _mirror_tau(a["u"][k]), TASK.n_steps)
    mx = np.array([_mirror_q(x) for x in a["x"]])
    assert np.abs(b["x"][:, :4] - mx[:, :4]).max() < 1e-9
    assert np.abs(b["x"][:, 4:] - mx[:, 4:]).max() < 1e-8
    np.testing.assert_allclose(b["load"][:, 0], -a["load"][:, 0], atol=1e-9)
    np.testing.assert_allclose(b["load"][:, 1], a["load"][:, 1], atol=1e-9)
    # forces: F1 <-> F2, Fs1y <-> Fs2y; mismatch x kept, y negated
    g = slice(2000, None)
    np.testing.assert_allclose(
        b["forces"][g, [0, 1, 2, 3]], a["forces"][g, [1, 0, 3, 2]], atol=1e-6
    )
    np.testing.assert_allclose(b["mismatch"][:, 0], a["mismatch"][:, 0], atol=1e-9)
    np.testing.assert_allclose(b["mismatch"][:, 1], -a["mismatch"][:, 1], atol=1e-9)
    # an unmirrored torque table breaks it (the test can fail)
    c = _record(make_plant(ROBOT, task_m, params), lambda k, s: a["u"][k], 300)
    assert np.abs(c["x"][:, :4] - mx[:301, :4]).max() > 1e-3


# ---------------------------------------------------------------------------------------------
def test_engagement_projection():
    """Arrive off the faces and moving: the projection puts the tips on the faces, keeps the load
    where it
    rests, and the velocities follow the impulsive KKT system (inelastic, generalized momentum
    kept)."""
    k0 = int(round(TASK.t_grasp / TASK.dt)) - 1
    off = np.array([ROBOT.d1 / 2, 0.0])
    p0 = np.array(TASK.load_initial)
    q = np.concatenate(
        [ik(ROBOT, 0, p0 + off + [0.004, -0.003]), ik(ROBOT, 1, p0 - off + [-0.002, 0.005])]
    )
    dq = np.array([0.3, -0.2, -0.25, 0.4])
    st = PlantState(
        t=k0 * TASK.dt,
        k=k0,
        q=q,
        dq=dq,
        load_pos=p0,
        load_vel=np.zeros(2),
        grasped=False,
        released=False,
    )
    tau = np.array([5.0, -3.0, 2.0, 1.0])
    # velocities just before the impact: the same step on free arms
    free = PaperPlant(ROBOT, replace(TASK, t_grasp=100.0), DEFAULT)
    free.set_state(st)
    free.step(tau, ZERO4)
    qm, dqm = free.state.q, free.state.dq
    plant = ClosedChainPlant(ROBOT, TASK, DEFAULT)
    plant.set_state(st)
    events = plant.step(tau, ZERO4)
    s = plant.state
    assert s.grasped and s.t == TASK.t_grasp
    assert [e.kind for e in events] == ["grasp_engaged"]
    d = events[0].detail
    np.testing.assert_array_equal(s.load_pos, p0)
    np.testing.assert_allclose(fk(ROBOT, 0, s.q[:2]), p0 + off, atol=1e-12)
    np.testing.assert_allclose(fk(ROBOT, 1, s.q[2:]), p0 - off, atol=1e-12)
    tips_m = np.array([fk(ROBOT, 0, qm[:2]), fk(ROBOT, 1, qm[2:])])
    corr = np.array([p0 + off, p0 - off]) - tips_m
    assert d["position_correction_m"] == pytest.approx(
        np.linalg.norm(corr, axis=1).max(), rel=1e-9
    )
    assert d["position_correction_m"] > 1e-3
    # impulsive KKT at the projected configuration: Mf (dX+ - dX-) = G^T Lambda, G dX+ = 0
    qp = s.q
    Mf = np.zeros((6, 6))
    Mf[0:2, 0:2], Mf[2:4, 2:4], Mf[4:6, 4:6] = (
        mass_matrix(ROBOT, 0, qp[:2]),
        mass_matrix(ROBOT, 1, qp[2:]),
        1.5 * np.eye(2),
    )
    G = np.zeros((4, 6))
    G[0:2, 0:2], G[2:4, 2:4] = jacobian(ROBOT, 0, qp[:2]), jacobian(ROBOT, 1, qp[2:])
    G[0:2, 4:6] = G[2:4, 4:6] = -np.eye(2)
    A = np.block([[Mf, -G.T], [G, np.zeros((4, 4))]])
    sol = np.linalg.solve(A, np.concatenate([Mf @ np.concatenate([dqm, [0.0, 0.0]]), np.zeros(4)]))
    np.testing.assert_allclose(s.dq, sol[0:4], atol=1e-10)
    np.testing.assert_allclose(s.load_vel, sol[4:6], atol=1e-12)
    np.testing.assert_allclose(d["impulse_N_s"], sol[6:10].reshape(2, 2), atol=1e-10)
    np.testing.assert_allclose(d["load_impulse_N_s"], -(sol[6:8] + sol[8:10]), atol=1e-10)
    assert d["energy_loss_J"] >= 0.0
    # paper model: engagement is an event without projection
    pp = PaperPlant(ROBOT, TASK, DEFAULT)
    pp.set_state(st)
    ev = pp.step(tau, ZERO4)
    assert [e.kind for e in ev] == ["grasp_engaged"] and ev[0].detail["impulse_norm_N_s"] == 0.0
    np.testing.assert_array_equal(pp.state.q, qm)


def test_slip_release_stops_forces(table):
    r = _pd_run("closed_chain", DEFAULT.substeps, table=table, slip_policy="release")
    kinds = [(e.t, e.kind) for e in r["events"]]
    # the plain PD loop does not squeeze: the grasp fails at the first check
    assert kinds == [(2.0, "grasp_engaged"), (2.0, "slip"), (2.0, "release")]
    k_g = 2000
    assert not r["grasped"][k_g + 1 :].any()
    assert np.all(r["forces"][k_g + 1 :, :4] == 0.0) and np.all(
        np.isinf(r["forces"][k_g + 1 :, 4])
    )
    np.testing.assert_array_equal(
        r["load"][k_g + 1 :], np.tile([0.3, 0.8, 0.0, 0.0], (len(r["t"]) - k_g - 1, 1))
    )
    # the arms continue free: the step after the release equals a free-arm step
    free = PaperPlant(ROBOT, replace(TASK, t_grasp=100.0), DEFAULT)
    for k in (k_g, k_g + 500):
        free.set_state(
            PlantState(
                t=k * TASK.dt,
                k=k,
                q=r["x"][k, :4],
                dq=r["x"][k, 4:],
                load_pos=np.zeros(2),
                load_vel=np.zeros(2),
                grasped=False,
                released=False,
            )
        )
        free.step(r["u"][k], ZERO4)
        np.testing.assert_allclose(
            np.concatenate([free.state.q, free.state.dq]), r["x"][k + 1], atol=1e-13
        )
    assert make_plant(ROBOT, TASK, PlantParams(model="closed_chain")).state.released is False


def test_slip_warn_onset_and_end():
    """warn: "slip" at each onset, "slip_end" when it holds again, load stays attached."""
    plant = ClosedChainPlant(ROBOT, TASK, DEFAULT)
    st = _grasped_state(np.array([0.3, 0.8]), np.zeros(2), k=2000)
    plant.set_state(st)
    h = np.array([-100.0, 0.0])  # squeeze 100 N: margin 40 - 7.36 N > 0
    squeeze = np.concatenate(
        [jacobian(ROBOT, 0, st.q[:2]).T @ h, jacobian(ROBOT, 1, st.q[2:]).T @ (-h)]
    )
    events, margins = [], []
    for k in range(15):
        u = squeeze if 5 <= k < 10 else ZERO4
        margins.append(plant.interaction(u, ZERO4).friction_margin)
        events += plant.step(u, ZERO4)
    assert [e.kind for e in events] == ["slip", "slip_end", "slip"]
    assert [e.t for e in events] == [2000 * TASK.dt, 2005 * TASK.dt, 2010 * TASK.dt]
    assert margins[0] == pytest.approx(-0.5 * 1.5 * 9.81, abs=1e-9)  # no squeeze: margin -Mg/2
    assert margins[5] == pytest.approx(0.4 * 100.0 - 0.5 * 1.5 * 9.81, abs=1e-8)
    assert plant.state.grasped and not plant.state.released
    np.testing.assert_allclose(
        plant.state.load_pos, [0.3, 0.8], atol=1e-12
    )  # held at rest, no motion


# ---------------------------------------------------------------------------------------------
def test_params_files(tmp_path):
    f = params_dir() / "plant.yaml"
    p = PlantParams.from_files([params_dir() / "robot.yaml", f])
    assert p == PlantParams.default()
    check_files([f], {"plant": PLANT_SCHEMA})
    assert PlantParams.from_files([f], overrides={"model": "closed_chain"}).model == "closed_chain"
    bad = tmp_path / "bad.yaml"
    for key, value, text in [
        ("substeps", "0", "0"),
        ("model", "'rigid'", "rigid"),
        ("slip_policy", "drop", "drop"),
        ("slip_tolerance_N", "1", "1"),
    ]:
        bad.write_text(f"plant:\n  ros__parameters:\n    {key}: {value}\n")
        with pytest.raises(ParamError) as exc:
            PlantParams.from_files([f, bad])
        msg = str(exc.value)
        assert str(bad) in msg and key in msg and text in msg, msg
    bad.write_text("plant:\n  ros__parameters:\n    substep: 4\n")
    with pytest.raises(ParamError, match="substep"):
        PlantParams.from_files([bad])
    with pytest.raises(ValueError, match="plant model"):
        make_plant(ROBOT, TASK, replace(DEFAULT, model="rigid"))


def test_event_and_state_types():
    plant = make_plant(ROBOT, TASK, DEFAULT)
    s = plant.reset()
    assert s.t == 0.0 and s.k == 0 and not s.grasped and not s.released
    np.testing.assert_array_equal(s.q, TASK.q0)
    np.testing.assert_array_equal(s.dq, ZERO4)
    assert isinstance(Event(0.0, "x"), Event)
