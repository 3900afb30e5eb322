"""The simulator's compiled kernels against independent references: numpy's own random generator
for the noise (every bit), the readable Python spring geometry for the elastic element."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_sim import kernels
from dualarm_sim.disturbances import DisturbanceGenerator, DisturbanceParams, noise_sample


def test_noise_is_numpys_default_rng_bit_for_bit():
    """SeedSequence + PCG64 + ziggurat re-implemented: the same doubles as
    ``default_rng([seed, k]).standard_normal(4)`` for small, large and edge seeds and steps
    (20,000 normals: the ziggurat's slow paths, ~1 % of draws, are among them)."""
    rng = np.random.default_rng(11)
    pairs = [(0, 0), (0, 1), (1, 0), (2**32 - 1, 2**32 - 1), (12345, 4000)]
    pairs += [(int(s), int(k)) for s, k in rng.integers(0, 2**32, size=(3000, 2))]
    pairs += [(s, k) for s in range(5) for k in range(400)]
    out = np.empty(4)
    bad = []
    for s, k in pairs:
        kernels.noise_into(s, k, 1.0, out)
        if not np.array_equal(out, np.random.default_rng([s, k]).standard_normal(4)):
            bad.append((s, k))
    assert not bad, bad[:5]


def test_noise_sample_falls_back_to_numpy_beyond_one_seed_word():
    for s in (2**32, 2**40 + 3):
        ref = 3.0 * np.random.default_rng([s, 5]).standard_normal(4)
        assert np.array_equal(noise_sample(s, 5, 3.0), ref)


@pytest.mark.parametrize("stiffness,onset", [(1000.0, 0.01), (3000.0, 0.0)])
def test_elastic_torque_equals_the_spring_geometry(stiffness, onset):
    robot, task = RobotParams.default(), TaskParams.default()
    d = DisturbanceParams.default()
    d = DisturbanceParams(**{**d.__dict__, "stiffness": stiffness, "onset": onset,
                             "noise_enabled": False})  # fmt: skip
    gen = DisturbanceGenerator(robot, task, d)
    q1s = 0.2 * np.sin(np.linspace(0.0, 6.0, 200))
    ref_l0 = None
    for k, q1 in enumerate(q1s):
        out = gen.step(k, np.array([q1, 0.0, 0.0, 0.0]), np.zeros(4))
        assert np.array_equal(out.noise, np.zeros(4))
        if not gen.active(k):
            assert out.elastic[0] == 0.0
            continue
        if ref_l0 is None:
            ref_l0 = gen.attachment_distance(float(q1))
            assert gen.natural_length == pytest.approx(ref_l0, rel=0, abs=1e-15)
        ref = gen.spring(float(q1), ref_l0).torque
        assert out.elastic[0] == pytest.approx(ref, rel=1e-12, abs=1e-12)
        assert out.elastic[1:].tolist() == [0.0, 0.0, 0.0]
    assert ref_l0 is not None and not math.isnan(gen.natural_length)
