"""A batch of rational functions with the powers of s kept exact."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..polynomial import poly_add, poly_mul, vandermonde

__all__ = ["RationalBatch"]

# Draws per block in evaluate(): (2048 x ~25) complex arrays stay in L2/L3.
_BLOCK = 2048


@dataclass(frozen=True)
class RationalBatch:
    """``s**num_power * num(s) / (s**den_power * den(s))`` for a batch of draws.

    The factors ``s**k`` are structural (the acceleration output's ``s**2``,
    an integral action's ``1 / s``) and are tracked as integers, so cancelling
    them is exact: no numerical pole–zero cancellation ever happens.

    Parameters
    ----------
    numerator, denominator : ndarray, shape (n_draws, degree + 1)
        Coefficients, highest power first, of the parts without the ``s**k``.
    numerator_s_power, denominator_s_power : int
    """

    numerator: NDArray[np.float64]
    denominator: NDArray[np.float64]
    numerator_s_power: int = 0
    denominator_s_power: int = 0

    @property
    def n_draws(self) -> int:
        """Number of draws in the batch."""
        return max(self.numerator.shape[0], self.denominator.shape[0])

    def cancel_common_s(self) -> RationalBatch:
        """Remove the common factor ``s**min(num_power, den_power)`` exactly."""
        common = min(self.numerator_s_power, self.denominator_s_power)
        return RationalBatch(
            self.numerator,
            self.denominator,
            self.numerator_s_power - common,
            self.denominator_s_power - common,
        )

    def full_numerator(self) -> NDArray[np.float64]:
        """Numerator coefficients with the ``s**k`` factor multiplied in."""
        return _with_power(self.numerator, self.numerator_s_power)

    def full_denominator(self) -> NDArray[np.float64]:
        """Denominator coefficients with the ``s**k`` factor multiplied in."""
        return _with_power(self.denominator, self.denominator_s_power)

    def evaluate(self, s: NDArray, out: NDArray[np.complex128] | None = None) -> NDArray[np.complex128]:
        """Values at complex points ``s`` (shape (n_points,)): (n_draws, n_points).

        ``out``, a complex128 C-contiguous array of that shape, receives the
        values; a sampler that reuses it avoids the operating system's cost of
        handing out fresh memory for every batch.

        The common factor of s is cancelled first, so that points at s = 0
        (the 0 Hz line of an FFT grid) give the finite limit, not 0 / 0.
        The powers of s are folded into the Vandermonde matrices, and the
        batch is processed in blocks that stay in cache.
        """
        s = np.asarray(s, dtype=complex)
        reduced = self.cancel_common_s()
        v_num = vandermonde(s, self.numerator.shape[1], reduced.numerator_s_power)
        v_den = vandermonde(s, self.denominator.shape[1], reduced.denominator_s_power)
        n = self.n_draws
        num = np.broadcast_to(self.numerator, (n, self.numerator.shape[1]))
        den = np.broadcast_to(self.denominator, (n, self.denominator.shape[1]))
        if out is None:
            out = np.empty((n, s.size), dtype=complex)
        elif out.shape != (n, s.size) or out.dtype != np.complex128 or not out.flags.c_contiguous:
            raise HsiloopError(
                f"evaluate: out must be a C-contiguous complex128 array of shape {(n, s.size)}, "
                f"received {out.dtype} {out.shape}"
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            for start in range(0, n, _BLOCK):
                block = slice(start, start + _BLOCK)
                np.matmul(num[block], v_num, out=out[block])
                out[block] /= den[block] @ v_den
        return out

    def evaluate_rows(self, s: NDArray) -> NDArray[np.complex128]:
        """Values at points of each draw's own, ``s`` of shape (n_draws, n_points) (Horner's rule).

        For a hit whose frequencies or damping drift: every draw is evaluated
        where its own drift puts the hit's lines.
        """
        s = np.asarray(s, dtype=complex)
        reduced = self.cancel_common_s()
        n = self.n_draws
        if s.ndim != 2 or s.shape[0] != n:
            raise HsiloopError(f"evaluate_rows: expected s of shape ({n}, n_points), received {s.shape}")

        def horner(coefficients: NDArray) -> NDArray:
            c = np.broadcast_to(coefficients, (n, coefficients.shape[1]))
            out = np.broadcast_to(c[:, :1], s.shape).astype(complex)
            for k in range(1, c.shape[1]):
                out = out * s + c[:, k : k + 1]
            return out

        with np.errstate(divide="ignore", invalid="ignore"):
            return (
                s**reduced.numerator_s_power
                * horner(reduced.numerator)
                / (s**reduced.denominator_s_power * horner(reduced.denominator))
            )

    def __mul__(self, other: RationalBatch) -> RationalBatch:
        return RationalBatch(
            poly_mul(self.numerator, other.numerator),
            poly_mul(self.denominator, other.denominator),
            self.numerator_s_power + other.numerator_s_power,
            self.denominator_s_power + other.denominator_s_power,
        )


def _with_power(coefficients: NDArray, power: int) -> NDArray:
    if power == 0:
        return coefficients
    pad = np.zeros((coefficients.shape[0], power), dtype=coefficients.dtype)
    return np.concatenate([coefficients, pad], axis=1)


def add_shifted(a: NDArray, a_power: int, b: NDArray, b_power: int) -> tuple[NDArray, int]:
    """``s**a_power a(s) + s**b_power b(s)`` as ``s**p c(s)`` with p the smaller power."""
    low = min(a_power, b_power)
    return poly_add(_with_power(a, a_power - low), _with_power(b, b_power - low)), low
