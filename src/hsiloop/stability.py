"""Routh–Hurwitz stability test for real polynomials (thesis Appendix A).

Three paths give the same answer:

* :func:`routh_hurwitz` works on one polynomial in exact rational arithmetic
  (a float is an exact binary fraction), so a zero in the first column or a
  row of zeros is detected exactly, never guessed from rounding. A zero first
  entry in a non-zero row is handled by multiplying the polynomial by
  ``(s + a)``, which adds a left-half-plane root and leaves the verdict
  unchanged; a row of zeros by the derivative of the auxiliary polynomial, as
  in Ogata's *Modern Control Engineering*.
* :func:`routh_hurwitz_batch` builds the Routh table for a whole batch of
  polynomials in floating point and sends only the rows whose table suffers
  cancellation (a first-column entry that is zero to rounding) to the exact
  path. This is the path the prior's stability constraint uses.
* A batch of at most :data:`SMALL_BATCH` polynomials (a preliminary fit's
  one-point objective) takes the row-by-row path instead: the array path's
  operations in the same order on Python floats, so the same verdicts, without
  the array path's fixed cost per call. A doubtful table goes to the exact path.
"""

from __future__ import annotations

import enum
import itertools
import logging
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import HsiloopError

__all__ = [
    "RouthResult",
    "Stability",
    "routh_hurwitz",
    "routh_hurwitz_batch",
    "stability_from_roots",
]

logger = logging.getLogger(__name__)

# A first-column entry smaller than this fraction of the products it was
# computed from is indistinguishable from zero in double precision.
_CANCELLATION_TOL = 1e-10
#: Batches of at most this many polynomials take the row-by-row path (:func:`_one_row`): the array path's
#: fixed cost (about 200 us for a degree-6 table, whatever the batch) dominates a one-point objective's evaluation.
SMALL_BATCH = 8


class Stability(enum.IntEnum):
    """Verdict on the roots of a polynomial."""

    STABLE = 0
    """Every root has a negative real part."""
    MARGINAL = 1
    """No root in the right half-plane, at least one on the imaginary axis."""
    UNSTABLE = 2
    """At least one root with a positive real part."""


@dataclass(frozen=True)
class RouthResult:
    """Outcome of the Routh–Hurwitz test on one polynomial.

    Parameters
    ----------
    stability : Stability
    n_right_half_plane : int
        Number of roots with positive real part (sign changes in the first
        column).
    n_imaginary_axis : int
        Number of roots on the imaginary axis, the origin included.
    first_column : tuple of float
        The first column of the Routh table that decided the verdict.
    """

    stability: Stability
    n_right_half_plane: int
    n_imaginary_axis: int
    first_column: tuple[float, ...]


def _validated(coefficients: ArrayLike) -> NDArray[np.float64]:
    c = np.asarray(coefficients, dtype=float)
    if c.ndim != 1 or c.size == 0:
        raise HsiloopError(
            f"routh_hurwitz: expected a 1-D array of polynomial coefficients, received an array of shape {c.shape}"
        )
    if not np.all(np.isfinite(c)):
        raise HsiloopError(f"routh_hurwitz: expected finite coefficients, received {c.tolist()}")
    if not np.any(c != 0):
        raise HsiloopError("routh_hurwitz: the zero polynomial has no roots to classify")
    return c


def _sign_changes(column: list[Fraction]) -> int:
    signs = [x > 0 for x in column]
    return sum(a != b for a, b in itertools.pairwise(signs))


def _routh_table_exact(c: list[Fraction]) -> tuple[list[Fraction], int] | None:
    """First column and the imaginary-axis root count, or None on a zero pivot.

    ``c`` has a non-zero leading and constant coefficient.
    """
    degree = len(c) - 1
    width = degree // 2 + 1
    rows = [c[0::2] + [Fraction(0)] * (width - len(c[0::2])), c[1::2] + [Fraction(0)] * (width - len(c[1::2]))]
    column = [rows[0][0]]
    # Once a row of zeros appears, the rest of the table is the Routh table of
    # the auxiliary polynomial A(s); later rows of zeros are nested inside A,
    # so only the first one fixes the imaginary-axis count.
    aux_start: int | None = None
    aux_degree = 0
    for power in range(degree - 1, -1, -1):
        row = rows[-1]
        if all(x == 0 for x in row):
            # Row of zeros: the row above holds the auxiliary polynomial in
            # powers power+1, power-1, ...; replace by its derivative.
            above = rows[-2]
            order = power + 1
            if aux_start is None:
                aux_start, aux_degree = len(column) - 1, order
            row = [above[i] * (order - 2 * i) for i in range(width)]
            rows[-1] = row
        if row[0] == 0:
            return None
        column.append(row[0])
        if power == 0:
            break
        above = rows[-2]
        new = [
            (row[0] * above[i + 1] - above[0] * row[i + 1]) / row[0] if i + 1 < width else Fraction(0)
            for i in range(width)
        ]
        rows.append(new)
    n_axis = 0
    if aux_start is not None:
        # A(s) has mirror-image roots: as many in the left as in the right
        # half-plane, the rest on the imaginary axis.
        n_axis = aux_degree - 2 * _sign_changes(column[aux_start:])
    return column, n_axis


def routh_hurwitz(coefficients: ArrayLike) -> RouthResult:
    """Classify the roots of a real polynomial with the Routh–Hurwitz criterion.

    Parameters
    ----------
    coefficients : array_like
        Coefficients from the highest power down, e.g. ``[1, 2, 3]`` for
        ``s**2 + 2 s + 3``. Leading zeros are ignored.

    Returns
    -------
    RouthResult

    Raises
    ------
    HsiloopError
        If the coefficients are not finite or all zero.

    Examples
    --------
    >>> routh_hurwitz([1, 2, 1, 2]).stability   # (s + 2)(s**2 + 1)
    <Stability.MARGINAL: 1>
    """
    c = _validated(coefficients)
    exact = [Fraction(float(x)) for x in np.trim_zeros(c, "f")]
    n_origin = 0
    while exact[-1] == 0:
        exact.pop()
        n_origin += 1
    if exact[0] < 0:
        exact = [-x for x in exact]
    if len(exact) == 1:
        return _result(0, n_origin, (float(exact[0]),))
    base = exact
    for shift in (0, 1, 2, 3, 5, 7, 11, 13):
        if shift:
            # A zero pivot in a non-zero row: (s + a) p(s) has the same
            # right-half-plane and imaginary-axis roots and, for all but
            # finitely many a, no zero pivot.
            exact = [a + shift * b for a, b in zip(base + [Fraction(0)], [Fraction(0)] + base)]
        table = _routh_table_exact(exact)
        if table is not None:
            column, n_axis = table
            return _result(_sign_changes(column), n_axis + n_origin, tuple(float(x) for x in column))
    logger.warning("routh_hurwitz: no pivot-free Routh table; classifying by numerical roots")
    return _from_roots(np.roots(np.asarray([float(x) for x in base])), n_origin)


def _result(n_rhp: int, n_axis: int, column: tuple[float, ...]) -> RouthResult:
    if n_rhp > 0:
        verdict = Stability.UNSTABLE
    elif n_axis > 0:
        verdict = Stability.MARGINAL
    else:
        verdict = Stability.STABLE
    return RouthResult(verdict, n_rhp, n_axis, column)


def _from_roots(roots: NDArray, n_origin: int) -> RouthResult:
    scale = max(1.0, float(np.max(np.abs(roots)))) if roots.size else 1.0
    on_axis = np.abs(roots.real) <= 1e-9 * scale
    return _result(int(np.sum((roots.real > 0) & ~on_axis)), int(np.sum(on_axis)) + n_origin, ())


def stability_from_roots(roots: ArrayLike, rtol: float = 1e-9) -> Stability:
    """Classify roots directly (the cross-check of the Routh–Hurwitz verdict).

    A root whose real part is within ``rtol`` times the largest root modulus
    (at least 1) of zero counts as on the imaginary axis.

    Parameters
    ----------
    roots : array_like, complex
        The roots of one polynomial.
    rtol : float
        Relative tolerance for a root on the imaginary axis.

    Returns
    -------
    Stability
        STABLE with every root in the open left half-plane, MARGINAL with roots on the axis and none to its right, UNSTABLE otherwise.
    """
    r = np.asarray(roots, dtype=complex).ravel()
    if r.size == 0:
        return Stability.STABLE
    tol = rtol * max(1.0, float(np.max(np.abs(r))))
    if np.any(r.real > tol):
        return Stability.UNSTABLE
    if np.any(np.abs(r.real) <= tol):
        return Stability.MARGINAL
    return Stability.STABLE


def routh_hurwitz_batch(coefficients: ArrayLike) -> NDArray[np.int8]:
    """Routh–Hurwitz verdict for every polynomial of a batch.

    Parameters
    ----------
    coefficients : array_like, shape (n_polynomials, degree + 1)
        One polynomial per row, highest power first. Rows may have leading
        zeros (a lower degree).

    Returns
    -------
    ndarray of int8, shape (n_polynomials,)
        :class:`Stability` codes (0 stable, 1 marginal, 2 unstable). A row with
        non-finite coefficients, or all zero, is reported unstable: it cannot
        describe a stable system.
    """
    c = np.asarray(coefficients, dtype=float)
    if c.ndim != 2:
        raise HsiloopError(
            f"routh_hurwitz_batch: expected a 2-D array (n_polynomials, degree + 1), received shape {c.shape}"
        )
    n, width = c.shape
    if n <= SMALL_BATCH:
        return np.array([_one_row(row) for row in c.tolist()], dtype=np.int8).reshape(n)
    out = np.full(n, Stability.UNSTABLE, dtype=np.int8)
    finite = np.all(np.isfinite(c), axis=1) & np.any(c != 0, axis=1)
    regular = finite & (c[:, 0] != 0) & (c[:, -1] != 0)
    degree = width - 1
    if degree == 0:
        out[finite] = Stability.STABLE
        return out
    sign = np.where(c[:, 0] < 0, -1.0, 1.0)[:, None]
    cc = c * sign
    if degree <= 3:
        return _low_degree(c, cc, regular, finite, out)
    half = degree // 2 + 1
    upper = np.zeros((n, half))
    lower = np.zeros((n, half))
    upper[:, : (width + 1) // 2] = cc[:, 0::2]
    lower[:, : width // 2] = cc[:, 1::2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        changes = np.zeros(n, dtype=np.int64)
        doubtful = ~regular
        previous_positive = upper[:, 0] > 0
        for _ in range(degree):
            pivot = lower[:, 0]
            products = np.abs(pivot[:, None] * upper[:, 1:]) + np.abs(upper[:, :1] * lower[:, 1:])
            scale = np.max(np.abs(lower), axis=1)
            doubtful |= ~np.isfinite(pivot) | (np.abs(pivot) <= _CANCELLATION_TOL * scale)
            positive = pivot > 0
            changes += positive != previous_positive
            previous_positive = positive
            new = np.zeros_like(upper)
            if half > 1:
                new[:, :-1] = (pivot[:, None] * upper[:, 1:] - upper[:, :1] * lower[:, 1:]) / pivot[:, None]
                # Severe cancellation in the next pivot: its sign is rounding.
                doubtful |= (np.abs(new[:, 0]) <= _CANCELLATION_TOL * products[:, 0] / np.abs(pivot)) & (new[:, 0] != 0)
            upper, lower = lower, new
    decided = regular & ~doubtful
    out[decided] = np.where(changes[decided] > 0, Stability.UNSTABLE, Stability.STABLE)
    for row in np.flatnonzero(finite & ~decided):
        out[row] = routh_hurwitz(c[row]).stability
    return out


def _low_degree(c: NDArray, cc: NDArray, regular: NDArray, finite: NDArray, out: NDArray) -> NDArray[np.int8]:
    """Degrees 1–3 in closed form (the Routh conditions written out); ties go to the exact path."""
    positive = np.all(cc > 0, axis=1)
    if c.shape[1] == 4:
        a3, a2, a1, a0 = cc.T
        margin = a2 * a1 - a3 * a0
        scale = np.abs(a2 * a1) + np.abs(a3 * a0)
        clear = np.abs(margin) > _CANCELLATION_TOL * scale
        stable = positive & (margin > 0)
    else:
        clear = np.ones(c.shape[0], dtype=bool)
        stable = positive
    # A sign change among the coefficients decides "unstable" outright.
    has_negative = np.any(cc < 0, axis=1)
    decided = regular & ((positive & clear) | has_negative)
    out[decided] = np.where(stable[decided], Stability.STABLE, Stability.UNSTABLE)
    for row in np.flatnonzero(finite & ~decided):
        out[row] = routh_hurwitz(c[row]).stability
    return out


def _one_row(c: list[float]) -> int:
    """:func:`routh_hurwitz_batch`'s verdict for one row, in Python floats.

    The same operations in the same order as the array path (IEEE arithmetic is
    the same on Python floats and float64 arrays), so the same verdict; a
    doubtful table stops at once, since the array path then sends the row to
    the exact path too, whatever follows.
    """
    if not (all(math.isfinite(x) for x in c) and any(x != 0 for x in c)):
        return int(Stability.UNSTABLE)
    regular = c[0] != 0 and c[-1] != 0
    degree = len(c) - 1
    if degree == 0:
        return int(Stability.STABLE)
    if not regular:
        return _exact(c)
    sign = -1.0 if c[0] < 0 else 1.0
    cc = [x * sign for x in c]
    if degree <= 3:
        positive = all(x > 0 for x in cc)
        if degree == 3:
            a3, a2, a1, a0 = cc
            margin = a2 * a1 - a3 * a0
            clear = abs(margin) > _CANCELLATION_TOL * (abs(a2 * a1) + abs(a3 * a0))
            stable = positive and margin > 0
        else:
            clear, stable = True, positive
        if (positive and clear) or any(x < 0 for x in cc):
            return int(Stability.STABLE if stable else Stability.UNSTABLE)
        return _exact(c)
    half = degree // 2 + 1
    upper = cc[0::2] + [0.0] * (half - (len(c) + 1) // 2)
    lower = cc[1::2] + [0.0] * (half - len(c) // 2)
    changes = 0
    previous_positive = upper[0] > 0
    for _ in range(degree):
        pivot = lower[0]
        # np.max propagates nan (an overflowed table); Python's max would not.
        scale = math.nan if any(math.isnan(x) for x in lower) else max(abs(x) for x in lower)
        if not math.isfinite(pivot) or abs(pivot) <= _CANCELLATION_TOL * scale:
            return _exact(c)
        positive = pivot > 0
        changes += positive != previous_positive
        previous_positive = positive
        new = [0.0] * half
        if half > 1:
            for j in range(half - 1):
                new[j] = (pivot * upper[j + 1] - upper[0] * lower[j + 1]) / pivot
            product = abs(pivot * upper[1]) + abs(upper[0] * lower[1])
            if abs(new[0]) <= _CANCELLATION_TOL * product / abs(pivot) and new[0] != 0:
                return _exact(c)
        upper, lower = lower, new
    return int(Stability.UNSTABLE if changes > 0 else Stability.STABLE)


def _exact(c: list[float]) -> int:
    return int(routh_hurwitz(np.array(c)).stability)
