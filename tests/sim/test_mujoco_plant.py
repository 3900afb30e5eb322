"""The ``mujoco`` plant model (dualarm_sim.mujoco_plant) on the real MuJoCo engine.

References are independent of the model's own output: the parameter files (the MJCF must carry
their numbers), the paper's kinematics and Lagrangian arm dynamics (``dualarm_sim.dynamics``),
statics (a held load's weight is carried by vertical friction) and Coulomb's law (mu F < Mg/2 must
fall). The closed-loop runs (the paper's default grasp, the cross-check against the closed chain)
are in tests/bringup/test_mujoco_runs.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from dualarm_msgs_util.robot import RobotParams, TaskParams  # noqa: E402
from dualarm_sim.dynamics import bias, mass_matrix  # noqa: E402
from dualarm_sim.mujoco_plant import MujocoPlant, build_mjcf  # noqa: E402
from dualarm_sim.params import PlantParams  # noqa: E402
from dualarm_sim.plant import PlantState  # noqa: E402
from dualarm_sim.plants import make_plant  # noqa: E402
from dualarm_sim.sensing import TipWrenchSensor, sensor_to_world  # noqa: E402
from dualarm_model.kinematics import fk, ik, jacobian  # noqa: E402

ROBOT = RobotParams.default()
TASK = TaskParams.default()
MUJOCO = PlantParams(model="mujoco")
ZERO4 = np.zeros(4)
MG = ROBOT.load_mass * ROBOT.g


def _odd_robot() -> RobotParams:
    """A robot with a different value on every link (catches index mix-ups)."""
    return replace(
        ROBOT,
        m=np.array([2.1, 1.7, 2.4, 1.3]),
        inertia=np.array([0.12, 0.09, 0.15, 0.07]),
        L=np.array([0.85, 0.8, 0.95, 0.75]),
        a=np.array([0.33, 0.31, 0.4, 0.29]),
        b=np.array([80.0, 70.0, 95.0, 60.0]),
        load_mass=1.2,
        mu=0.5,
        d1=0.17,
        d2=0.95,
        g=9.7,
    )


def _squeeze_torques(robot, q, f):
    """J^T h with h_1 = (-f, 0), h_2 = (f, 0): tips push on the load with f (N)."""
    u = np.zeros(4)
    for arm, h in ((0, (-f, 0.0)), (1, (f, 0.0))):
        u[2 * arm : 2 * arm + 2] = jacobian(robot, arm, q[2 * arm : 2 * arm + 2]).T @ np.array(h)
    return u


def _grasp_pose(robot, task):
    off = np.array([robot.d1 / 2, 0.0])
    p = np.asarray(task.load_initial, dtype=float)
    return np.concatenate([ik(robot, 0, p + off), ik(robot, 1, p - off)])


def _hold_run(f, seconds=1.0, params=MUJOCO, robot=ROBOT):
    """Arms at the grasp pose under a joint PD plus a squeeze f (N); the support goes at t = 0.1 s.
    Returns (plant, events, rows [t, z, F1, F2, Fs1z + Fs2z, margin])."""
    task = replace(TASK, t_grasp=0.1, t_end=0.1 + seconds)
    p = make_plant(robot, task, params)
    qg = _grasp_pose(robot, task)
    p.set_state(replace(p.state, q=qg, dq=ZERO4))
    events, rows = [], []
    for _k in range(task.n_steps):
        s = p.state
        u = 3000.0 * (qg - s.q) - 150.0 * s.dq + _squeeze_torques(robot, s.q, f)
        it = p.interaction(u, ZERO4)
        rows.append([s.t, s.load_z, it.F1, it.F2, it.Fs1z + it.Fs2z, it.friction_margin])
        events += p.step(u, ZERO4)
    return p, events, np.array(rows)


# ---- the generated model carries the parameter files' numbers ----------


@pytest.mark.parametrize("robot", [ROBOT, _odd_robot()], ids=["paper", "odd"])
def test_mjcf_is_generated_from_the_parameters(robot):
    p = MujocoPlant(robot, TASK, MUJOCO)
    m = p.m
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    for arm in (0, 1):
        for link in (0, 1):
            i = 2 * arm + link
            b = bid(f"arm{arm + 1}_link{link + 1}")
            assert m.body_mass[b] == pytest.approx(robot.m[i], rel=1e-12)
            assert m.body_inertia[b][2] == pytest.approx(robot.inertia[i], rel=1e-12)
            assert m.body_ipos[b] == pytest.approx([robot.a[i], 0.0, 0.0], abs=1e-12)
            assert m.dof_damping[p._vadr[i]] == pytest.approx(robot.b[i], rel=1e-12)
        assert m.body_pos[bid(f"arm{arm + 1}_link1")] == pytest.approx(
            [*robot.base(arm), 0.0], abs=1e-12
        )
        assert m.body_pos[bid(f"arm{arm + 1}_link2")][0] == pytest.approx(
            robot.L[2 * arm], rel=1e-12
        )
        assert m.body_pos[bid(f"arm{arm + 1}_fingertip")][0] == pytest.approx(
            robot.L[2 * arm + 1], rel=1e-12
        )
    load = bid("load")
    assert m.body_mass[load] == pytest.approx(robot.load_mass, rel=1e-12)
    g = p._load_geom
    r = MUJOCO.mujoco_fingertip_radius_m
    # touching tips are d1 apart
    assert m.geom_size[g][0] + r == pytest.approx(robot.d1 / 2, rel=1e-12)
    assert m.geom_friction[g][0] == m.geom_friction[p._tip_geoms[0]][0] == robot.mu
    assert m.opt.gravity == pytest.approx([0.0, 0.0, -robot.g])
    assert m.opt.timestep * p.n_physics == pytest.approx(TASK.dt, rel=1e-12)
    assert (
        m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        and m.opt.noslip_iterations == MUJOCO.mujoco_noslip_iterations
    )


@pytest.mark.parametrize("robot", [ROBOT, _odd_robot()], ids=["paper", "odd"])
def test_tip_points_and_arm_dynamics_equal_the_paper_model(robot):
    """At random states the fingertip sites are the paper's FK tips, and MuJoCo's joint-space
    inertia and bias forces equal the Lagrangian model of dynamics.py (Eqs. 3-6)."""
    p = MujocoPlant(robot, TASK, MUJOCO)
    m, d = p.m, p.d
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-3, 3, 4)
        dq = rng.uniform(-2, 2, 4)
        p.set_state(replace(p.state, q=q, dq=dq))
        for arm in (0, 1):
            assert d.site_xpos[p._tip_sites[arm]][:2] == pytest.approx(
                fk(robot, arm, q[2 * arm : 2 * arm + 2]), abs=1e-12
            )
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        for arm in (0, 1):
            idx = p._vadr[2 * arm : 2 * arm + 2]
            qa, va = q[2 * arm : 2 * arm + 2], dq[2 * arm : 2 * arm + 2]
            assert M[np.ix_(idx, idx)] == pytest.approx(mass_matrix(robot, arm, qa), abs=1e-12)
            assert d.qfrc_bias[idx] == pytest.approx(bias(robot, arm, qa, va), abs=1e-11)


def test_bad_settings_are_refused_with_the_key():
    with pytest.raises(ValueError, match="mujoco_timestep_s"):
        MujocoPlant(ROBOT, TASK, replace(MUJOCO, mujoco_timestep_s=0.0003))
    with pytest.raises(ValueError, match="mujoco_fingertip_radius_m"):
        MujocoPlant(ROBOT, TASK, replace(MUJOCO, mujoco_fingertip_radius_m=0.08))
    assert "<weld" in build_mjcf(ROBOT, TASK, MUJOCO)


# ---- friction holds, or does not ----------


def test_a_squeezed_load_holds_and_its_weight_is_carried_by_friction():
    """mu F = 12 N > Mg/2 = 7.36 N: no slip, no drop; Fs1z + Fs2z = Mg; creep < 1 um in 1 s."""
    p, events, rows = _hold_run(30.0)
    kinds = [e.kind for e in events]
    assert kinds == ["grasp_engaged"]
    after = rows[rows[:, 0] >= 0.2]
    assert np.all(np.abs(after[:, 2] - 30.0) < 0.05) and np.all(np.abs(after[:, 3] - 30.0) < 0.05)
    assert np.all(np.abs(after[:, 4] - MG) < 1e-3)
    assert np.all(after[:, 5] > 0.4 * 30.0 - MG / 2 - 0.01)  # mu F - |F_t| with F_t = Mg/2
    creep = rows[rows[:, 0] >= 0.1][0, 1] - p.state.load_z
    assert 0.0 <= creep < 1e-6
    assert p.state.grasped and not p.state.released


def test_an_under_squeezed_load_slides_and_falls():
    """mu F = 6 N < Mg/2: the load slips at once and drops (Coulomb; nothing prescribes this). It
    slides down at about g - 2 mu F / M = 1.81 m/s^2 (kinetic friction; measured within 15 %:
    MuJoCo's soft contacts make a sliding load rattle between the tips, docs/plant.md)."""
    p, events, rows = _hold_run(15.0, seconds=0.3)
    kinds = [e.kind for e in events]
    assert kinds[0] == "grasp_engaged" and "slip" in kinds and "drop" in kinds
    slip = next(e for e in events if e.kind == "slip")
    drop = next(e for e in events if e.kind == "drop")
    assert slip.t == pytest.approx(0.101, abs=1.5e-3) and slip.t < drop.t
    h = MUJOCO.mujoco_drop_height_m
    a = ROBOT.g - 2 * ROBOT.mu * 15.0 / ROBOT.load_mass
    assert 0.1 + math.sqrt(2 * h / (1.15 * a)) < drop.t < 0.1 + math.sqrt(2 * h / (0.85 * a))
    assert drop.detail["fall_m"] > h and not drop.detail["lost_contact"]
    sliding = rows[(rows[:, 0] > 0.102) & (rows[:, 0] < drop.t)]
    acc = 2 * np.polyfit(sliding[:, 0], sliding[:, 1], 2)[0]
    assert -1.15 * a < acc < -0.85 * a
    assert p.state.released and not p.state.grasped


# ---- interface: interaction is pure, runs repeat, sensors ----------


def _pd_loop(p, n, f=30.0, call_interaction=True):
    qg = _grasp_pose(p.robot, p.task)
    out = []
    for _k in range(n):
        s = p.state
        u = 3000.0 * (qg - s.q) - 150.0 * s.dq + _squeeze_torques(p.robot, s.q, f)
        if call_interaction:
            p.interaction(u, ZERO4)
            p.interaction(u, ZERO4)
        p.step(u, ZERO4)
        out.append(np.concatenate([p.state.q, p.state.dq, p.state.load_pos, [p.state.load_z]]))
    return np.array(out)


def test_interaction_does_not_change_the_trajectory_and_runs_repeat_bit_for_bit():
    task = replace(TASK, t_grasp=0.05, t_end=0.2)
    a = _pd_loop(make_plant(ROBOT, task, MUJOCO), 200, call_interaction=True)
    b = _pd_loop(make_plant(ROBOT, task, MUJOCO), 200, call_interaction=False)
    assert np.array_equal(a, b)


def test_tip_wrench_is_the_load_force_on_the_tip_in_the_sensor_frame():
    """Steady hold: the averaged sensor reading, turned into world axes, is the force the load
    exerts on each tip (F1 pushes tip 1 outwards along +x), and the two carry the weight."""
    p, _, _ = _hold_run(30.0, seconds=0.3)
    q = p.state.q
    it = p.interaction(_squeeze_torques(ROBOT, q, 30.0), ZERO4)
    w = p.tip_wrench()
    w1, w2 = sensor_to_world(w[0], q[0:2]), sensor_to_world(w[1], q[2:4])
    assert w1[0:3] == pytest.approx([it.F1, -it.Fs1y, -it.Fs1z], abs=0.05)
    assert w2[0:3] == pytest.approx([-it.F2, -it.Fs2y, -it.Fs2z], abs=0.05)
    assert w1[2] + w2[2] == pytest.approx(-MG, abs=1e-3)
    # the moment about the tip point is that of a force at the sphere surface, r from the centre
    r = MUJOCO.mujoco_fingertip_radius_m
    assert np.linalg.norm(w1[3:6]) <= r * np.linalg.norm(w1[0:3]) * (1 + 1e-9)


@pytest.mark.parametrize("model", ["paper", "closed_chain"])
def test_tip_wrench_of_the_planar_models_is_their_contact_force(model):
    """Paper / closed-chain plants: the period average of the stage forces, in the sensor frame.
    Held at rest under a pure squeeze the forces are constant: the reading is the interaction
    force (and -Mg/2 vertically, Eq. 2), no torque; 0 at k = 0."""
    p = make_plant(ROBOT, TASK, PlantParams(model=model))
    assert np.all(p.tip_wrench() == 0.0)
    qg = _grasp_pose(ROBOT, TASK)
    k = int(round(3.9 / TASK.dt))  # paper model: the reference has come to rest
    p.set_state(
        PlantState(
            t=k * TASK.dt,
            k=k,
            q=qg,
            dq=ZERO4,
            load_pos=TASK.load_initial,
            load_vel=np.zeros(2),
            grasped=True,
            released=False,
        )
    )
    u = _squeeze_torques(ROBOT, p.state.q, 30.0)
    it0 = p.interaction(u, ZERO4)
    p.step(u, ZERO4)
    it1 = p.interaction(u, ZERO4)
    q = p.state.q
    w = p.tip_wrench()
    w1, w2 = sensor_to_world(w[0], q[0:2]), sensor_to_world(w[1], q[2:4])
    assert w1[0] == pytest.approx(0.5 * (it0.F1 + it1.F1), rel=1e-6)
    assert w2[0] == pytest.approx(-0.5 * (it0.F2 + it1.F2), rel=1e-6)
    assert w1[2] == pytest.approx(-MG / 2, rel=1e-12)
    assert w2[2] == pytest.approx(-MG / 2, rel=1e-12)
    assert np.all(w[:, 3:6] == 0.0)


def test_closed_chain_tip_wrench_balances_the_load_momentum():
    """The load's momentum change over a period is minus the period impulse of the two tip forces
    (world axes; the sensor frames turn by ~1e-4 rad over the period, hence 0.05 N)."""
    p = make_plant(ROBOT, TASK, PlantParams(model="closed_chain"))
    qg = _grasp_pose(ROBOT, TASK)
    p.set_state(
        PlantState(
            t=2.5,
            k=2500,
            q=qg,
            dq=ZERO4,
            load_pos=TASK.load_initial,
            load_vel=np.array([0.2, -0.1]),
            grasped=True,
            released=False,
        )
    )
    v0 = p.state.load_vel
    u = np.array([40.0, -25.0, 30.0, 10.0])
    p.step(u, ZERO4)
    q = p.state.q
    w = p.tip_wrench()
    f_tips = sensor_to_world(w[0], q[0:2])[0:2] + sensor_to_world(w[1], q[2:4])[0:2]
    dp = ROBOT.load_mass * (p.state.load_vel - v0) / TASK.dt
    assert np.abs(dp).max() > 1.0  # the load accelerates: the check is not vacuous
    assert -f_tips == pytest.approx(dp, abs=0.05)


def test_sensor_noise_is_seeded_per_step_and_off_by_default():
    w = np.arange(12.0).reshape(2, 6)
    assert np.array_equal(TipWrenchSensor().measure(5, w), w)
    s = TipWrenchSensor(0.5, 0.01, seed=7)
    a, b, c = s.measure(5, w), s.measure(5, w), s.measure(6, w)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    n = np.array(
        [TipWrenchSensor(0.5, 0.01, seed=7).measure(k, np.zeros((2, 6))) for k in range(4000)]
    )
    assert n[:, :, 0:3].std() == pytest.approx(0.5, rel=0.05) and n[
        :, :, 3:6
    ].std() == pytest.approx(0.01, rel=0.05)
