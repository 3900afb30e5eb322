"""Grip-force controller core (dualarm_fuzzy_control.grip_control): internal-force map, targets,
law."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dualarm_fuzzy_control.fuzzy import FuzzySystem
from dualarm_fuzzy_control.grip_control import (
    FuzzyPI,
    GripController,
    face_forces,
    internal_torques,
    internal_wrench,
    required_squeeze,
    sensor_to_world,
)
from dualarm_fuzzy_control.params import GRIP_SCHEMA, GripParams
from dualarm_msgs_util.robot import RobotParams, TaskParams
from held_plant import held_plant


@pytest.fixture(scope="module")
def robot():
    return RobotParams.default()


@pytest.fixture(scope="module")
def task():
    return TaskParams.default()


def test_schema_defaults_are_the_dataclass_defaults():
    assert GripParams.default() == GripParams()
    assert {s.name for s in GRIP_SCHEMA} >= {"squeeze_safety_factor", "noise_allowance_sigmas"}


def test_required_squeeze_at_rest_and_moving(robot):
    mg2mu = robot.load_mass * robot.g / (2 * robot.mu)
    assert required_squeeze(robot, (0.0, 0.0)) == pytest.approx(mg2mu, rel=1e-15)
    # (F1 + F2)/2 = f_min + M |a_x| / 2, f_min from the y acceleration (Eqs. 10-13)
    ax, ay = -24.0, 16.0
    f_min = math.hypot(0.5 * robot.load_mass * ay, 0.5 * robot.load_mass * robot.g) / robot.mu
    assert required_squeeze(robot, (ax, ay)) == pytest.approx(
        f_min + 0.5 * robot.load_mass * 24.0, rel=1e-14
    )


def test_face_forces_and_internal_wrench_signs():
    # phi_1 = (F1, -Fs1y), phi_2 = (-F2, -Fs2y)
    F1, F2, Fs1y, Fs2y = face_forces(np.array([[10.0, -3.0], [-12.0, -5.0]]))
    assert (F1, F2, Fs1y, Fs2y) == (10.0, 12.0, 3.0, 5.0)
    assert internal_wrench(F1, F2, Fs1y, Fs2y) == (11.0, -1.0)


@pytest.mark.parametrize(
    "load_pos,load_vel", [((0.3, 0.8), (0.0, 0.0)), ((0.0, 1.0), (-1.2, 0.9))]
)
def test_internal_torques_change_only_the_internal_wrench(robot, task, load_pos, load_vel):
    """In the closed chain, J1^T h1 + J2^T h2 with h1 = -h2 moves F1, F2 by f and the shear by s,
    and leaves the load's acceleration (hence every joint's motion) alone (MODEL-NOTES item 2)."""
    plant = held_plant(robot, task, load_pos, load_vel)
    tau = np.array([40.0, -15.0, 25.0, 8.0])
    d = np.array([1.0, -2.0, 0.5, 0.0])
    f, s = 17.5, -4.25
    a0 = plant._solve(*plant._p, tuple(tau + d))[0:2]
    b = plant.interaction(tau, d)
    tau_g = internal_torques(robot, plant.state.q, f, s)
    a1 = plant._solve(*plant._p, tuple(tau + tau_g + d))[0:2]
    c = plant.interaction(tau + tau_g, d)
    assert c.F1 - b.F1 == pytest.approx(f, abs=1e-9)
    assert c.F2 - b.F2 == pytest.approx(f, abs=1e-9)
    assert c.Fs1y - b.Fs1y == pytest.approx(s, abs=1e-9)
    assert c.Fs2y - b.Fs2y == pytest.approx(-s, abs=1e-9)
    assert np.allclose(a1, a0, atol=1e-9)


def test_fuzzy_pi_integrates_and_clamps():
    fz = FuzzySystem()
    pi = FuzzyPI(fz, 0.05, 0.0, 4.0, 0.0005, limit=10.0)
    assert pi.step(0.0) == 0.0
    c1 = pi.step(2.0)
    assert c1 == pytest.approx(4.0 * fz.evaluate_scalar(0.1, 0.0), rel=1e-15)
    for _ in range(1000):
        c = pi.step(100.0)
    assert c == 10.0
    for _ in range(1000):
        c = pi.step(-100.0)
    assert c == -10.0


def _static_loop(gc, robot, n, w_sq, w_sh, acc=(0.0, 0.0), noise=0.0, seed=0):
    """A static force plant with a one-sample sensor delay: the measured squeeze is the last
    command plus a disturbance w (what the rigid chain is between samples)."""
    rng = np.random.default_rng(seed)
    f = s = 0.0
    q = np.array([0.3, 2.0, 2.8, -2.0])
    out = []
    for k in range(gc.k_grasp, gc.k_grasp + n):
        sq = f + w_sq + noise * rng.standard_normal()
        sh = s + w_sh + noise * rng.standard_normal()
        phi = np.array([[sq, -sh], [-sq, sh]])  # F1 = F2 = sq, Fs1y = sh = -Fs2y
        o = gc.step(k, q, acc, phi)
        f, s = o.squeeze_cmd, o.shear_cmd
        out.append(o)
    return out


def test_controller_zero_before_the_grasp(robot, task):
    gc = GripController(robot, task, GripParams())
    o = gc.step(gc.k_grasp - 1, np.zeros(4), (0.0, 0.0), np.zeros((2, 2)))
    assert np.all(o.tau == 0.0) and math.isnan(o.squeeze)


def test_before_the_grasp_nothing_until_both_tips_sense_contact(robot, task):
    """Zero torque on sensor noise alone (1 N per sample: the window's mean stays below 2 N) and
    with one tip touching; the loop starts once both do, with the targets of t_grasp."""
    gc = GripController(robot, task, GripParams())
    q = np.array([0.3, 2.0, 2.8, -2.0])
    rng = np.random.default_rng(5)
    k0 = gc.k_grasp - 400
    for k in range(k0, k0 + 200):  # noise only
        phi = rng.normal(0.0, 1.0, (2, 2))
        assert np.all(gc.step(k, q, (0.0, 0.0), phi).tau == 0.0)
    for k in range(k0 + 200, k0 + 300):  # tip 1 touches (F1 = 10 N), tip 2 does not
        phi = np.array([[10.0, 0.0], [0.0, 0.0]]) + rng.normal(0.0, 1.0, (2, 2))
        assert np.all(gc.step(k, q, (0.0, 0.0), phi).tau == 0.0)
    assert gc.k_engaged is None
    n_window = round(GripParams().pregrasp_window / task.dt)
    out = []
    for k in range(k0 + 300, k0 + 300 + 2 * n_window):  # both: F1 = F2 = 10 N
        out.append(gc.step(k, q, (0.0, 0.0), np.array([[10.0, 0.0], [-10.0, 0.0]])))
    # the mean over the window passes 2 N after 1/5 of it (the window still holds zeros)
    first = next(i for i, o in enumerate(out) if np.any(o.tau != 0.0))
    assert 0 < first <= n_window
    assert gc.k_engaged == k0 + 300 + first
    o = out[-1]
    F_grasp = required_squeeze(robot, gc.load_acc(gc.k_grasp))
    assert o.squeeze_req == F_grasp and o.squeeze_des == pytest.approx(1.5 * F_grasp, rel=1e-15)
    assert o.squeeze == 10.0 and o.squeeze_cmd > o.squeeze_des  # its PI raises the squeeze
    assert np.any(o.tau != 0.0)


def test_pregrasp_squeeze_off_waits_for_the_grasp(robot, task):
    gc = GripController(robot, task, dataclasses.replace(GripParams(), pregrasp=False))
    q = np.array([0.3, 2.0, 2.8, -2.0])
    phi = np.array([[10.0, 0.0], [-10.0, 0.0]])
    for k in range(gc.k_grasp - 100, gc.k_grasp):
        assert np.all(gc.step(k, q, (0.0, 0.0), phi).tau == 0.0)
    assert np.any(gc.step(gc.k_grasp, q, gc.load_acc(gc.k_grasp), phi).tau != 0.0)
    assert gc.k_engaged == gc.k_grasp


def test_controller_rejects_a_constant_internal_wrench(robot, task):
    """The joint loops' own internal wrench (measured: about -21 N squeeze, +-18 N shear) is
    removed."""
    gc = GripController(robot, task, GripParams(noise_sigmas=0.0))
    out = _static_loop(gc, robot, 400, w_sq=-21.0, w_sh=18.0)
    last = out[-1]
    F_des = 1.5 * robot.load_mass * robot.g / (2 * robot.mu)
    assert last.squeeze_des == pytest.approx(F_des, rel=1e-15)
    # measured squeeze (of the previous command) reaches F_des, shear reaches 0
    assert last.squeeze == pytest.approx(F_des, abs=1e-6)
    assert abs(last.shear) < 1e-6
    assert last.squeeze_cmd == pytest.approx(F_des + 21.0, abs=1e-6)


def test_noise_allowance_estimates_the_fluctuation(robot, task):
    gc = GripController(robot, task, GripParams(noise_sigmas=5.0))
    out = _static_loop(gc, robot, 4000, w_sq=-5.0, w_sh=3.0, noise=2.0, seed=3)
    # squeeze and shear carry white noise of 2 N: F1, F2, Fs1y, Fs2y each fluctuate by sigma 2 N
    assert out[-1].sigma_normal == pytest.approx(2.0, rel=0.15)
    assert out[-1].sigma_tangential == pytest.approx(2.0, rel=0.15)
    M, g, mu = robot.load_mass, robot.g, robot.mu
    expect = math.hypot(5 * out[-1].sigma_tangential, 0.5 * M * g) / mu + 5 * out[-1].sigma_normal
    assert out[-1].squeeze_des == pytest.approx(expect, rel=1e-12)
    # and without noise the target is s F_req exactly
    gc0 = GripController(robot, task, GripParams(noise_sigmas=5.0))
    out0 = _static_loop(gc0, robot, 100, w_sq=-5.0, w_sh=3.0)
    assert out0[-1].squeeze_des == pytest.approx(1.5 * M * g / (2 * mu), rel=1e-12)


def test_sensor_frame_rotation():
    # tip 1's link 2 along +y (theta = pi/2): a sensor-frame x force is a world y force
    q = np.array([0.0, math.pi / 2, math.pi, 0.0])
    w = sensor_to_world(np.array([[1.0, 0.0, 5.0], [0.0, 2.0, 5.0]]), q)
    assert np.allclose(w, [[0.0, 1.0], [0.0, -2.0]], atol=1e-15)


def test_params_file_section_and_bad_values(tmp_path):
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_msgs_util.params import ParamError

    assert GripParams.from_files(default_param_files()) == GripParams.default()
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "grip_controller:\n  ros__parameters:\n"
        "    output_term_centers: [-1.0, -0.9, 0.1, 0.0, 0.1, 0.9, 1.0]\n"
    )
    with pytest.raises(ParamError, match="bad.yaml.*output_term_centers"):
        GripParams.from_files(default_param_files() + [bad])
    bad.write_text("grip_controller:\n  ros__parameters:\n    squeeze_safety_factor: 0.5\n")
    with pytest.raises(ParamError, match="squeeze_safety_factor"):
        GripParams.from_files(default_param_files() + [bad])


def test_sensor_frame_is_the_plant_sensors():
    """The grip controller turns the tip sensors' readings with the frames the plant's simulated
    sensors use (dualarm_sim.sensing): the same world forces for random readings and angles."""
    from dualarm_sim.sensing import sensor_to_world as plant_sensor_to_world

    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 4)
        w = rng.normal(size=(2, 6))
        ours = sensor_to_world(w, q)
        for i in (0, 1):
            theirs = plant_sensor_to_world(w[i], q[2 * i : 2 * i + 2])
            assert np.allclose(ours[i], theirs[0:2], rtol=0, atol=1e-12)


def _held_q(robot, task):
    return held_plant(robot, task).state.q


@pytest.mark.parametrize("kappa", [1.0, 0.5])
def test_command_decoupling_takes_out_kappa_times_the_commands_internal_wrench(robot, task, kappa):
    """Joint commands that are themselves an internal pair (F0, S0) at rest: the command takes
    kappa (F0, S0) out, before any PI correction (first sample: the PIs start from zero)."""
    q = _held_q(robot, task)
    F0, S0 = 12.0, -7.5
    u = internal_torques(robot, q, F0, S0)
    gc = GripController(robot, task, GripParams(noise_sigmas=0.0, decoupling_gain=kappa))
    k = gc.k_grasp
    F_des = 1.5 * robot.load_mass * robot.g / (2 * robot.mu)
    phi = np.array([[F_des, 0.0], [-F_des, 0.0]])  # sensed: squeeze at its target, no shear
    o = gc.step(k, q, (0.0, 0.0), phi, np.zeros(4), u)
    assert o.squeeze_ff == pytest.approx(-kappa * F0, abs=1e-9)
    assert o.shear_ff == pytest.approx(-kappa * S0, abs=1e-9)
    assert o.squeeze_cmd == pytest.approx(F_des - kappa * F0, abs=1e-9)
    assert o.shear_cmd == pytest.approx(-kappa * S0, abs=1e-9)
    with pytest.raises(ValueError, match="command decoupling needs"):
        gc.step(k + 1, q, (0.0, 0.0), phi)


def test_without_command_decoupling_the_commands_are_not_read(robot, task):
    q = _held_q(robot, task)
    gc = GripController(robot, task, GripParams(noise_sigmas=0.0))
    phi = np.array([[20.0, 1.0], [-20.0, -1.0]])
    a = gc.step(gc.k_grasp, q, (0.0, 0.0), phi)
    gc.reset()
    b = gc.step(gc.k_grasp, q, (0.0, 0.0), phi, np.ones(4), np.full(4, 50.0))
    assert np.array_equal(a.tau, b.tau) and a[1:] == b[1:]
    assert a.squeeze_ff == 0.0 and a.shear_ff == 0.0


@pytest.mark.parametrize("ramp_s", [0.005, 0.0])
def test_pregrasp_squeeze_target_ramps_up_from_zero(robot, task, ramp_s):
    """From the pre-grasp engagement on, F_des rises by F_des / n per sample over n =
    pregrasp_ramp_s / dt samples (a single 77 N m torque step on MuJoCo without it); 0: it
    jumps."""
    gc = GripController(robot, task, GripParams(noise_sigmas=0.0, pregrasp_ramp=ramp_s))
    q = np.array([0.3, 2.0, 2.8, -2.0])
    touching = np.array([[10.0, 0.0], [-10.0, 0.0]])
    k = gc.k_grasp - 100
    while gc.k_engaged is None:
        o = gc.step(k, q, (0.0, 0.0), touching)
        k += 1
    des = [o.squeeze_des] + [
        gc.step(kk, q, (0.0, 0.0), touching).squeeze_des for kk in range(k, k + 15)
    ]
    full = 1.5 * required_squeeze(robot, gc.load_acc(gc.k_grasp))
    n = round(ramp_s / task.dt)
    expect = [full * min(1.0, (i + 1) / n) if n else full for i in range(len(des))]
    assert des == pytest.approx(expect, rel=1e-12)
