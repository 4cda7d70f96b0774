"""Occupant models H(s): force on the structure per unit structural acceleration [kg].

Controllers (thesis eq. 2.5–2.7) and mass–spring–damper bodies (eq. 1.1,
1.2) are all apparent masses, so any mix of them enters eq. 2.8 alike. A
mass-only occupant has H(s) = m; a controller with gain kp behaves at its
proportional part like a mass kp, which is why kp carries the unit kg.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError
from ..polynomial import poly_add, poly_mul
from .base import Occupant, Parameter
from .rational import RationalBatch

__all__ = ["OCCUPANT_MODELS", "PD", "PI", "PID", "Mass", "RationalOccupant", "SDOFBody", "TwoDOFBody"]

_KP = Parameter("kp", "kg", "proportional gain (force per unit acceleration)", "real")
_TD = Parameter("td", "s", "derivative time", "real")
_TI = Parameter("ti", "s", "integral time", "nonzero")


def _col(theta: NDArray, j: int) -> NDArray:
    return theta[:, j : j + 1]


class PID(Occupant):
    """PID controller, thesis eq. 2.5: H(s) = kp (1 + td s + 1 / (ti s)).

    Parameters
    ----------
    kp : float, optional
        Proportional gain [kg].
    td : float, optional
        Derivative time [s].
    ti : float, optional
        Integral time [s], non-zero.
    """

    kind = "PID"
    nests = MappingProxyType({"PI": "td -> 0", "PD": "1/ti -> 0", "Mass": "td -> 0 and 1/ti -> 0"})

    def __init__(self, kp: float | None = None, td: float | None = None, ti: float | None = None) -> None:
        super().__init__((_KP, _TD, _TI), {"kp": kp, "td": td, "ti": ti})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        kp, td, ti = _col(theta, 0), _col(theta, 1), _col(theta, 2)
        # kp (td ti s^2 + ti s + 1) / (ti s)
        num = kp * np.concatenate([td * ti, ti, np.ones_like(ti)], axis=1)
        return RationalBatch(num, ti.copy(), 0, 1)


class PI(Occupant):
    """PI controller, thesis eq. 2.7: H(s) = kp (1 + 1 / (ti s)).

    Parameters
    ----------
    kp : float, optional
        Proportional gain [kg].
    ti : float, optional
        Integral time [s], non-zero.
    """

    kind = "PI"
    nests = MappingProxyType({"Mass": "1/ti -> 0"})

    def __init__(self, kp: float | None = None, ti: float | None = None) -> None:
        super().__init__((_KP, _TI), {"kp": kp, "ti": ti})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        kp, ti = _col(theta, 0), _col(theta, 1)
        num = kp * np.concatenate([ti, np.ones_like(ti)], axis=1)
        return RationalBatch(num, ti.copy(), 0, 1)


class PD(Occupant):
    """PD controller, thesis eq. 2.6: H(s) = kp (1 + td s).

    Parameters
    ----------
    kp : float, optional
        Proportional gain [kg].
    td : float, optional
        Derivative time [s].
    """

    kind = "PD"
    nests = MappingProxyType({"Mass": "td -> 0"})

    def __init__(self, kp: float | None = None, td: float | None = None) -> None:
        super().__init__((_KP, _TD), {"kp": kp, "td": td})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        kp, td = _col(theta, 0), _col(theta, 1)
        return RationalBatch(kp * np.concatenate([td, np.ones_like(td)], axis=1), np.ones_like(kp), 0, 0)


class Mass(Occupant):
    """A rigid mass on the structure (the codes' mass model): H(s) = m.

    Parameters
    ----------
    m : float, optional
        Mass [kg].
    """

    kind = "Mass"

    def __init__(self, m: float | None = None) -> None:
        super().__init__((Parameter("m", "kg", "mass", "positive"),), {"m": m})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        return RationalBatch(theta[:, :1].copy(), np.ones((theta.shape[0], 1)), 0, 0)


class SDOFBody(Occupant):
    """Single-degree-of-freedom body, thesis eq. 1.1, as an apparent mass.

    H(s) = m (c s + k) / (m s**2 + c s + k)

    Parameters
    ----------
    m : float, optional
        Body mass [kg].
    c : float, optional
        Damping between body and structure [N s/m].
    k : float, optional
        Stiffness between body and structure [N/m].
    """

    kind = "SDOFBody"
    nests = MappingProxyType({"Mass": "k -> infinity"})

    def __init__(self, m: float | None = None, c: float | None = None, k: float | None = None) -> None:
        super().__init__(
            (
                Parameter("m", "kg", "body mass", "positive"),
                Parameter("c", "N s/m", "body damping", "nonnegative"),
                Parameter("k", "N/m", "body stiffness", "positive"),
            ),
            {"m": m, "c": c, "k": k},
        )

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        m = _col(theta, 0)
        return RationalBatch(m * theta[:, 1:3], theta[:, 0:3].copy(), 0, 0)

    @classmethod
    def from_modal(cls, m: float, natural_frequency_hz: float, damping_ratio: float) -> SDOFBody:
        """Build from mass [kg], natural frequency [Hz] and damping ratio (fraction).

        The UK grandstand guidance describes a passive person this way.
        """
        for label, value in (("m", m), ("natural_frequency_hz", natural_frequency_hz)):
            if not (np.isfinite(value) and value > 0):
                raise HsiloopError(f"SDOFBody.from_modal: {label} must be a finite number > 0, received {value!r}")
        if not (np.isfinite(damping_ratio) and damping_ratio >= 0):
            raise HsiloopError(
                f"SDOFBody.from_modal: damping_ratio must be a finite number >= 0, received {damping_ratio!r}"
            )
        omega = 2.0 * np.pi * natural_frequency_hz
        return cls(m=m, c=2.0 * damping_ratio * omega * m, k=omega**2 * m)


class TwoDOFBody(Occupant):
    """Two-degree-of-freedom body with the topology of thesis eq. 1.2, as an apparent mass.

    Mass m1 sits on the structure through (k1, c1); mass m2 sits on m1
    through (k2, c2). With Z1 = c1 s + k1 and Z2 = c2 s + k2, the apparent
    mass of m2 seen by m1 is m2 Z2 / (m2 s**2 + Z2); adding it to m1 and
    repeating the SDOF argument through Z1 gives

    H(s) = Z1 (m1 m2 s**2 + (m1 + m2) Z2)
           / (s**2 (m1 m2 s**2 + (m1 + m2) Z2) + Z1 (m2 s**2 + Z2)),

    which tends to the total mass m1 + m2 at low frequency.

    Parameters
    ----------
    m1, c1, k1 : float, optional
        Lower mass [kg], its damping [N s/m] and stiffness [N/m] to the structure.
    m2, c2, k2 : float, optional
        Upper mass [kg], its damping [N s/m] and stiffness [N/m] to m1.
    """

    kind = "TwoDOFBody"
    nests = MappingProxyType({"SDOFBody": "m2 -> 0", "Mass": "m2 -> 0 and k1 -> infinity"})

    def __init__(
        self,
        m1: float | None = None,
        c1: float | None = None,
        k1: float | None = None,
        m2: float | None = None,
        c2: float | None = None,
        k2: float | None = None,
    ) -> None:
        params = []
        for i in (1, 2):
            params += [
                Parameter(f"m{i}", "kg", f"mass {i}", "positive"),
                Parameter(f"c{i}", "N s/m", f"damping {i}", "nonnegative"),
                Parameter(f"k{i}", "N/m", f"stiffness {i}", "positive"),
            ]
        super().__init__(tuple(params), {"m1": m1, "c1": c1, "k1": k1, "m2": m2, "c2": c2, "k2": k2})

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        m1, m2 = _col(theta, 0), _col(theta, 3)
        z1, z2 = theta[:, 1:3], theta[:, 4:6]
        zero = np.zeros_like(m1)
        # inner(s) = m1 m2 s^2 + (m1 + m2) Z2
        inner = poly_add(np.concatenate([m1 * m2, zero, zero], axis=1), (m1 + m2) * z2)
        num = poly_mul(z1, inner)
        s2_inner = np.concatenate([inner, zero, zero], axis=1)
        m2_s2_plus_z2 = poly_add(np.concatenate([m2, zero, zero], axis=1), z2)
        den = poly_add(s2_inner, poly_mul(z1, m2_s2_plus_z2))
        return RationalBatch(num, den, 0, 0)

    @staticmethod
    def stage_parameters(
        m1_kg: NDArray,
        m2_kg: NDArray,
        frequency1_hz: NDArray,
        frequency2_hz: NDArray,
        damping_ratio1: NDArray,
        damping_ratio2: NDArray,
    ) -> NDArray[np.float64]:
        """Parameter rows (m1, c1, k1, m2, c2, k2) from each stage's mass, frequency and damping ratio.

        Stage i alone (its mass on a fixed base through k_i, c_i) has the
        frequency sqrt(k_i / m_i) / (2 pi) and the damping ratio
        c_i / (2 sqrt(k_i m_i)); these are not the body's modal values, which
        mix the stages.

        Parameters
        ----------
        m1_kg, m2_kg : array_like
            The stages' masses.
        frequency1_hz, frequency2_hz : array_like
            The stages' frequencies, > 0.
        damping_ratio1, damping_ratio2 : array_like
            The stages' damping ratios, >= 0.

        Returns
        -------
        ndarray, shape (n, 6)
            One body per row, in :attr:`parameter_names` order.
        """
        m1, m2, f1, f2, z1, z2 = np.broadcast_arrays(
            *(
                np.atleast_1d(np.asarray(v, dtype=float))
                for v in (m1_kg, m2_kg, frequency1_hz, frequency2_hz, damping_ratio1, damping_ratio2)
            )
        )
        if not (np.all(m1 > 0) and np.all(m2 > 0) and np.all(f1 > 0) and np.all(f2 > 0)):
            raise HsiloopError("TwoDOFBody.stage_parameters: masses and frequencies must be > 0")
        if not (np.all(z1 >= 0) and np.all(z2 >= 0)):
            raise HsiloopError("TwoDOFBody.stage_parameters: damping ratios must be >= 0")
        w1, w2 = 2.0 * np.pi * f1, 2.0 * np.pi * f2
        return np.column_stack([m1, 2.0 * z1 * w1 * m1, w1**2 * m1, m2, 2.0 * z2 * w2 * m2, w2**2 * m2])

    def matrices(self, theta=None) -> tuple[NDArray, NDArray, NDArray]:
        """The M, C, K matrices of eq. 1.2 for one parameter vector (the body on a fixed base)."""
        batch, _ = self._batch(theta, True)
        m1, c1, k1, m2, c2, k2 = batch[0]
        return (
            np.diag([m1, m2]),
            np.array([[c1 + c2, -c2], [-c2, c2]]),
            np.array([[k1 + k2, -k2], [-k2, k2]]),
        )


class RationalOccupant(Occupant):
    """A user-defined occupant H(s) = num(s) / den(s).

    Each coefficient (highest power first) is either a fixed number or the
    name of a free parameter, so a new occupant model can be both evaluated
    and fitted.

    Parameters
    ----------
    numerator, denominator : sequence of float or str
        E.g. ``numerator=["b1", "b0"], denominator=[1.0, "a0"]``.
    values : mapping of str to float, optional
        Values of the free parameters.
    units : mapping of str to str, optional
        Units of the free parameters (default ``"-"``).
    name : str
        Label used in messages.

    Examples
    --------
    >>> h = RationalOccupant([75.0], [1.0])   # a 75 kg mass
    >>> h.frequency_response([10.0]).real
    array([75.])
    """

    kind = "RationalOccupant"

    def __init__(
        self,
        numerator: Sequence[float | str],
        denominator: Sequence[float | str],
        values: Mapping[str, float] | None = None,
        units: Mapping[str, str] | None = None,
        name: str = "RationalOccupant",
    ) -> None:
        self.kind = name
        self._terms: dict[str, list[float | str]] = {}
        names: list[str] = []
        for label, seq in (("numerator", numerator), ("denominator", denominator)):
            terms = list(seq)
            if not terms:
                raise HsiloopError(f"{name}: the {label} needs at least one coefficient, received none")
            for t in terms:
                if isinstance(t, str):
                    if not t.isidentifier():
                        raise HsiloopError(
                            f"{name}: parameter names must be identifiers, received {t!r} in the {label}"
                        )
                    if t not in names:
                        names.append(t)
                elif not (isinstance(t, (int, float, np.floating, np.integer)) and np.isfinite(t)):
                    raise HsiloopError(
                        f"{name}: {label} coefficients must be finite numbers or parameter names, received {t!r}"
                    )
            self._terms[label] = terms
        if all(not isinstance(t, str) and t == 0 for t in self._terms["denominator"]):
            raise HsiloopError(f"{name}: the denominator is identically zero")
        units = dict(units or {})
        unknown = sorted(set(units) - set(names))
        if unknown:
            raise HsiloopError(f"{name}: units given for unknown parameter(s) {', '.join(unknown)}")
        values = dict(values or {})
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise HsiloopError(f"{name}: values given for unknown parameter(s) {', '.join(unknown)}")
        params = tuple(Parameter(n, units.get(n, "-"), f"coefficient {n}", "real") for n in names)
        super().__init__(params, {n: values.get(n) for n in names})
        if not names:
            self._values = np.zeros(0)

    def _poly(self, terms: list[float | str], theta: NDArray) -> tuple[NDArray, int]:
        index = {n: j for j, n in enumerate(self.parameter_names)}
        # Trailing literal zeros are structural powers of s.
        power = 0
        while len(terms) > 1 and not isinstance(terms[-1], str) and terms[-1] == 0:
            terms = terms[:-1]
            power += 1
        cols = [theta[:, index[t]] if isinstance(t, str) else np.full(theta.shape[0], float(t)) for t in terms]
        return np.stack(cols, axis=1), power

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        num, p = self._poly(self._terms["numerator"], theta)
        den, q = self._poly(self._terms["denominator"], theta)
        return RationalBatch(num, den, p, q)


#: The occupant models a study file names, by name (``occupant = "PI"``); a new model is added here.
OCCUPANT_MODELS: dict[str, Callable[..., Occupant]] = {
    "PD": PD,
    "PI": PI,
    "PID": PID,
    "Mass": Mass,
    "SDOFBody": SDOFBody,
    "TwoDOFBody": TwoDOFBody,
}
