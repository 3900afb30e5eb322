"""Mamdani inference core: accuracy against an exact reference, the paper's rules, symmetry,
shape."""

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad

from dualarm_fuzzy_control.fuzzy import (
    DEFAULT_UNIVERSE_POINTS,
    INPUT_LABELS,
    OUTPUT_LABELS,
    RULE_TABLE,
    FuzzySystem,
)

# ---------------------------------------------------------------------------------------------
# Independent reference: the paper's Table 1 as printed (rows e_N, columns de_N) and the exact
# continuous centroid of the aggregated membership, integrated in closed form piece by piece.
PAPER_TABLE = """
NB NB NM NS Z
NB NM NS Z  PS
NM NS Z  PS PM
NS Z  PS PM PB
Z  PS PM PB PB
"""
OL = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"]
RULE = [[OL.index(x) for x in row.split()] for row in PAPER_TABLE.strip().splitlines()]
C_IN = [-1.0, -0.5, 0.0, 0.5, 1.0]
C_OUT = [-1.0 + 2.0 * k / 6.0 for k in range(7)]
S_IN, S_OUT = 0.2123, 0.1415


def gauss(x, c, s):
    return math.exp(-((x - c) ** 2) / (2.0 * s * s))


def ref_strengths(e, de):
    e, de = min(1.0, max(-1.0, e)), min(1.0, max(-1.0, de))
    W = [0.0] * 7
    for i in range(5):
        for j in range(5):
            k = RULE[i][j]
            W[k] = max(W[k], min(gauss(e, C_IN[i], S_IN), gauss(de, C_IN[j], S_IN)))
    return W


def ref_aggregated(W, y):
    return max(min(w, gauss(y, c, S_OUT)) for w, c in zip(W, C_OUT))


def ref_breakpoints(W):
    """Every point where two of {W_k, mu_l(y)} can cross: between them A(y) is one smooth piece."""
    bp = {-1.0, 1.0}
    for w in W:
        if 0.0 < w < 1.0:
            r = S_OUT * math.sqrt(-2.0 * math.log(w))
            for c in C_OUT:
                bp.update((c - r, c + r))
    for a, b in itertools.combinations(C_OUT, 2):  # equal sigmas cross at the midpoint
        bp.add(0.5 * (a + b))
    return sorted(x for x in bp if -1.0 <= x <= 1.0)


def exact_centroid(e, de):
    """Exact centroid over [-1, 1]: on each piece A is a constant W_k or a Gaussian mu_l (erf)."""
    W = ref_strengths(e, de)
    bp = ref_breakpoints(W)
    num = den = 0.0
    r2 = math.sqrt(2.0)
    for a, b in zip(bp[:-1], bp[1:]):
        if b <= a:
            continue
        m = 0.5 * (a + b)
        value, clipped, k = max(
            (min(w, gauss(m, c, S_OUT)), w <= gauss(m, c, S_OUT), k)
            for k, (w, c) in enumerate(zip(W, C_OUT))
        )
        if clipped:
            den += W[k] * (b - a)
            num += W[k] * (b * b - a * a) / 2.0
        else:
            c, s = C_OUT[k], S_OUT
            i0 = (
                s
                * math.sqrt(math.pi / 2.0)
                * (math.erf((b - c) / (s * r2)) - math.erf((a - c) / (s * r2)))
            )
            num += c * i0 + s * s * (gauss(a, c, s) - gauss(b, c, s))
            den += i0
    return num / den


@pytest.fixture(scope="module")
def fs():
    return FuzzySystem()


@pytest.fixture(scope="module")
def exact_grid():
    g = np.linspace(-1.0, 1.0, 61)  # includes the corners, the edges and the axes
    return g, np.array([[exact_centroid(a, b) for b in g] for a in g])


# ---------------------------------------------------------------------------------------------
def test_reference_matches_adaptive_quadrature():
    # the closed-form reference itself, against scipy.integrate.quad with the kinks as breakpoints
    for e, de in [
        (1.0, 1.0),
        (-1.0, 0.3),
        (0.37, -0.81),
        (0.0, 0.0),
        (0.25, 0.25),
        (1.0, -1.0),
        (0.9, 0.05),
        (0.745, 0.9),
        (-0.61, -0.13),
    ]:
        W = ref_strengths(e, de)
        pts = [p for p in ref_breakpoints(W) if -1.0 < p < 1.0]
        kw = dict(points=pts, limit=500, epsabs=1e-13, epsrel=1e-12)
        num = quad(lambda y: y * ref_aggregated(W, y), -1.0, 1.0, **kw)[0]
        den = quad(lambda y: ref_aggregated(W, y), -1.0, 1.0, **kw)[0]
        assert exact_centroid(e, de) == pytest.approx(num / den, abs=1e-9)


def test_default_resolution_within_1e3_of_exact_centroid(fs, exact_grid):
    g, exact = exact_grid
    assert fs.universe_points == DEFAULT_UNIVERSE_POINTS
    err = np.abs(fs.evaluate(g[:, None], g[None, :]) - exact)
    print(f"max |crisp - exact| over the square at N={fs.universe_points}: {err.max():.3e}")
    assert err.max() < 1e-3
    # corners and edges explicitly
    for i, j in [(0, 0), (0, -1), (-1, 0), (-1, -1), (0, 30), (30, 0), (-1, 30), (30, -1)]:
        assert err[i, j] < 1e-3
    # off-grid points too
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1.0, 1.0, size=(200, 2))
    crisp = fs.evaluate(pts[:, 0], pts[:, 1])
    ref = np.array([exact_centroid(a, b) for a, b in pts])
    assert np.max(np.abs(crisp - ref)) < 1e-3


def test_centroid_converges_second_order(exact_grid):
    # trapezoid weights: doubling the resolution cuts the error by ~4 (a plain sum would give ~2)
    g, exact = exact_grid
    errs = [
        np.abs(FuzzySystem(universe_points=n).evaluate(g[:, None], g[None, :]) - exact).max()
        for n in (101, 201, 401)
    ]
    assert errs[0] / errs[1] > 3.0 and errs[1] / errs[2] > 3.0
    # an end-point-biased rectangle sum at the default resolution is measurably worse at the corner
    y = np.linspace(-1.0, 1.0, DEFAULT_UNIVERSE_POINTS)
    W = ref_strengths(1.0, 1.0)
    A = np.array([ref_aggregated(W, v) for v in y])
    rect = float(np.sum(y * A) / np.sum(A))
    trap = float(FuzzySystem().evaluate(1.0, 1.0))
    ex = exact_centroid(1.0, 1.0)
    assert abs(trap - ex) < abs(rect - ex) / 5


def test_rule_table_is_papers_table_1(fs):
    assert fs.rules == RULE_TABLE
    assert [[OUTPUT_LABELS.index(x) for x in row] for row in fs.rules] == RULE
    # it depends on the sum of the term indices only
    for i, j in itertools.product(range(5), repeat=2):
        assert RULE[i][j] == min(6, max(0, i + j - 1))


def test_terms_default_geometry(fs):
    assert [t.label for t in fs.input_terms] == list(INPUT_LABELS)
    assert [t.label for t in fs.output_terms] == OL
    assert [t.center for t in fs.input_terms] == C_IN
    np.testing.assert_allclose([t.center for t in fs.output_terms], C_OUT, atol=1e-15)
    # neighbours cross at membership ~0.5 (MODEL-NOTES 7)
    assert gauss(0.25, 0.0, fs.input_terms[2].sigma) == pytest.approx(0.5, abs=1e-3)
    assert gauss(1 / 6, 0.0, fs.output_terms[3].sigma) == pytest.approx(0.5, abs=1e-3)


def nearest_term(u):
    return OL[int(np.argmin([abs(u - c) for c in C_OUT]))]


@pytest.mark.parametrize(
    "e, de, term, sign",
    [
        (1.0, 0.0, "PM", 1),  # case 1 (Eqs. 23, 26): e_N PB, de_N Z -> PM
        (0.0, -1.0, "NM", -1),  # case 2 (Eqs. 24, 27): e_N Z, de_N NB -> NM
        (0.0, 0.0, "Z", 0),  # case 3 (Eqs. 25, 28): e_N Z, de_N Z -> Z
    ],
)
def test_paper_sample_rules(fs, e, de, term, sign):
    u = float(fs.evaluate(e, de))
    assert nearest_term(u) == term
    assert np.sign(round(u, 12)) == sign
    W = fs.firing(e, de)
    assert OL[int(np.argmax(W))] == term and W.max() == pytest.approx(1.0)  # the rule fires fully
    assert fs.evaluate_scalar(e, de) == pytest.approx(u, abs=1e-14)
    if sign == 0:
        assert abs(u) < 1e-15
    else:  # the output is pulled from PM's centre toward the weaker neighbours, never past PS
        assert 1 / 3 < abs(u) < 2 / 3


def test_odd_symmetry_and_input_symmetry(fs):
    g = np.linspace(-1.4, 1.4, 57)
    U = fs.evaluate(g[:, None], g[None, :])
    np.testing.assert_allclose(U, -U[::-1, ::-1], atol=1e-13, rtol=0)  # u(-e, -de) = -u(e, de)
    np.testing.assert_allclose(U, U.T, atol=1e-13, rtol=0)  # Table 1 is symmetric
    assert np.all(np.abs(np.diag(U[:, ::-1])) < 1e-13)  # u(e, -e) = 0


def test_monotone_where_it_holds_and_the_corner_dip(fs):
    """Monotone non-decreasing in e for |de_N| <= 0.75 (and in de for |e_N| <= 0.75).

    Not over the whole square: near de_N = PB the rules (PS, PB) and (PB, PB) both conclude PB, and
    where e_N crosses from PS to PB (e_N ~ 0.75) the PB strength dips to ~0.5 and the centroid
    falls
    back by up to ~0.025. This is a property of min-max Mamdani inference with Table 1 and these
    Gaussians (the exact reference shows it too), not of the discretization.
    """
    g = np.linspace(-1.0, 1.0, 401)
    U = fs.evaluate(g[:, None], g[None, :])
    inner = np.abs(g) <= 0.75 + 1e-12
    assert np.all(np.diff(U[:, inner], axis=0) >= -1e-13)
    assert np.all(np.diff(U[inner, :], axis=1) >= -1e-13)
    # and along every line the surface never falls by more than 0.03 normalized units
    drop = np.max(np.maximum.accumulate(U, axis=0) - U)
    assert 0.015 < drop < 0.03
    # the dip is real: the exact centroid decreases from e_N = 0.63 to 0.745 at de_N = 0.9
    assert exact_centroid(0.745, 0.9) < exact_centroid(0.63, 0.9) - 0.02
    assert abs(float(fs.evaluate(0.745, 0.9)) - exact_centroid(0.745, 0.9)) < 1e-3


def test_saturation_outside_unit_square(fs):
    big = np.array([1.0, 1.5, 3.0, 1e6])
    np.testing.assert_array_equal(fs.evaluate(big, 0.0), fs.evaluate(1.0, 0.0) * np.ones(4))
    np.testing.assert_array_equal(fs.evaluate(-big, big), fs.evaluate(-1.0, 1.0) * np.ones(4))
    assert fs.evaluate_scalar(7.0, -9.0) == fs.evaluate_scalar(1.0, -1.0)
    u_max = float(fs.evaluate(1.0, 1.0))
    g = np.linspace(-5, 5, 41)
    U = fs.evaluate(g[:, None], g[None, :])
    assert np.all(np.abs(U) <= u_max + 1e-12) and u_max < 1.0
    assert u_max == pytest.approx(exact_centroid(1.0, 1.0), abs=1e-3)


def test_vectorized_shapes_and_agreement_with_scalar_path(fs):
    e = np.linspace(-1.2, 1.2, 3)[:, None]
    de = np.linspace(-1, 1, 4)
    out = fs.evaluate(e, de)
    assert out.shape == (3, 4)
    assert fs.evaluate(0.2, 0.1).shape == ()
    assert fs.evaluate(np.zeros((2, 3, 5)), 0.3).shape == (2, 3, 5)
    for i in range(3):
        for j in range(4):
            assert fs.evaluate_scalar(float(e[i, 0]), float(de[j])) == out[i, j]  # same bits
    # more points than one chunk; the batch size does not change a single bit
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.5, 1.5, size=(2, 9000))
    big = fs.evaluate(x[0], x[1])
    assert np.array_equal(big[::97], [fs.evaluate_scalar(a, b) for a, b in x[:, ::97].T])
    assert np.array_equal(big[:10], fs.evaluate(x[0, :10], x[1, :10]))
    assert np.array_equal(big[5000:5003], [float(fs.evaluate(a, b)) for a, b in x[:, 5000:5003].T])


def test_deterministic_bit_identical(fs):
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.2, 1.2, size=(2, 500))
    a = fs.evaluate(x[0], x[1])
    b = FuzzySystem().evaluate(x[0].copy(), x[1].copy())
    assert np.array_equal(a, b)
    s1 = [fs.evaluate_scalar(p, q) for p, q in x.T]
    s2 = [FuzzySystem().evaluate_scalar(p, q) for p, q in x.T[:50]]
    assert s1[:50] == s2 and s1 == [fs.evaluate_scalar(p, q) for p, q in x.T]


def test_nan_propagates(fs):
    assert math.isnan(fs.evaluate_scalar(math.nan, 0.0))
    out = fs.evaluate(np.array([0.1, np.nan]), 0.0)
    assert math.isnan(out[1]) and not math.isnan(out[0])


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match="input_centers"):
        FuzzySystem(input_centers=[-1, 0, 0.5, 0.5, 1])
    with pytest.raises(ValueError, match="output_sigmas"):
        FuzzySystem(output_sigmas=[0.1] * 6)
    with pytest.raises(ValueError, match="universe_points"):
        FuzzySystem(universe_points=2)
    with pytest.raises(ValueError, match="rules"):
        FuzzySystem(rules=[["NB"] * 5] * 4)
    with pytest.raises(ValueError, match="unknown output label"):
        FuzzySystem(rules=[["XX"] * 5] * 5)


def test_custom_geometry_matches_reference_when_equal():
    # explicit arrays equal to the defaults give the same system, bit for bit
    f = FuzzySystem(
        C_IN,
        [S_IN] * 5,
        [-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0],
        [S_OUT] * 7,
        DEFAULT_UNIVERSE_POINTS,
    )
    x = np.linspace(-1, 1, 9)
    assert np.array_equal(
        f.evaluate(x[:, None], x[None, :]), FuzzySystem().evaluate(x[:, None], x[None, :])
    )
