"""What every transfer-function model shares: named parameters, batches, evaluation."""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError
from ..polynomial import poly_roots
from ..stability import routh_hurwitz_batch
from .modal import ModalProperties, modal_properties
from .rational import RationalBatch

__all__ = ["EVALUATION_BLOCK", "Occupant", "Parameter", "Structure", "TransferModel"]

#: Draws composed and evaluated together; (2048 x ~25) complex blocks stay in cache.
EVALUATION_BLOCK = 2048

Constraint = Literal["positive", "nonnegative", "nonzero", "real"]

_CONSTRAINT_TEXT = {
    "positive": "a finite number > 0",
    "nonnegative": "a finite number >= 0",
    "nonzero": "a finite non-zero number",
    "real": "a finite number",
}


@dataclass(frozen=True)
class Parameter:
    """A named model parameter.

    Parameters
    ----------
    name : str
        Short name, unique within its model (``"m"``, ``"kp"``).
    unit : str
        SI unit (``"kg"``, ``"N s/m"``, ``"-"`` for dimensionless).
    description : str
    constraint : {"positive", "nonnegative", "nonzero", "real"}
        The values for which the model is defined.
    """

    name: str
    unit: str
    description: str
    constraint: Constraint = "real"

    def admits(self, values: NDArray) -> NDArray[np.bool_]:
        """Which of ``values`` satisfy the constraint (finite included)."""
        ok = np.isfinite(values)
        if self.constraint == "positive":
            ok &= values > 0
        elif self.constraint == "nonnegative":
            ok &= values >= 0
        elif self.constraint == "nonzero":
            ok &= values != 0
        return ok


class TransferModel(abc.ABC):
    """A linear model described by a rational transfer function of s.

    Subclasses declare their parameters and build a :class:`RationalBatch`
    from a batch of parameter vectors. A model may hold one set of parameter
    values (given to its constructor); every method then works with those by
    default, and with a batch ``theta`` of shape (n_draws, n_params) when one
    is passed.

    Parameters
    ----------
    parameters : tuple of Parameter
        The model's parameters, in the column order of ``theta`` (declared by the subclass).
    values : dict of str to float or None
        The stored parameter values by name: all given, or all None (a model without values, used with ``theta``).
    """

    #: Label used in messages and as the default prefix in a closed loop.
    kind: str = "model"

    def __init__(self, parameters: tuple[Parameter, ...], values: dict[str, float | None]) -> None:
        self._parameters = parameters
        given = {k: v for k, v in values.items() if v is not None}
        if given and len(given) != len(parameters):
            missing = [p.name for p in parameters if p.name not in given]
            raise HsiloopError(f"{self.kind}: give all parameter values or none; missing {', '.join(missing)}")
        self._values: NDArray[np.float64] | None = None
        if given:
            self._values = self.check_parameters(np.array([given[p.name] for p in parameters], dtype=float))

    # ------------------------------------------------------------------ names
    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The parameter specifications, in the column order of ``theta``."""
        return self._parameters

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names, in the column order of ``theta``."""
        return tuple(p.name for p in self._parameters)

    @property
    def units(self) -> dict[str, str]:
        """Unit of each parameter, by name."""
        return {p.name: p.unit for p in self._parameters}

    @property
    def n_params(self) -> int:
        """Number of parameters (columns of ``theta``)."""
        return len(self._parameters)

    @property
    def values(self) -> NDArray[np.float64] | None:
        """The stored parameter values, or None if the model was built without them."""
        return None if self._values is None else self._values.copy()

    # ------------------------------------------------------------- validation
    def check_parameters(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Validate a parameter vector or batch and return it as a float array.

        Raises
        ------
        HsiloopError
            On a wrong shape, a non-finite value or a value outside a
            parameter's constraint, naming the model, the parameter, what was
            expected and what was received.
        """
        try:
            arr = np.asarray(theta, dtype=float)
        except (TypeError, ValueError) as exc:
            raise HsiloopError(f"{self.kind}: parameters must be numbers, received {theta!r}") from exc
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n_params:
            raise HsiloopError(
                f"{self.kind}: expected {self.n_params} parameter column(s) "
                f"({', '.join(self.parameter_names) or 'none'}), received an array of shape {arr.shape}"
            )
        batch = np.atleast_2d(arr)
        for j, p in enumerate(self._parameters):
            bad = ~p.admits(batch[:, j])
            if np.any(bad):
                row = int(np.flatnonzero(bad)[0])
                where = f" (draw {row})" if arr.ndim == 2 else ""
                raise HsiloopError(
                    f"{self.kind}: parameter '{p.name}' [{p.unit}] must be "
                    f"{_CONSTRAINT_TEXT[p.constraint]}, received {float(batch[row, j])!r}{where}"
                )
        return arr

    def in_domain(self, theta: ArrayLike) -> NDArray[np.bool_]:
        """For a batch, which draws satisfy every parameter constraint (no error)."""
        batch = np.atleast_2d(np.asarray(theta, dtype=float))
        ok = np.ones(batch.shape[0], dtype=bool)
        for j, p in enumerate(self._parameters):
            ok &= p.admits(batch[:, j])
        return ok

    def _batch(self, theta: ArrayLike | None, check: bool) -> tuple[NDArray[np.float64], bool]:
        """A 2-D batch and whether the caller passed a single vector."""
        if theta is None:
            if self._values is None:
                raise HsiloopError(
                    f"{self.kind}: no parameter values stored; pass theta with columns "
                    f"({', '.join(self.parameter_names)})"
                )
            return self._values[None, :], True
        arr = self.check_parameters(theta) if check else np.asarray(theta, dtype=float)
        return np.atleast_2d(arr), arr.ndim == 1

    # -------------------------------------------------------------- the model
    @abc.abstractmethod
    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        """The transfer function for a validated batch (n_draws, n_params)."""

    def as_batch(self, theta: ArrayLike | None = None, *, check: bool = True) -> tuple[NDArray[np.float64], bool]:
        """``theta`` as a validated 2-D batch (n_draws, n_params), and whether a single vector was given."""
        return self._batch(theta, check)

    def rational(self, theta: ArrayLike | None = None, *, check: bool = True) -> RationalBatch:
        """Numerator and denominator coefficients for a batch of parameters.

        Parameters
        ----------
        theta : array_like, shape (n_params,) or (n_draws, n_params), optional
            Defaults to the stored values.
        check : bool
            Validate ``theta`` (shape, finiteness, constraints). Samplers that
            have already masked their draws pass False.
        """
        batch, _ = self._batch(theta, check)
        return self._rational(batch)

    def evaluate(
        self,
        s: ArrayLike,
        theta: ArrayLike | None = None,
        *,
        check: bool = True,
        out: NDArray[np.complex128] | None = None,
    ) -> NDArray[np.complex128]:
        """The transfer function at complex points ``s``.

        Parameters
        ----------
        s : array_like, shape (n_points,)
            Complex Laplace variable, e.g. ``1j * omega`` or, for an
            exponentially windowed FRF, ``1j * omega + 1 / tau``.
        theta : array_like, shape (n_params,) or (n_draws, n_params), optional
        check : bool
            Validate ``theta``; see :meth:`rational`.
        out : ndarray, complex128, shape (n_draws, n_points), optional
            Array to write the result into (reuse it across calls in a hot loop).

        Returns
        -------
        ndarray, complex
            (n_draws, n_points) for a batch, (n_points,) for one vector.
        """
        s_arr = np.atleast_1d(np.asarray(s, dtype=complex))
        if s_arr.ndim != 1 or not np.all(np.isfinite(s_arr)):
            raise HsiloopError(
                f"{self.kind}: expected a 1-D array of finite complex s, received "
                f"{'shape ' + str(s_arr.shape) if s_arr.ndim != 1 else 'non-finite values'}"
            )
        batch, single = self._batch(theta, check)
        n = batch.shape[0]
        if out is None:
            out = np.empty((n, s_arr.size), dtype=complex)
        out2d = np.atleast_2d(out)
        if out2d.shape != (n, s_arr.size) or out2d.dtype != np.complex128 or not out2d.flags.c_contiguous:
            raise HsiloopError(
                f"{self.kind}: out must be a C-contiguous complex128 array of shape {(n, s_arr.size)}, "
                f"received {out2d.dtype} {out2d.shape}"
            )
        # Compose and evaluate block by block: every temporary stays small,
        # in cache and in memory the allocator reuses.
        for start in range(0, n, EVALUATION_BLOCK):
            block = slice(start, start + EVALUATION_BLOCK)
            self._rational(batch[block]).evaluate(s_arr, out=out2d[block])
        return out2d[0] if single else out2d

    def evaluate_rows(self, s: ArrayLike, theta: ArrayLike) -> NDArray[np.complex128]:
        """The transfer function of each draw at points of its own.

        Parameters
        ----------
        s : array_like, shape (n_draws, n_points)
            Complex Laplace points, one row per draw.
        theta : array_like, shape (n_draws, n_params)
            The draws (not checked: for the likelihood's inner loop).

        Returns
        -------
        ndarray, complex, shape (n_draws, n_points)
        """
        batch = np.atleast_2d(np.asarray(theta, dtype=float))
        points = np.asarray(s, dtype=complex)
        out = np.empty(points.shape, dtype=complex)
        for start in range(0, batch.shape[0], EVALUATION_BLOCK):
            block = slice(start, start + EVALUATION_BLOCK)
            out[block] = self._rational(batch[block]).evaluate_rows(points[block])
        return out

    def frequency_response(
        self,
        omega_rad_s: ArrayLike,
        theta: ArrayLike | None = None,
        *,
        check: bool = True,
        out: NDArray[np.complex128] | None = None,
    ) -> NDArray[np.complex128]:
        """Accelerance (or apparent mass, for an occupant) at angular frequencies ``omega_rad_s`` [rad/s].

        Equivalent to ``evaluate(1j * omega_rad_s, theta, check=check, out=out)``.
        """
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        if w.ndim != 1 or not np.all(np.isfinite(w)):
            raise HsiloopError(
                f"{self.kind}: expected a 1-D array of finite frequencies omega [rad/s], received "
                f"{'shape ' + str(w.shape) if w.ndim != 1 else 'non-finite values'}"
            )
        return self.evaluate(1j * w, theta, check=check, out=out)

    def polynomials(
        self, theta: ArrayLike | None = None, *, cancel_common_s: bool = True, check: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Numerator and denominator coefficients, highest power first.

        With ``cancel_common_s`` the common structural factor ``s**k`` is
        removed (exactly); without, the polynomials are as composed.

        Returns
        -------
        (numerator, denominator)
            Each (n_draws, degree + 1) for a batch, (degree + 1,) for one vector.
        """
        batch, single = self._batch(theta, check)
        r = self._rational(batch)
        if cancel_common_s:
            r = r.cancel_common_s()
        num, den = r.full_numerator(), r.full_denominator()
        num = np.broadcast_to(num, (r.n_draws, num.shape[1]))
        den = np.broadcast_to(den, (r.n_draws, den.shape[1]))
        return (num[0], den[0]) if single else (np.array(num), np.array(den))

    def poles(self, theta: ArrayLike | None = None, *, check: bool = True) -> NDArray[np.complex128]:
        """Poles (roots of the denominator after the exact cancellation of common s).

        Returns (n_draws, n_poles) for a batch, (n_poles,) for one vector.
        Draws of lower degree are padded with nan.
        """
        batch, single = self._batch(theta, check)
        r = self._rational(batch).cancel_common_s()
        roots = poly_roots(np.broadcast_to(r.full_denominator(), (r.n_draws, r.full_denominator().shape[1])))
        return roots[0] if single else roots

    def stability(self, theta: ArrayLike | None = None, *, check: bool = True) -> NDArray[np.int8]:
        """Routh–Hurwitz verdict per draw (:class:`~hsiloop.stability.Stability` codes).

        Uses the denominator after the exact cancellation of the common s
        factor, as Appendix A does for the closed loop. Returns (n_draws,) for
        a batch and a 0-d array for one vector.
        """
        batch, single = self._batch(theta, check)
        r = self._rational(batch).cancel_common_s()
        den = np.broadcast_to(r.full_denominator(), (r.n_draws, r.full_denominator().shape[1]))
        codes = routh_hurwitz_batch(den)
        return codes[0] if single else codes

    def is_stable(self, theta: ArrayLike | None = None, *, check: bool = True) -> NDArray[np.bool_]:
        """True where the model is asymptotically stable (every pole in the left half-plane)."""
        return self.stability(theta, check=check) == 0

    def modes(self, theta: ArrayLike | None = None, *, check: bool = True) -> ModalProperties:
        """Natural frequency [Hz] and damping ratio of every complex pole pair."""
        poles = self.poles(theta, check=check)
        return modal_properties(poles)

    def to_control(self, theta: ArrayLike | None = None, *, cancel_common_s: bool = True):
        """The transfer function for one parameter vector as a python-control ``TransferFunction``.

        Requires the optional ``control`` package (``pip install "hsiloop[control]"``).
        """
        try:
            import control
        except ModuleNotFoundError as exc:  # optional peer
            raise ModuleNotFoundError('to_control() needs python-control: pip install "hsiloop[control]"') from exc
        batch, _ = self._batch(theta, True)
        if batch.shape[0] != 1:
            raise HsiloopError(
                f"{self.kind}: to_control() takes one parameter vector, received a batch of {batch.shape[0]}"
            )
        num, den = self.polynomials(batch[0], cancel_common_s=cancel_common_s)
        return control.tf(np.trim_zeros(num, "f") if np.any(num) else [0.0], np.trim_zeros(den, "f"))

    def __repr__(self) -> str:
        if self._values is None:
            return f"{type(self).__name__}()"
        inner = ", ".join(f"{n}={v:g}" for n, v in zip(self.parameter_names, self._values))
        return f"{type(self).__name__}({inner})"


class Structure(TransferModel):
    """A structure model G(s): acceleration at the measured point per unit force [1/kg].

    Parameters
    ----------
    parameters : tuple of Parameter
        The model's parameters, in the column order of ``theta`` (declared by the subclass).
    values : dict of str to float or None
        The stored parameter values by name: all given, or all None (a model without values, used with ``theta``).
    """

    kind = "structure"


class Occupant(TransferModel):
    """An occupant model H(s): force on the structure per unit structural acceleration [kg].

    Controllers and mass–spring–damper bodies are both occupants (apparent
    masses), so any mix of them enters eq. 2.8 the same way.

    Parameters
    ----------
    parameters : tuple of Parameter
        The model's parameters, in the column order of ``theta`` (declared by the subclass).
    values : dict of str to float or None
        The stored parameter values by name: all given, or all None (a model without values, used with ``theta``).

    Attributes
    ----------
    nests : mapping of str to str
        The occupant kinds this model contains as a limit of its parameters, each with that limit in words
        (a PID is a PI as td -> 0). A model that predicts clearly worse than one it nests has chains or a prior
        that miss the simpler fit (:func:`hsiloop.study.doubts.nesting_doubts`).
    """

    kind = "occupant"
    nests: Mapping[str, str] = MappingProxyType({})
