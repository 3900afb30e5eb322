"""Two-input, one-output Mamdani fuzzy system of the paper (Sect. 2, Table 1, Fig. 5).

Inputs e_N and de_N (normalized error and error rate) have five Gaussian terms NB NS Z PS PB; the
output u_N (or Delta u_N for the PI part) has seven, NB NM NS Z PS PM PB. All universes are [-1,
1].
Inference is the common Mamdani set: AND = min, implication = min, aggregation = max, centroid
defuzzification on a discretized output universe of ``universe_points`` equally spaced points.

The centroid integrals are computed with trapezoid weights: a plain sum over the points weights the
two end points of the universe twice as much as the trapezoid rule does and biases the centroid by
O(1/N) toward the ends; the trapezoid rule is O(1/N^2) even though the aggregated membership has
kinks. At the default resolution the crisp output is within 1e-3 of the exact continuous centroid
over the whole input square (``tests/fuzzy_control/test_fuzzy.py`` checks it against a closed-form
reference).

Evaluation is compiled (``kernels.py``, numba): :meth:`FuzzySystem.evaluate_scalar` takes two
floats, for the per-sample controller; :meth:`FuzzySystem.evaluate` takes arrays of any
broadcastable shapes (a whole grid, all joints) and runs the same scalar kernel on every point, so
a point gives the same bits whichever path and however many points are evaluated together. The
kernel clips the inputs, takes the Gaussian memberships with the C library's exp, the rule
strengths by min/max, one pass over the precomputed (7, N) output-membership table, and the two
centroid sums in numpy's pairwise order. :meth:`FuzzySystem.firing` and
:meth:`FuzzySystem.aggregated` are the same inference in numpy, for inspection and plots; tests
check the kernel against them (``tests/fuzzy_control/test_fuzzy.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from dualarm_msgs_util.lazy import lazy_module

# numba's import (and scipy's, through it) only when a kernel is first called: a process that only
# reads this module's parameters (the orchestrator) does without them.
kernels = lazy_module("dualarm_fuzzy_control.kernels", globals(), "kernels")

#: Labels of the five input terms (e_N and de_N), in order of their centres.
INPUT_LABELS = ("NB", "NS", "Z", "PS", "PB")
#: Labels of the seven output terms (u_N and Delta u_N), in order of their centres.
OUTPUT_LABELS = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")

# : Table 1 of the paper: ``RULE_TABLE[i][j]`` is the output term when e_N is ``INPUT_LABELS[i]``
# and
#: de_N is ``INPUT_LABELS[j]``. It depends on i + j only (so the surface is odd-symmetric).
RULE_TABLE = (
    ("NB", "NB", "NM", "NS", "Z"),  # e_N = NB
    ("NB", "NM", "NS", "Z", "PS"),  # e_N = NS
    ("NM", "NS", "Z", "PS", "PM"),  # e_N = Z
    ("NS", "Z", "PS", "PM", "PB"),  # e_N = PS
    ("Z", "PS", "PM", "PB", "PB"),  # e_N = PB
)

#: Universe of discourse of every variable (normalized units).
UNIVERSE = (-1.0, 1.0)


def _crossing_sigma(spacing: float) -> float:
    """Sigma of equal Gaussians ``spacing`` apart that cross at membership 0.5."""
    return spacing / (2.0 * math.sqrt(2.0 * math.log(2.0)))


#: Default geometry (MODEL-NOTES section 7; the paper gives no widths): equally spaced centres,
# : neighbours crossing at 0.5. sigma = spacing / (2 sqrt(2 ln 2)) = 0.21233 (inputs), 0.14155
# (output),
#: rounded to the 4 digits the notes and ``params/controllers.yaml`` use.
DEFAULT_INPUT_CENTERS = (-1.0, -0.5, 0.0, 0.5, 1.0)
DEFAULT_OUTPUT_CENTERS = (-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
DEFAULT_INPUT_SIGMA = 0.2123
DEFAULT_OUTPUT_SIGMA = 0.1415
# : Default number of points of the discretized output universe (max centroid error ~1e-4, see
# module doc).
DEFAULT_UNIVERSE_POINTS = 201


@dataclass(frozen=True)
class Term:
    """One Gaussian term: membership exp(-(x - center)^2 / (2 sigma^2)), normalized units."""

    label: str
    center: float
    sigma: float

    def membership(self, x):
        """Membership degree in [0, 1] at ``x`` (scalar or array)."""
        return np.exp(-((np.asarray(x, dtype=float) - self.center) ** 2) / (2.0 * self.sigma**2))


class FuzzySystem:
    """Mamdani system F(e_N, de_N) -> u_N with Gaussian terms and the rule table of the paper.

    Parameters
    ----------
    input_centers, input_sigmas : sequence of 5 floats
        Centres (increasing, in [-1, 1]) and widths (> 0) of NB NS Z PS PB, shared by e_N and de_N
        (the paper's Fig. 5a uses one set for both inputs).
    output_centers, output_sigmas : sequence of 7 floats
        Centres and widths of NB NM NS Z PS PM PB of the output (Fig. 5b).
    universe_points : int
        Resolution N >= 3 of the discretized output universe [-1, 1] used by the centroid.
    rules : 5 x 5 table of output labels, default :data:`RULE_TABLE` (rows e_N, columns de_N).

    A scalar sigma is accepted for ``input_sigmas`` / ``output_sigmas`` and used for every term.
    """

    def __init__(
        self,
        input_centers: Sequence[float] = DEFAULT_INPUT_CENTERS,
        input_sigmas: Sequence[float] | float = DEFAULT_INPUT_SIGMA,
        output_centers: Sequence[float] = DEFAULT_OUTPUT_CENTERS,
        output_sigmas: Sequence[float] | float = DEFAULT_OUTPUT_SIGMA,
        universe_points: int = DEFAULT_UNIVERSE_POINTS,
        rules: Sequence[Sequence[str]] = RULE_TABLE,
    ):
        ci, si = self._terms_arrays("input", input_centers, input_sigmas, len(INPUT_LABELS))
        co, so = self._terms_arrays("output", output_centers, output_sigmas, len(OUTPUT_LABELS))
        if (
            isinstance(universe_points, bool)
            or int(universe_points) != universe_points
            or universe_points < 3
        ):
            raise ValueError(f"universe_points = {universe_points!r}: must be an integer >= 3")
        n = int(universe_points)
        rules = tuple(tuple(row) for row in rules)
        if len(rules) != 5 or any(len(r) != 5 for r in rules):
            raise ValueError("rules must be a 5 x 5 table (rows e_N terms, columns de_N terms)")
        for row in rules:
            for lab in row:
                if lab not in OUTPUT_LABELS:
                    raise ValueError(
                        f"rules: unknown output label {lab!r}; "
                        f"expected one of {' '.join(OUTPUT_LABELS)}"
                    )

        self._ci, self._si, self._co, self._so = ci, si, co, so
        self._n = n
        self._rules = rules
        # rule_index[i, j] = output term index of rule (e term i, de term j)
        self._rule_index = np.array(
            [[OUTPUT_LABELS.index(lab) for lab in row] for row in rules], dtype=int
        )
        # For each output term k, the flat indices i*5 + j of the rules concluding it (aggregation
        # by max).
        self._rules_of = tuple(
            tuple(int(f) for f in np.flatnonzero(self._rule_index.ravel() == k))
            for k in range(len(OUTPUT_LABELS))
        )
        # Discretized output universe, trapezoid weights, and the precomputed output membership
        # table.
        lo, hi = UNIVERSE
        # y_i = -1 + 2 i/(n-1), written as (2i - (n-1))/(n-1) so the points are exactly
        # mirror-symmetric.
        assert (lo, hi) == (-1.0, 1.0)
        self._y = (2.0 * np.arange(n) - (n - 1)) / (n - 1)
        h = (hi - lo) / (n - 1)
        w = np.full(n, h)
        w[0] = w[-1] = 0.5 * h
        # First-moment weights y*w and zeroth-moment weights w. The moments are summed with numpy's
        # row-wise (pairwise) sum, not BLAS: a row's result then does not depend on how many rows
        # are
        # evaluated together, so any batching of the same inputs gives the same bits.
        self._wy = self._y * w
        self._w = w
        self._mu_out = np.exp(
            -((self._y[None, :] - co[:, None]) ** 2) / (2.0 * so[:, None] ** 2)
        )  # (7, N)
        self._buf = np.empty_like(self._mu_out)  # scratch of the scalar path (not thread-safe)
        # For the scalar path: both inputs' term parameters side by side, rule lists as Python
        # lists.
        self._ki = 1.0 / (2.0 * si * si)
        self._ci2 = np.concatenate([ci, ci])
        self._ki2 = np.concatenate([self._ki, self._ki])
        self._rules_py = [list(r) for r in self._rules_of]
        self._tables = kernels.fuzzy_tables(self)  # the compiled path's arrays
        kernels.fuzzy_eval(
            *self._tables, 0.0, 0.0
        )  # compiled or loaded now, not at a first sample

    @staticmethod
    def _terms_arrays(which, centers, sigmas, n):
        c = np.array(centers, dtype=float).reshape(-1)
        if c.size != n:
            raise ValueError(f"{which}_centers: expected {n} values, got {c.size}")
        s = np.array(sigmas, dtype=float).reshape(-1)
        if s.size == 1:
            s = np.full(n, float(s[0]))
        if s.size != n:
            raise ValueError(f"{which}_sigmas: expected {n} values (or one), got {s.size}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(s))):
            raise ValueError(f"{which} terms: centres and sigmas must be finite")
        if np.any(c < UNIVERSE[0]) or np.any(c > UNIVERSE[1]):
            raise ValueError(f"{which}_centers = {c.tolist()}: must lie in [-1, 1]")
        if np.any(np.diff(c) <= 0):
            raise ValueError(
                f"{which}_centers = {c.tolist()}: must be strictly increasing (NB ... PB)"
            )
        if np.any(s <= 0):
            raise ValueError(f"{which}_sigmas = {s.tolist()}: must be > 0")
        return c, s

    # ------------------------------------------------------------------ description
    @property
    def input_terms(self) -> tuple[Term, ...]:
        """The five input terms NB NS Z PS PB (shared by e_N and de_N)."""
        return tuple(
            Term(lab, float(c), float(s)) for lab, c, s in zip(INPUT_LABELS, self._ci, self._si)
        )

    @property
    def output_terms(self) -> tuple[Term, ...]:
        """The seven output terms NB NM NS Z PS PM PB."""
        return tuple(
            Term(lab, float(c), float(s)) for lab, c, s in zip(OUTPUT_LABELS, self._co, self._so)
        )

    @property
    def rules(self) -> tuple[tuple[str, ...], ...]:
        """Rule table: ``rules[i][j]`` = output label for e_N term i, de_N term j."""
        return self._rules

    @property
    def universe_points(self) -> int:
        return self._n

    @property
    def universe(self) -> np.ndarray:
        """The discretized output universe (N,), normalized units (a copy)."""
        return self._y.copy()

    # ------------------------------------------------------------------ inference, vectorized
    def _input_memberships(self, x: np.ndarray) -> np.ndarray:
        """(..., 5) membership degrees of already clipped inputs ``x`` (...)."""
        d = x[..., None] - self._ci
        return np.exp(-(d * d) * self._ki)  # same arithmetic as the scalar path

    def firing(self, e_n, de_n) -> np.ndarray:
        """Strength of each output term, (..., 7): max over its rules of min(mu_e, mu_de).

        Inputs are clipped to [-1, 1] first. Shapes broadcast.
        """
        e, de = np.broadcast_arrays(
            np.clip(np.asarray(e_n, float), *UNIVERSE), np.clip(np.asarray(de_n, float), *UNIVERSE)
        )
        me, md = self._input_memberships(e), self._input_memberships(de)
        w = np.minimum(me[..., :, None], md[..., None, :]).reshape(e.shape + (25,))
        return np.stack([w[..., list(idx)].max(axis=-1) for idx in self._rules_of], axis=-1)

    def aggregated(self, e_n, de_n) -> np.ndarray:
        """Aggregated output membership on the universe points, (..., N): max_k min(W_k,
        mu_k(y))."""
        W = self.firing(e_n, de_n)
        out = np.minimum(W[..., 0, None], self._mu_out[0])
        for k in range(1, self._mu_out.shape[0]):
            np.maximum(out, np.minimum(W[..., k, None], self._mu_out[k]), out=out)
        return out

    def evaluate(self, e_n, de_n) -> np.ndarray:
        """Crisp output u_N = centroid of the aggregated membership, of shape
        ``broadcast(e_n, de_n)``.

        ``e_n``, ``de_n``: normalized inputs (arrays of any broadcastable shapes; clipped to
        [-1, 1]).
        Returns a float ndarray (0-d for scalar inputs). NaN inputs give NaN. Every point goes
        through the compiled scalar path, so any batching gives the bits of
        :meth:`evaluate_scalar`.
        """
        e, de = np.broadcast_arrays(np.asarray(e_n, dtype=float), np.asarray(de_n, dtype=float))
        shape = e.shape
        e, de = np.ascontiguousarray(e.reshape(-1)), np.ascontiguousarray(de.reshape(-1))
        out = np.empty(e.size)
        kernels.fuzzy_eval_many(*self._tables, e, de, out)
        return out.reshape(shape)

    __call__ = evaluate

    # ------------------------------------------------------------------ inference, one point
    def evaluate_scalar(self, e_n: float, de_n: float) -> float:
        """Crisp output u_N for one pair of floats (the per-sample controller path); NaN in, NaN
        out. Compiled (``kernels.fuzzy_eval``, numba): the function the fused engine loop calls."""
        return kernels.fuzzy_eval(*self._tables, float(e_n), float(de_n))
