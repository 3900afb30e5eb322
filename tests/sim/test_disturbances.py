"""Disturbances: seeded torque noise and the elastic element of Eq. 7."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.param_files import params_dir
from dualarm_sim.disturbances import DISTURBANCE_SCHEMA, DisturbanceGenerator, DisturbanceParams

ROBOT = RobotParams.default()
TASK = TaskParams.default()
PARAMS = DisturbanceParams.default()
NOISE_ONLY = replace(PARAMS, elastic_enabled=False)
ELASTIC_ONLY = replace(PARAMS, noise_enabled=False)
ONSET_K = 2200  # 2.2 s at dt = 1 ms
Q = np.array([1.0, 1.8, 2.2, -1.9])


def test_params_file_matches_defaults_and_errors_name_file_key_value(tmp_path):
    p = DisturbanceParams.from_files([params_dir() / "disturbances.yaml"])
    assert p == PARAMS
    assert p.anchor == (1.35, 0.0)
    assert (p.noise_std, p.stiffness, p.onset, p.attachment) == (2.0, 1000.0, 2.2, 0.45)
    bad = tmp_path / "bad.yaml"
    bad.write_text("disturbance:\n  ros__parameters:\n    noise_std_N_m: 2\n")
    with pytest.raises(
        ParamError, match=r"bad.yaml: disturbance.noise_std_N_m = 2: 2 is an integer"
    ):
        DisturbanceParams.from_files([bad])
    assert DisturbanceParams.from_files([], overrides={"noise_seed": 7}).seed == 7
    assert len({s.name for s in DISTURBANCE_SCHEMA}) == len(DISTURBANCE_SCHEMA)


def test_noise_reproducible_by_seed_and_step_not_call_order():
    a = DisturbanceGenerator(ROBOT, TASK, NOISE_ONLY)
    b = DisturbanceGenerator(ROBOT, TASK, NOISE_ONLY)
    forward = [a.step(k, Q, np.zeros(4)).noise for k in range(50)]
    backward = [b.step(k, Q, np.zeros(4)).noise for k in reversed(range(50))][::-1]
    for x, y in zip(forward, backward):
        assert np.array_equal(x, y)
    assert np.array_equal(
        a.step(17, Q, np.zeros(4)).noise, forward[17]
    )  # repeat a step: same value
    other = DisturbanceGenerator(ROBOT, TASK, replace(NOISE_ONLY, seed=1))
    assert not np.array_equal(other.step(3, Q, np.zeros(4)).noise, forward[3])
    assert not np.array_equal(forward[3], forward[4])
    out = a.step(5, Q, np.zeros(4))
    assert np.array_equal(out.total, out.noise) and np.all(out.elastic == 0.0)


def test_noise_statistics():
    gen = DisturbanceGenerator(ROBOT, TASK, NOISE_ONLY)
    n = 10000
    x = np.array([gen.step(k, Q, np.zeros(4)).noise for k in range(n)])  # (n, 4)
    # std of the sample std ~ sigma / sqrt(2 n) = 0.014 per joint; allow 4 of them.
    np.testing.assert_allclose(x.std(axis=0), 2.0, atol=4 * 2.0 / math.sqrt(2 * n))
    # mean ~ N(0, sigma / sqrt(n) = 0.02)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=4 * 2.0 / math.sqrt(n))
    # independence between joints and between consecutive steps: |corr| ~ 1/sqrt(n) = 0.01
    c = np.corrcoef(x.T)
    assert np.max(np.abs(c - np.eye(4))) < 0.04
    for j in range(4):
        assert abs(np.corrcoef(x[1:, j], x[:-1, j])[0, 1]) < 0.04


def test_noise_switch_and_zero_std():
    for p in (
        replace(PARAMS, noise_enabled=False, elastic_enabled=False),
        replace(NOISE_ONLY, noise_std=0.0),
    ):
        out = DisturbanceGenerator(ROBOT, TASK, p).step(123, Q, np.zeros(4))
        assert np.all(out.total == 0.0)


def spring_energy(q1, L0, k=1000.0, c=0.45, anchor=(1.35, 0.0)):
    """Independent: V(q1) = k/2 max(|A - P|-L0, 0)^2, P = (0.45, 0) + c (cos q1, sin q1)."""
    px, py = 0.45 + c * math.cos(q1), c * math.sin(q1)
    x = math.hypot(anchor[0] - px, anchor[1] - py) - L0
    return 0.5 * k * max(x, 0.0) ** 2


def test_elastic_zero_before_and_at_onset_then_restoring():
    gen = DisturbanceGenerator(ROBOT, TASK, ELASTIC_ONLY)
    assert np.all(gen.step(ONSET_K - 1, Q, np.zeros(4)).total == 0.0)
    assert gen.natural_length is None
    q_on = Q.copy()
    out = gen.step(ONSET_K, q_on, np.zeros(4))  # 2200 * 0.001 != 2.2 exactly: still the onset step
    assert gen.onset_k == ONSET_K and np.all(out.elastic == 0.0)
    L0 = gen.natural_length
    assert L0 == pytest.approx(
        math.hypot(1.35 - 0.45 - 0.45 * math.cos(Q[0]), 0.45 * math.sin(Q[0])), rel=1e-14
    )
    h = 1e-6
    for dq1 in (0.05, 0.2, 0.4):
        q = q_on + [
            dq1,
            0.0,
            0.0,
            0.0,
        ]  # rotating link 1 away from the anchor stretches the spring
        tau = gen.step(ONSET_K + 100, q, np.zeros(4)).elastic
        assert np.all(tau[1:] == 0.0)  # only arm1_joint1
        dV = (spring_energy(q[0] + h, L0) - spring_energy(q[0] - h, L0)) / (2 * h)
        assert tau[0] == pytest.approx(-dV, rel=1e-6)  # generalized force = -dV/dq1
        assert tau[0] < 0.0  # restoring: pulls q1 back
    # slack (link 1 turned towards the anchor): tension only -> zero
    assert gen.step(ONSET_K + 200, q_on - [0.2, 0, 0, 0], np.zeros(4)).elastic[0] == 0.0
    # a linear spring (tension_only false) pushes when compressed, still -dV/dq1 of the two-sided
    # energy
    lin = DisturbanceGenerator(ROBOT, TASK, replace(ELASTIC_ONLY, tension_only=False))
    lin.step(ONSET_K, q_on, np.zeros(4))
    q1 = q_on[0] - 0.2

    def v2(a):
        px, py = 0.45 + 0.45 * math.cos(a), 0.45 * math.sin(a)
        return 0.5 * 1000.0 * (math.hypot(1.35 - px, py) - L0) ** 2

    tau = lin.step(ONSET_K + 200, [q1, 0, 0, 0], np.zeros(4)).elastic[0]
    assert tau == pytest.approx(-(v2(q1 + h) - v2(q1 - h)) / (2 * h), rel=1e-6) and tau > 0.0


def test_elastic_hand_cases_and_eq7_form():
    gen = DisturbanceGenerator(ROBOT, TASK, ELASTIC_ONLY)
    # q1 = pi/2: P = (0.45, 0.45), A - P = (0.9, -0.45); with L0 = 0.5 m the tension is 1000
    # (|A-P| - 0.5)
    s = gen.spring(math.pi / 2, 0.5)
    d = math.hypot(0.9, 0.45)
    T = 1000.0 * (d - 0.5)
    assert s.tension == pytest.approx(T, rel=1e-14)
    # torque = r x F, r = (0, 0.45): -0.45 * Fx, Fx = T * 0.9 / d
    assert s.torque == pytest.approx(-0.45 * T * 0.9 / d, rel=1e-12)
    # Eq. 7: T_e = -k x c sin(q1 + beta), beta = -(direction angle of A - P)
    beta = -math.atan2(-0.45, 0.9)
    assert s.torque == pytest.approx(
        -1000.0 * (d - 0.5) * 0.45 * math.sin(math.pi / 2 + beta), rel=1e-12
    )
    # q1 = 0: link 1 points at the anchor, the pull is along the link: no torque however stretched
    assert gen.spring(0.0, 0.1).torque == pytest.approx(0.0, abs=1e-12)


def test_reset_relatches_natural_length():
    gen = DisturbanceGenerator(ROBOT, TASK, ELASTIC_ONLY)
    gen.step(ONSET_K, Q, np.zeros(4))
    L0 = gen.natural_length
    gen.reset()
    assert gen.natural_length is None
    gen.step(ONSET_K + 5, Q + [0.3, 0, 0, 0], np.zeros(4))
    assert gen.natural_length != L0 and gen.onset_k == ONSET_K + 5
    off = DisturbanceGenerator(ROBOT, TASK, replace(ELASTIC_ONLY, elastic_enabled=False))
    off.step(ONSET_K, Q, np.zeros(4))
    assert np.all(off.step(ONSET_K + 300, Q + [0.3, 0, 0, 0], np.zeros(4)).total == 0.0)
