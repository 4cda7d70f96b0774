"""Structure models G(s): acceleration at the measured point per unit force (accelerance)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError
from ..polynomial import poly_from_quadratics
from .base import Parameter, Structure
from .rational import RationalBatch

__all__ = ["MDOF", "SDOF", "PolesZeros"]


class SDOF(Structure):
    """Single-degree-of-freedom structure, thesis eq. 2.2 (the "CKM" model).

    G(s) = s**2 / (m s**2 + c s + k)

    Parameters
    ----------
    m : float, optional
        Modal mass [kg].
    c : float, optional
        Viscous damping coefficient [N s/m].
    k : float, optional
        Stiffness [N/m].

    Examples
    --------
    >>> SDOF(m=350.8, c=28.9, k=383e3).modes().natural_frequency_hz.round(2)
    array([5.26])
    """

    kind = "SDOF"

    def __init__(self, m: float | None = None, c: float | None = None, k: float | None = None) -> None:
        super().__init__(
            (
                Parameter("m", "kg", "modal mass", "positive"),
                Parameter("c", "N s/m", "viscous damping coefficient", "nonnegative"),
                Parameter("k", "N/m", "stiffness", "positive"),
            ),
            {"m": m, "c": c, "k": k},
        )

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        return RationalBatch(np.ones((theta.shape[0], 1)), theta[:, [0, 1, 2]], 2, 0)


class PolesZeros(Structure):
    """Poles-and-zeros structure, thesis eq. 2.3–2.4.

    G(s) = K s**2 prod_j (s**2 + 2 zeta_zj omega_zj s + omega_zj**2)
                 / prod_i (s**2 + 2 zeta_i omega_i s + omega_i**2)

    Each pole pair and each zero pair is given by a natural frequency [rad/s]
    and a damping ratio (eq. 2.4). With one zero pair fewer than pole pairs
    (the thesis' configuration B: two poles, one zero) G tends to K at high
    frequency, so K [1/kg] is the inverse of the mass the hammer sees there.

    Parameters are ordered as Table 2.1: omega1..omega_n, zeta1..zeta_n,
    omega_z1..omega_zm, zeta_z1..zeta_zm, K.

    Parameters
    ----------
    n_poles : int
        Number of complex-conjugate pole pairs (modes).
    n_zeros : int
        Number of complex-conjugate zero pairs.
    **values : float, optional
        Values by parameter name, e.g. ``omega1=21.8``.
    """

    kind = "PolesZeros"

    def __init__(self, n_poles: int = 2, n_zeros: int = 1, **values: float) -> None:
        if not (isinstance(n_poles, int) and n_poles >= 1):
            raise HsiloopError(f"PolesZeros: n_poles must be an integer >= 1, received {n_poles!r}")
        if not (isinstance(n_zeros, int) and 0 <= n_zeros):
            raise HsiloopError(f"PolesZeros: n_zeros must be an integer >= 0, received {n_zeros!r}")
        params = (
            [
                Parameter(f"omega{i + 1}", "rad/s", f"natural frequency of pole pair {i + 1}", "positive")
                for i in range(n_poles)
            ]
            + [
                Parameter(f"zeta{i + 1}", "-", f"damping ratio of pole pair {i + 1}", "nonnegative")
                for i in range(n_poles)
            ]
            + [
                Parameter(f"omega_z{j + 1}", "rad/s", f"natural frequency of zero pair {j + 1}", "positive")
                for j in range(n_zeros)
            ]
            + [Parameter(f"zeta_z{j + 1}", "-", f"damping ratio of zero pair {j + 1}", "real") for j in range(n_zeros)]
            + [Parameter("K", "1/kg", "gain", "nonzero")]
        )
        names = {p.name for p in params}
        unknown = sorted(set(values) - names)
        if unknown:
            raise HsiloopError(
                f"PolesZeros: unknown parameter(s) {', '.join(unknown)}; expected {', '.join(p.name for p in params)}"
            )
        self.n_poles, self.n_zeros = n_poles, n_zeros
        super().__init__(tuple(params), {p.name: values.get(p.name) for p in params})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        n, m = self.n_poles, self.n_zeros
        den = poly_from_quadratics(theta[:, :n], theta[:, n : 2 * n])
        num = poly_from_quadratics(theta[:, 2 * n : 2 * n + m], theta[:, 2 * n + m : 2 * n + 2 * m])
        return RationalBatch(num * theta[:, -1:], den, 2, 0)


class MDOF(Structure):
    """Multi-degree-of-freedom structure from mass, damping and stiffness matrices.

    G(s) = s**2 [ (M s**2 + C s + K)^-1 ]_{output, input}

    The numerator (a cofactor) and denominator (a determinant) are exact
    polynomials of degree <= 2 n_dof; their coefficients are recovered by
    evaluating the determinants on a circle of radius ~ the system's
    characteristic frequency and inverting the discrete Fourier transform,
    which is exact for polynomials and well conditioned. Intended for the few
    degrees of freedom of a lumped laboratory model; the matrices are fixed
    (the model has no free parameters).

    Parameters
    ----------
    mass, damping, stiffness : array_like, shape (n_dof, n_dof)
        M [kg], C [N s/m], K [N/m].
    input_dof : int
        Degree of freedom where the force acts.
    output_dof : int
        Degree of freedom whose acceleration is measured.
    """

    kind = "MDOF"

    def __init__(
        self,
        mass: ArrayLike,
        damping: ArrayLike,
        stiffness: ArrayLike,
        input_dof: int = 0,
        output_dof: int = 0,
    ) -> None:
        mats = {}
        for label, value in (("mass", mass), ("damping", damping), ("stiffness", stiffness)):
            a = np.asarray(value, dtype=float)
            if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
                raise HsiloopError(f"MDOF: the {label} matrix must be square, received shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise HsiloopError(f"MDOF: the {label} matrix must be finite, received non-finite entries")
            mats[label] = a
        n_dof = mats["mass"].shape[0]
        for label, a in mats.items():
            if a.shape != (n_dof, n_dof):
                raise HsiloopError(
                    f"MDOF: the {label} matrix must be {n_dof}x{n_dof} like the mass matrix, received {a.shape}"
                )
        if np.linalg.cond(mats["mass"]) > 1e12:
            raise HsiloopError("MDOF: the mass matrix must be non-singular, received a singular matrix")
        for label, dof in (("input_dof", input_dof), ("output_dof", output_dof)):
            if not (isinstance(dof, (int, np.integer)) and 0 <= dof < n_dof):
                raise HsiloopError(f"MDOF: {label} must be an integer in 0..{n_dof - 1}, received {dof!r}")
        self.mass, self.damping, self.stiffness = mats["mass"], mats["damping"], mats["stiffness"]
        self.input_dof, self.output_dof = int(input_dof), int(output_dof)
        super().__init__((), {})
        self._values = np.zeros(0)
        self._num, self._den = self._coefficients()

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom."""
        return self.mass.shape[0]

    def dynamic_stiffness(self, s: ArrayLike) -> NDArray[np.complex128]:
        """M s**2 + C s + K at each point of ``s``: shape (n_points, n_dof, n_dof)."""
        s = np.asarray(s, dtype=complex)[:, None, None]
        return self.mass * s**2 + self.damping * s + self.stiffness

    def _coefficients(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = self.n_dof
        n_points = 2 * n + 1
        radius = np.sqrt(max(np.trace(self.stiffness), 1e-300) / np.trace(self.mass))
        s = radius * np.exp(2j * np.pi * np.arange(n_points) / n_points)
        z = self.dynamic_stiffness(s)
        keep_rows = [i for i in range(n) if i != self.input_dof]
        keep_cols = [j for j in range(n) if j != self.output_dof]
        # x_out / f_in = adj(Z)[out, in] / det Z; adj(Z)[out, in] is the
        # (in, out) cofactor: remove row `in` and column `out`.
        minor = z[:, keep_rows][:, :, keep_cols]
        sign = (-1.0) ** (self.input_dof + self.output_dof)
        cof = sign * (np.linalg.det(minor) if n > 1 else np.ones(n_points))
        det = np.linalg.det(z)
        scale = radius ** np.arange(n_points)
        num_scaled = (np.fft.fft(cof) / n_points).real
        den_scaled = (np.fft.fft(det) / n_points).real
        # Coefficients that are zero in exact arithmetic come out at rounding
        # level relative to the largest scaled coefficient: make them zero.
        num_scaled[np.abs(num_scaled) < 1e-13 * np.max(np.abs(num_scaled))] = 0.0
        den_scaled[np.abs(den_scaled) < 1e-13 * np.max(np.abs(den_scaled))] = 0.0
        num_asc, den_asc = num_scaled / scale, den_scaled / scale
        # Exact degrees: det has degree 2n (leading det M), the cofactor 2n - 2.
        den = den_asc[: 2 * n + 1][::-1]
        num = num_asc[: max(2 * n - 1, 1)][::-1]
        return num[None, :], den[None, :]

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        n = theta.shape[0]
        return RationalBatch(
            np.broadcast_to(self._num, (n, self._num.shape[1])),
            np.broadcast_to(self._den, (n, self._den.shape[1])),
            2,
            0,
        )
