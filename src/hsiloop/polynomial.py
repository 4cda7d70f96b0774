"""Batched real polynomials: arithmetic, evaluation and roots.

A batch of polynomials is a 2-D array ``c`` of shape ``(n_draws, degree + 1)``
with coefficients ordered from the highest power down (the numpy / scipy /
python-control convention). Every function here works on the whole batch at
once; loops run over the degree, never over the draws.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "as_batch",
    "poly_add",
    "poly_eval",
    "poly_from_quadratics",
    "poly_mul",
    "poly_roots",
    "poly_scale",
    "real_matmul",
    "vandermonde",
]


def as_batch(coefficients: ArrayLike, n_draws: int | None = None) -> NDArray[np.float64]:
    """Return coefficients as a float batch of shape ``(n_draws, degree + 1)``.

    A 1-D array is one polynomial shared by every draw.

    Parameters
    ----------
    coefficients : array_like, shape (degree + 1,) or (n_draws, degree + 1)
        Coefficients, highest power first.
    n_draws : int, optional
        Rows wanted; a single polynomial is repeated to this many.

    Returns
    -------
    ndarray, shape (n_draws, degree + 1)
    """
    c = np.asarray(coefficients, dtype=float)
    if c.ndim == 1:
        c = c[None, :]
    if n_draws is not None and c.shape[0] != n_draws:
        c = np.broadcast_to(c, (n_draws, c.shape[1]))
    return c


def poly_mul(a: NDArray, b: NDArray) -> NDArray:
    """Product of two batches of polynomials (row by row).

    Parameters
    ----------
    a, b : ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first; the degrees may differ.

    Returns
    -------
    ndarray, shape (n_draws, degree_a + degree_b + 1)
        The products' coefficients, highest power first.
    """
    if b.shape[1] == 1:
        return a * b
    if a.shape[1] == 1:
        return b * a
    n = max(a.shape[0], b.shape[0])
    out = np.zeros((n, a.shape[1] + b.shape[1] - 1), dtype=np.result_type(a, b))
    for j in range(b.shape[1]):
        out[:, j : j + a.shape[1]] += a * b[:, j : j + 1]
    return out


def poly_add(a: NDArray, b: NDArray) -> NDArray:
    """Sum of two batches of polynomials, aligned at the constant term.

    Parameters
    ----------
    a, b : ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first; the degrees may differ.

    Returns
    -------
    ndarray, shape (n_draws, degree + 1)
        The sum's coefficients, highest power first (one row per draw).
    """
    n = max(a.shape[0], b.shape[0])
    width = max(a.shape[1], b.shape[1])
    out = np.zeros((n, width), dtype=np.result_type(a, b))
    out[:, width - a.shape[1] :] += a
    out[:, width - b.shape[1] :] += b
    return out


def poly_scale(a: NDArray, factor: NDArray) -> NDArray:
    """Multiply each polynomial of a batch by the matching entry of ``factor``.

    Parameters
    ----------
    a : ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first.
    factor : ndarray, shape (n_draws,)
        One factor per row.

    Returns
    -------
    ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first (one row per draw).
    """
    return a * np.asarray(factor)[:, None]


def poly_eval(c: NDArray, s: NDArray) -> NDArray:
    """Evaluate a batch of polynomials at points ``s``.

    Parameters
    ----------
    c : ndarray, shape (n_draws, degree + 1)
    s : ndarray, shape (n_points,) or (n_draws, n_points)

    Returns
    -------
    ndarray, shape (n_draws, n_points)

    Notes
    -----
    For points shared by the batch this is one matrix product with the
    Vandermonde matrix of ``s`` (a single pass over the output, three times
    faster than Horner's rule in numpy); its rounding error is bounded by
    ``degree * eps * sum_k |c_k| |s|**k``, the same bound as Horner's.
    Per-draw points use Horner's rule.
    """
    s = np.asarray(s)
    if s.ndim == 1:
        return real_matmul(c, vandermonde(s, c.shape[1]))
    acc = np.empty(np.broadcast_shapes((c.shape[0], 1), s.shape), dtype=np.result_type(c, s))
    acc[...] = c[:, :1]
    for k in range(1, c.shape[1]):
        acc *= s
        acc += c[:, k : k + 1]
    return acc


def real_matmul(a: NDArray, b: NDArray, out: NDArray | None = None) -> NDArray:
    """``a @ b`` for real ``a`` and complex ``b``, as one real product on ``b``'s (real, imaginary) pairs.

    numpy's complex product first casts a real operand to complex and then
    multiplies the zeros too; reading ``b`` as interleaved real numbers
    (shape ``(k, 2 n)``) gives every real and imaginary part of the result
    from one real product, written in place as complex numbers. The same
    sums, so the same values to rounding; two to four times faster for the
    batches of polynomials here.

    Parameters
    ----------
    a : ndarray, shape (m, k)
    b : ndarray, shape (k, n)
    out : ndarray, complex128, C-contiguous, shape (m, n), optional

    Returns
    -------
    ndarray, shape (m, n)
        ``out`` if given. Other dtypes fall back to ``numpy.matmul``.
    """
    if a.dtype != np.float64 or b.dtype != np.complex128 or b.ndim != 2:
        return np.matmul(a, b, out=out)
    pairs = np.ascontiguousarray(b).view(np.float64)
    if out is None:
        return (a @ pairs).view(np.complex128)
    if not (out.dtype == np.complex128 and out.flags.c_contiguous):
        return np.matmul(a, b, out=out)
    np.matmul(a, pairs, out=out.view(np.float64))
    return out


def vandermonde(s: NDArray, width: int, s_power: int = 0) -> NDArray:
    """``V[k, j] = s_j ** (s_power + width - 1 - k)``: ``c @ V`` evaluates ``s**s_power c(s)``.

    Parameters
    ----------
    s : ndarray, shape (n_points,)
        Laplace points.
    width : int
        Number of coefficients (degree + 1) of the polynomials to evaluate.
    s_power : int
        Extra power of s multiplying every polynomial (a removed common factor).

    Returns
    -------
    ndarray, shape (width, n_points)
    """
    s = np.asarray(s)
    powers = s_power + np.arange(width - 1, -1, -1)
    return s[None, :] ** powers[:, None]


def poly_from_quadratics(omega: NDArray, zeta: NDArray) -> NDArray:
    """Product of ``s**2 + 2 zeta_i omega_i s + omega_i**2`` over the columns i.

    Parameters
    ----------
    omega, zeta : ndarray, shape (n_draws, n_factors)

    Returns
    -------
    ndarray, shape (n_draws, 2 n_factors + 1)
        The product's coefficients, highest power first (monic).
    """
    n = omega.shape[0]
    out = np.ones((n, 1))
    for i in range(omega.shape[1]):
        quad = np.stack([np.ones(n), 2.0 * zeta[:, i] * omega[:, i], omega[:, i] ** 2], axis=1)
        out = poly_mul(out, quad)
    return out


def poly_roots(c: NDArray) -> NDArray[np.complex128]:
    """Roots of each polynomial in a batch, by companion-matrix eigenvalues.

    Rows whose leading coefficients vanish have lower degree: their missing
    roots are returned as ``nan``, so the output is always
    ``(n_draws, degree)``.

    Parameters
    ----------
    c : ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first.

    Returns
    -------
    ndarray, complex, shape (n_draws, degree)
        The roots of each row, ``nan`` where the row's degree is lower.
    """
    c = np.asarray(c, dtype=float)
    n, width = c.shape
    degree = width - 1
    roots = np.full((n, degree), np.nan + 0j)
    # Trailing columns that are zero in every row are exact roots at s = 0.
    n_zero = 0
    while n_zero < degree and not np.any(c[:, width - 1 - n_zero]):
        n_zero += 1
    if n_zero:
        roots[:, degree - n_zero :] = 0.0
        c = c[:, : width - n_zero]
        width -= n_zero
        degree -= n_zero
    if degree == 0:
        return roots
    full = c[:, 0] != 0
    if np.any(full):
        cf = c[full]
        companion = np.zeros((cf.shape[0], degree, degree))
        companion[:, 0, :] = -cf[:, 1:] / cf[:, :1]
        if degree > 1:
            idx = np.arange(degree - 1)
            companion[:, idx + 1, idx] = 1.0
        roots[full, :degree] = np.linalg.eigvals(companion)
    for row in np.flatnonzero(~full):
        r = np.roots(c[row])  # rare: a degenerate draw with a lower degree
        roots[row, : r.size] = r
    return roots
