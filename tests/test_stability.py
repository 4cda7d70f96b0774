"""Routh–Hurwitz against Appendix A's closed forms and numpy's roots."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hsiloop import PD, PI, PID, SDOF, ClosedLoop, HsiloopError, Stability, routh_hurwitz, routh_hurwitz_batch
from hsiloop.stability import stability_from_roots

N_PARAMETER_SETS = 20_000


@pytest.mark.parametrize(
    "coefficients, verdict, n_rhp, n_axis",
    [
        ([1, 3, 3, 1], Stability.STABLE, 0, 0),  # (s + 1)^3
        ([1, -1], Stability.UNSTABLE, 1, 0),
        ([-2, -1], Stability.STABLE, 0, 0),  # negative leading coefficient
        ([1, 2, 1, 2], Stability.MARGINAL, 0, 2),  # (s + 2)(s^2 + 1): row of zeros
        ([1, 0, 2, 0, 1], Stability.MARGINAL, 0, 4),  # (s^2 + 1)^2: nested rows of zeros
        ([1, 2, 24, 48, -25, -50], Stability.UNSTABLE, 1, 2),  # Ogata: aux 2s^4 + 48s^2 - 50
        ([1, 2, 2, 4, 11, 10], Stability.UNSTABLE, 2, 0),  # Ogata: zero first-column entry
        ([1, 1, 0], Stability.MARGINAL, 0, 1),  # root at the origin
        ([1, 0, 0, 1], Stability.UNSTABLE, 2, 0),  # s^3 + 1: zero pivot, (s+1)(s^2-s+1)
        ([0, 0, 1, 5], Stability.STABLE, 0, 0),  # leading zeros are ignored
        ([3.0], Stability.STABLE, 0, 0),
    ],
)
def test_textbook_cases(coefficients, verdict, n_rhp, n_axis):
    result = routh_hurwitz(coefficients)
    assert (result.stability, result.n_right_half_plane, result.n_imaginary_axis) == (verdict, n_rhp, n_axis)
    roots = np.roots(coefficients)
    assert int(np.sum(roots.real > 1e-9)) == n_rhp
    assert routh_hurwitz_batch(np.asarray([coefficients], dtype=float))[0] == verdict


def test_bad_polynomials_raise():
    with pytest.raises(HsiloopError, match="zero polynomial"):
        routh_hurwitz([0.0, 0.0])
    with pytest.raises(HsiloopError, match="finite coefficients"):
        routh_hurwitz([1.0, np.nan])
    with pytest.raises(HsiloopError, match="2-D array"):
        routh_hurwitz_batch([1.0, 2.0])


def _draws(rng, n):
    # Structure from Table 4.2; controllers over a range where both verdicts
    # are common (Table 4.3's +-1e4 box is almost everywhere unstable for PD).
    return (
        rng.normal(350.9, 12.3, n),
        np.abs(rng.normal(28.9, 4.9, n)),
        rng.normal(383e3, 13e3, n),
        rng.uniform(-500, 500, n),
        rng.uniform(-0.05, 0.05, n),
        rng.uniform(-0.5, 0.5, n),
    )


def test_generic_test_agrees_with_appendix_a_pid():
    rng = np.random.default_rng(1)
    m, c, k, kp, td, ti = _draws(rng, N_PARAMETER_SETS)
    td = td / 10  # a large derivative time destabilises most draws

    # Appendix A states the conditions for a positive leading coefficient;
    # p(s) and -p(s) have the same roots, so they are applied to both.
    def a1(sign):
        a3, a2, a1_, a0 = sign * kp * td * ti, sign * (kp * ti + m * ti), sign * (kp + ti * c), sign * ti * k
        return (a3 > 0) & (a2 > 0) & (a1_ > 0) & (a0 > 0) & (a2 * a1_ > a3 * a0)

    expected = a1(1.0) | a1(-1.0)
    ours = ClosedLoop(SDOF(), [PID()]).is_stable(np.column_stack([m, c, k, kp, td, ti]))
    np.testing.assert_array_equal(ours, expected)
    assert 0.05 < expected.mean() < 0.95


def test_generic_test_agrees_with_appendix_a_pi():
    rng = np.random.default_rng(2)
    m, c, k, kp, _, ti = _draws(rng, N_PARAMETER_SETS)

    def a2(sign):
        return (sign * (kp + m) * ti > 0) & (sign * (kp + ti * c) > 0) & (sign * ti * k > 0)

    expected = a2(1.0) | a2(-1.0)
    ours = ClosedLoop(SDOF(), [PI()]).is_stable(np.column_stack([m, c, k, kp, ti]))
    np.testing.assert_array_equal(ours, expected)
    assert 0.05 < expected.mean() < 0.95
    # The negated-polynomial branch is exercised, not just present.
    assert np.any(a2(-1.0))


def test_generic_test_agrees_with_appendix_a_pd():
    rng = np.random.default_rng(3)
    m, c, k, kp, td, _ = _draws(rng, N_PARAMETER_SETS)
    td = td / 100  # PD is stable only for very small kp td

    # A.3's coefficients c and k are positive, so -p(s) never has all
    # positive coefficients: the conditions apply as printed.
    expected = (kp * td > 0) & (kp + m > 0) & ((kp + m) * c > kp * td * k)
    ours = ClosedLoop(SDOF(), [PD()]).is_stable(np.column_stack([m, c, k, kp, td]))
    np.testing.assert_array_equal(ours, expected)
    assert 0.05 < expected.mean() < 0.95


def test_batch_agrees_with_exact_single_path(rng):
    c = rng.normal(size=(3000, 6))
    c[::7, 2] = 0.0  # zero coefficients, some leading to zero pivots
    c[::11, -1] = 0.0  # roots at the origin
    batch = routh_hurwitz_batch(c)
    single = np.array([routh_hurwitz(row).stability for row in c])
    np.testing.assert_array_equal(batch, single)


def _hard_polynomials(rng, degree: int, n: int) -> np.ndarray:
    """Polynomials where rounding decides: roots near the axis, perturbed coefficients, zeros, inf and nan."""
    rows = []
    for _ in range(n):
        kind = rng.integers(6)
        if kind == 0 or degree == 0:
            c = rng.standard_normal(degree + 1) * 10 ** rng.uniform(-6, 6, degree + 1)
        elif kind == 1:  # conjugate pairs (and one real root) a little either side of the imaginary axis
            half = degree // 2
            re = -np.abs(rng.standard_normal(half)) * 10 ** rng.uniform(-12, 0, half) * rng.choice([1, 1, 1, -1], half)
            pairs = re + 1j * rng.standard_normal(half)
            real = -np.abs(rng.standard_normal(degree - 2 * half))
            c = np.real(np.poly(np.concatenate([pairs, np.conj(pairs), real])))
        elif kind == 2:
            c = rng.integers(-2, 3, degree + 1).astype(float)
        elif kind == 3:
            c = np.abs(rng.standard_normal(degree + 1))
            c[rng.integers(degree + 1)] = rng.choice([0.0, np.nan, np.inf, -np.inf, 1e300, 1e-300])
        elif kind == 5 and degree >= 2:  # a pair on the axis: a Routh row of zeros, in floats only nearly zero
            half = degree // 2 - 1
            pairs = -(10 ** rng.uniform(-1, 1, half)) + 1j * 10 ** rng.uniform(-1, 1, half)
            axis = [1j * 10 ** rng.uniform(-1, 1)]
            real = -(10 ** rng.uniform(-1, 1, degree - 2 * half - 2))
            c = np.real(np.poly(np.concatenate([pairs, np.conj(pairs), axis, np.conj(axis), real])))
        else:  # stable roots over six decades, one coefficient nudged by a few ulps or more
            half = degree // 2
            pairs = -(10 ** rng.uniform(-3, 3, half)) + 1j * 10 ** rng.uniform(-3, 3, half)
            real = -(10 ** rng.uniform(-3, 3, degree - 2 * half))
            c = np.real(np.poly(np.concatenate([pairs, np.conj(pairs), real])))
            c[rng.integers(degree + 1)] *= 1 + rng.choice([0.0, 1e-12, -1e-12, 1e-6])
        rows.append(c)
    return np.array(rows)


@pytest.mark.parametrize("degree", range(9))
def test_small_batches_take_the_row_path_with_the_array_paths_verdicts(rng, degree):
    from hsiloop.stability import SMALL_BATCH

    c = _hard_polynomials(rng, degree, 1500)
    with np.errstate(all="ignore"):
        array_path = routh_hurwitz_batch(c)  # more rows than SMALL_BATCH
    rows = np.concatenate([routh_hurwitz_batch(c[i : i + SMALL_BATCH]) for i in range(0, len(c), SMALL_BATCH)])
    np.testing.assert_array_equal(rows, array_path)
    single = routh_hurwitz_batch(c[:1])
    assert single.shape == (1,) and single.dtype == np.int8
    # Both verdicts occur, so the comparison cannot pass on one constant answer.
    assert degree == 0 or {0, 2} <= set(array_path.tolist())


_coefficient = st.one_of(
    st.integers(-5, 5).map(float),  # exact zeros and symmetric structures
    st.floats(-100, 100, allow_nan=False, allow_infinity=False, allow_subnormal=False),
)


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_coefficient, min_size=2, max_size=9).filter(lambda c: c[0] != 0))
def test_routh_agrees_with_numpy_roots(coefficients):
    c = np.asarray(coefficients)
    # Coefficients far below the others are noise to a root finder.
    if np.any((c != 0) & (np.abs(c) < 1e-6 * np.abs(c).max())):
        return
    roots = np.roots(c)
    if roots.size == 0:
        return
    largest = roots.real.max()
    # Multiple roots move by ~eps**(1/multiplicity) in a root finder.
    rounding = 1e-5 * max(1.0, np.abs(roots).max())
    verdict = routh_hurwitz(c).stability
    if abs(largest) > rounding:
        assert verdict == (Stability.UNSTABLE if largest > 0 else Stability.STABLE)
        assert stability_from_roots(roots) == verdict
    elif verdict == Stability.MARGINAL:
        assert abs(largest) <= rounding
    assert routh_hurwitz_batch(c[None, :])[0] == verdict
