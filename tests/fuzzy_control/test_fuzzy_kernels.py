"""The fuzzy inference kernel against the numpy form of the same inference (firing strengths,
aggregated membership, numpy sums), and numpy's pairwise summation order reproduced exactly."""

from __future__ import annotations

import numpy as np

from dualarm_fuzzy_control import kernels
from dualarm_fuzzy_control.fuzzy import FuzzySystem


def test_pairwise_sum_is_numpys_sum_bit_for_bit():
    rng = np.random.default_rng(3)
    for n in list(range(1, 300)) + [1000, 1001, 4097, 10007]:
        for _ in range(5):
            a = rng.random(n) * rng.normal() * 1e3
            assert kernels.pairwise_sum(a, 0, n) == a.sum(), n


def test_kernel_equals_the_numpy_inference():
    """Centroid of ``aggregated()`` (numpy: np.exp, min/max, ndarray.sum) versus the compiled
    kernel (C library exp): equal to a few ulps over the input square and beyond its clip."""
    fs = FuzzySystem(universe_points=151)
    rng = np.random.default_rng(5)
    e, de = rng.uniform(-1.4, 1.4, 3000), rng.uniform(-1.4, 1.4, 3000)
    A = fs.aggregated(e, de)
    y = fs.universe
    w = np.full(len(y), y[1] - y[0])
    w[0] = w[-1] = 0.5 * w[0]
    ref = (A * (y * w)).sum(axis=-1) / (A * w).sum(axis=-1)
    got = fs.evaluate(e, de)
    assert np.max(np.abs(got - ref)) < 1e-13
    assert np.array_equal(got, [fs.evaluate_scalar(a, b) for a, b in zip(e, de)])
    assert np.isnan(fs.evaluate_scalar(np.nan, 0.2))
