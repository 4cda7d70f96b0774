"""A crowd on a modal structure: N occupants, each with its own H(s) at its own position, in the m x m modal form.

With Lambda(s) the modal accelerances s^2 / (s^2 + 2 zeta_r omega_r s + omega_r^2)
and psi_j the mass-normalised shapes at occupant j, the occupied accelerance
between points o and i is

    T_oi(s) = psi_o^T [Lambda(s)^-1 + sum_j H_j(s) psi_j psi_j^T]^-1 psi_i,

an m x m system whatever N is (the N x N form is never built). The sum is one
matrix product per block of frequencies: the occupants' H_j(s) (n_s x N)
times their shapes' outer products (N x m(m+1)/2). For one mode and one point
it is eq. 2.8 (``ClosedLoop``).

The occupied structural modes are the roots of
det(diag(s^2 + 2 zeta_r omega_r s + omega_r^2) + lambda s^2 sum_j H_j(s) psi_j psi_j^T),
followed from the empty poles (lambda = 0) to the crowd (lambda = 1) by
Newton's method on the determinant (det / det' = 1 / tr(D^-1 D')), with
Aberth's deflation of the other modes' roots, a secant predictor and an
adaptive lambda step that is taken only if every root stays nearest its own
prediction: all modes at once, one-to-one with the empty modes. The
occupants' own modes (a body's resonance) are other roots, not followed.

Where occupants' own poles lie within an occupied mode's half-power band
(``|p - s*| < |Re s*|``: the modes overlap, in the sense of a modal overlap
factor above one) the mode is mixed with them, and for thousands of bodies of
different frequencies the root that a path ends on depends on the path
(:meth:`Crowd.modes`); :meth:`Crowd.overlap` counts those occupants, so that a
prediction can say which modes are mixed rather than report a frequency and
damping ratio that another path would not give.

Hand-written: no maintained package couples a modal model to many frequency-
dependent apparent masses (python-control's feedback builds the N-input state
space, scipy's eigensolvers need the dense N-degree-of-freedom model).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError
from ..models import Occupant, SDOFBody
from ..models.modal import ModalProperties
from ..polynomial import poly_eval
from .modal import ModalStructure

__all__ = ["Crowd", "OccupantGroup", "istructe_active", "istructe_passive"]

#: Frequencies evaluated at a time (bounds the memory of the occupants' H(s): N x block complex values).
_BLOCK = 256


def istructe_passive(mass_kg: float = 75.0) -> SDOFBody:
    """A passive (seated or standing) spectator: an SDOF body of 5.0 Hz and damping ratio 0.40.

    IStructE (2008), *Dynamic performance requirements for permanent
    grandstands subject to crowd action*, models the passive part of a crowd
    this way. The mass per person is the user's: the guidance scales the
    model to the crowd's mass; 75 kg is Table 1.1's person.

    Parameters
    ----------
    mass_kg : float
        The mass per person [kg].

    Returns
    -------
    SDOFBody
        The body with its stiffness and damping set from 5.0 Hz and 0.40 at ``mass_kg``.
    """
    return SDOFBody.from_modal(mass_kg, 5.0, 0.40)


def istructe_active(mass_kg: float = 75.0) -> SDOFBody:
    """An active (jumping, bobbing) spectator: 2.3 Hz, damping ratio 0.25 (IStructE 2008; mass as :func:`istructe_passive`).

    Parameters
    ----------
    mass_kg : float
        The mass per person [kg].

    Returns
    -------
    SDOFBody
        The body with its stiffness and damping set from 2.3 Hz and 0.25 at ``mass_kg``.
    """
    return SDOFBody.from_modal(mass_kg, 2.3, 0.25)


@dataclass(frozen=True)
class OccupantGroup:
    """Occupants of one model kind, each with its own parameters and position.

    Parameters
    ----------
    model : Occupant
        The kind (its own parameter values, if any, are not used).
    theta : ndarray, shape (n, n_params)
        Each occupant's parameters, in the model's order.
    shapes : ndarray, shape (n, n_modes)
        The mass-normalised mode shapes psi at each occupant's position.
    """

    model: Occupant
    theta: NDArray[np.float64]
    shapes: NDArray[np.float64]

    def __post_init__(self) -> None:
        theta = np.atleast_2d(np.asarray(self.theta, dtype=float))
        shapes = np.atleast_2d(np.asarray(self.shapes, dtype=float))
        if theta.shape[0] != shapes.shape[0] or theta.shape[1] != self.model.n_params:
            raise HsiloopError(
                f"OccupantGroup: theta must be (n, {self.model.n_params}) and shapes (n, n_modes) for the same "
                f"n occupants, received {theta.shape} and {shapes.shape}"
            )
        if not (np.all(np.isfinite(shapes)) and np.all(self.model.in_domain(theta))):
            raise HsiloopError(
                f"OccupantGroup: every {self.model.kind} occupant needs valid parameters and finite shapes"
            )
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "shapes", shapes)

    @property
    def n(self) -> int:
        """Number of occupants."""
        return int(self.theta.shape[0])


class Crowd:
    """Occupants at positions on a modal structure.

    Parameters
    ----------
    structure : ModalStructure
    groups : sequence of OccupantGroup
        Occupants by model kind (any number, any mix).

    Examples
    --------
    >>> from hsiloop import PI
    >>> floor = ModalStructure.from_sdof(m=350.8, c=28.9, k=383e3)
    >>> crowd = Crowd.at_points(floor, [(PI(kp=33.7, ti=0.036), "point")])
    >>> modes = crowd.modes()
    >>> round(float(modes.natural_frequency_hz[0]), 3), round(float(modes.damping_ratio[0]), 4)
    (5.023, 0.0398)
    """

    def __init__(self, structure: ModalStructure, groups: Sequence[OccupantGroup]) -> None:
        groups = [g for g in groups if g.n > 0]
        for g in groups:
            if g.shapes.shape[1] != structure.n_modes:
                raise HsiloopError(f"Crowd: shapes have {g.shapes.shape[1]} modes, the structure {structure.n_modes}")
        self.structure, self.groups = structure, tuple(groups)
        m = structure.n_modes
        self._upper = np.triu_indices(m)
        # Each occupant's psi psi^T, upper triangle: the coupling is H(s) @ this, one product per block of frequencies.
        # A group whose H are sums of powers of s (controllers and masses: a denominator c s^q) has a coupling
        # sum_p s^p M_p with M_p = sum_j a_jp psi_j psi_j^T, summed over the people once: its cost per
        # frequency is then independent of the number of people.
        self._outer, self._rational, self._powers = [], [], []
        # The denominators of the groups with poles of their own, and how many occupants share each row.
        self._own: list[tuple[NDArray, NDArray]] = []
        for g in groups:
            outer = g.shapes[:, self._upper[0]] * g.shapes[:, self._upper[1]]
            rational = self._coefficients(g.model, g.theta)
            series = _power_series(rational[0], rational[1], outer)
            if series is None:
                # People with poles of their own and the same parameters share one H: their outer products are
                # summed once (copies of one person, seats of one kind, the population-median crowd).
                theta, inverse = np.unique(g.theta, axis=0, return_inverse=True)
                counts = np.ones(g.n, dtype=np.int64)
                if theta.shape[0] < g.n:
                    order = np.argsort(inverse.reshape(-1), kind="stable")
                    starts = np.searchsorted(inverse.reshape(-1)[order], np.arange(theta.shape[0]))
                    outer = np.add.reduceat(outer[order], starts, axis=0)
                    rational = self._coefficients(g.model, theta)
                    counts = np.bincount(inverse.reshape(-1), minlength=theta.shape[0])
                self._own.append((rational[1], counts))
            self._outer.append(outer)
            self._rational.append(rational)
            self._powers.append(series)

    @classmethod
    def at_points(cls, structure: ModalStructure, occupants: Sequence[tuple[Occupant, str]]) -> Crowd:
        """Occupants with their own (fixed) parameters, each at a named point of the structure."""
        by_kind: dict[type, list[tuple[Occupant, str]]] = {}
        for occupant, point in occupants:
            if occupant.values is None:
                raise HsiloopError(f"Crowd.at_points: the {occupant.kind} occupant at {point!r} needs parameter values")
            by_kind.setdefault(type(occupant), []).append((occupant, point))
        groups = [
            OccupantGroup(
                items[0][0], np.array([o.values for o, _ in items]), structure.mass_normalised([p for _, p in items])
            )
            for items in by_kind.values()
        ]
        return cls(structure, groups)

    @property
    def n_occupants(self) -> int:
        """Number of occupants."""
        return sum(g.n for g in self.groups)

    @staticmethod
    def _coefficients(model: Occupant, theta: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Full numerator and denominator coefficients of each parameter row's H, and their derivatives."""
        r = model.rational(theta, check=False).cancel_common_s()
        num, den = r.full_numerator(), r.full_denominator()
        return num, den, _derivative(num), _derivative(den)

    def coupling(self, s: ArrayLike) -> NDArray[np.complex128]:
        """sum_j H_j(s) psi_j psi_j^T at each point of ``s``: shape (n_points, n_modes, n_modes)."""
        return self._coupling(s, derivative=False)[0]

    def coupling_and_derivative(self, s: ArrayLike) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """:meth:`coupling` and the same sum of H_j'(s), from one pass over the occupants."""
        both = self._coupling(s, derivative=True)
        return both[0], both[1]

    def _coupling(self, s: ArrayLike, *, derivative: bool) -> NDArray[np.complex128]:
        s = np.asarray(s, dtype=complex).reshape(-1)
        m = self.structure.n_modes
        k = 2 if derivative else 1
        out = np.zeros((k, s.size, m, m), dtype=complex)
        for start in range(0, s.size, _BLOCK):
            part = s[start : start + _BLOCK]
            upper = np.zeros((k * part.size, len(self._upper[0])), dtype=complex)
            for (num, den, dnum, dden), outer, series in zip(self._rational, self._outer, self._powers):
                if series is not None:
                    powers, summed = series
                    terms = part[:, None] ** powers[None, :]
                    if derivative:
                        terms = np.concatenate([terms, powers[None, :] * part[:, None] ** (powers[None, :] - 1)])
                    upper += terms @ summed
                    continue
                n, d = poly_eval(num, part), poly_eval(den, part)
                h = n / d
                if derivative:
                    h = np.concatenate([h, (poly_eval(dnum, part) - h * poly_eval(dden, part)) / d], axis=1)
                # Complex H times real outer products as two real products: half the work of a complex one.
                upper += h.real.T @ outer + 1j * (h.imag.T @ outer)
            for i in range(k):
                block = out[i, start : start + part.size]
                rows = upper[i * part.size : (i + 1) * part.size]
                block[:, self._upper[0], self._upper[1]] = rows
                block[:, self._upper[1], self._upper[0]] = rows
        return out

    def occupant_poles(self) -> tuple[NDArray[np.complex128], NDArray[np.int64]]:
        """The occupants' own poles in the closed upper half-plane, and how many occupants have each.

        Controllers and masses (a coupling that is a sum of powers of s) have
        none; a body has its resonances.

        Returns
        -------
        poles : ndarray, complex, shape (n_poles,)
        counts : ndarray of int, shape (n_poles,)
            Occupants with that pole (copies of one person are counted once per copy).
        """
        poles, counts = [np.zeros(0, dtype=complex)], [np.zeros(0, dtype=np.int64)]
        for den, weight in self._own:
            lead = np.argmax(den != 0, axis=1)
            for first in np.unique(lead):  # one companion-matrix batch per degree (few), never per occupant
                rows = den[lead == first, first:]
                degree = rows.shape[1] - 1
                if degree == 0:
                    continue
                companion = np.zeros((rows.shape[0], degree, degree))
                companion[:, 0, :] = -rows[:, 1:] / rows[:, :1]
                companion[:, np.arange(1, degree), np.arange(degree - 1)] = 1.0
                roots = np.linalg.eigvals(companion)
                keep = roots.imag >= 0
                poles.append(roots[keep])
                counts.append(np.broadcast_to(weight[lead == first][:, None], roots.shape)[keep])
        return np.concatenate(poles), np.concatenate(counts)

    def overlap(self, modes: ModalProperties) -> NDArray[np.int64]:
        """Per occupied mode, the occupants with a pole of their own within its half-power band.

        A count above zero means the mode overlaps the occupants' own modes
        (``|p - s*| < |Re s*|`` for the mode's pole s* and an occupant's pole
        p): it is mixed with them, its frequency and damping ratio are not the
        structure's alone, and for many bodies of different frequencies they
        depend on the path that followed the root (see :meth:`modes`); the FRF
        is the quantity to read there.

        Parameters
        ----------
        modes : ModalProperties
            This crowd's occupied modes (:meth:`modes`).

        Returns
        -------
        ndarray of int, shape (n_modes,)
        """
        poles, counts = self.occupant_poles()
        s = np.asarray(modes.pole, dtype=complex).reshape(-1)
        inside = np.abs(poles[None, :] - s[:, None]) < np.abs(s.real)[:, None]
        return inside.astype(np.int64) @ counts

    def frf(self, s: ArrayLike, output: str, input: str) -> NDArray[np.complex128]:
        """The occupied accelerance from ``input`` to ``output`` at ``s`` [1/kg]: shape (n_points,)."""
        s = np.asarray(s, dtype=complex).reshape(-1)
        psi_o, psi_i = self.structure.mass_normalised(output), self.structure.mass_normalised(input)
        system = self.coupling(s)
        idx = np.arange(self.structure.n_modes)
        system[:, idx, idx] += self.structure.modal_stiffness(s) / s[:, None] ** 2
        return np.linalg.solve(system, np.broadcast_to(psi_i, (s.size, psi_i.size))[..., None])[..., 0] @ psi_o

    def _newton(
        self, s: NDArray, scale: float, tolerance: float, max_iterations: int, reference: Crowd | None = None
    ) -> tuple[NDArray, bool]:
        """Newton's method on det(D(s)) from ``s`` (one start per mode) along the path at ``scale``.

        The path is the crowd scaled by ``scale``, or (with ``reference``) the
        reference crowd blended into this one.
        """
        s = s.copy()
        # Roots that have converged stay put (and keep deflating the others): each iteration evaluates the
        # coupling at the roots still moving only, which for many people is the whole cost.
        active = np.ones(s.size, dtype=bool)
        for _ in range(max_iterations):
            x = s[active]
            d, dd, _ = self._path(x, scale, reference, along=False)
            try:
                newton = 1.0 / np.trace(np.linalg.solve(d, dd), axis1=1, axis2=2)  # det / det'
            except np.linalg.LinAlgError:
                return s, False
            # Aberth's correction: the other modes' roots are roots of the same determinant; deflating them keeps
            # the convergence quadratic when modes are close.
            gaps = x[:, None] - s[None, :]
            own = np.flatnonzero(active)[:, None] == np.arange(s.size)[None, :]
            others = np.where(own, 0.0, 1.0 / np.where(own, 1.0, gaps)).sum(axis=1)
            step = -newton / (1.0 - newton * others)
            s[active] = x + step
            active[active] = np.abs(step) > tolerance * np.abs(x + step)
            if not np.any(active):
                return s, True
        return s, False

    def _path(
        self, x: NDArray, scale: float, reference: Crowd | None, *, along: bool
    ) -> tuple[NDArray, NDArray, NDArray | None]:
        """D(s) = s^2 C(s) + diag(K(s)) on the path at ``scale``, its derivative in s and (``along``) in the scale.

        The path's coupling is the crowd's scaled by ``scale``, plus the
        reference crowd's scaled by ``1 - scale`` when there is one.
        """
        idx = np.arange(self.structure.n_modes)
        w, z = self.structure.omega_rad_s, self.structure.damping_ratio
        c, dc = self.coupling_and_derivative(x)
        c_path, dc_path = scale * c, scale * dc
        c_ref = None
        if reference is not None and (along or scale < 1.0):  # at the path's end the reference has no weight
            c_ref, dc_ref = reference.coupling_and_derivative(x)
            c_path, dc_path = c_path + (1 - scale) * c_ref, dc_path + (1 - scale) * dc_ref
        x2 = x[:, None, None] ** 2
        d = x2 * c_path
        d[:, idx, idx] += self.structure.modal_stiffness(x)
        dd = 2 * x[:, None, None] * c_path + x2 * dc_path
        dd[:, idx, idx] += 2 * x[:, None] + 2 * z * w
        dt = (x2 * (c if c_ref is None else c - c_ref)) if along else None
        return d, dd, dt

    def _slope(self, s: NDArray, scale: float, reference: Crowd | None) -> NDArray:
        """Each root's rate of change along the path, ds/dt = -tr(D^-1 dD/dt) / tr(D^-1 dD/ds) (zero if singular).

        The continuation's predictor: its error is second order in the step,
        where the secant's is first order at the path's start, so close modes
        (two within a fraction of a percent) keep their roots apart at steps
        many times larger.
        """
        d, dd, dt = self._path(s, scale, reference, along=True)
        assert dt is not None
        try:
            both = np.linalg.solve(d, np.concatenate([dd, dt], axis=2))
        except np.linalg.LinAlgError:
            return np.zeros_like(s)
        m = self.structure.n_modes
        return -np.trace(both[..., m:], axis1=1, axis2=2) / np.trace(both[..., :m], axis1=1, axis2=2)

    def modes(
        self,
        *,
        tolerance: float = 1e-11,
        max_iterations: int = 40,
        initial_step: float = 0.25,
        start: tuple[Crowd, NDArray[np.complex128]] | None = None,
    ) -> ModalProperties:
        """The occupied structural modes, one per empty mode, by continuation from the empty poles.

        Parameters
        ----------
        tolerance : float
            Newton's relative step at convergence.
        max_iterations : int
            Newton steps per continuation step at most.
        initial_step : float
            The first continuation step (a share of the crowd).
        start : (Crowd, ndarray), optional
            A crowd at the same positions on the same structure and its modes' poles (``modes().pole``): the
            continuation then runs from that crowd to this one, which for crowds of one population is a
            step or two, not the whole way from the empty structure. The poles keep the empty modes' order.
            A known limit, for occupants with poles of their own: where many bodies' frequencies spread over a
            structural mode, their roots crowd around its pole and the mode mixes with them; the root a path
            ends on then depends on the path (another start, another step size), by up to 6 % of the pole
            (for 12 of 20 crowds of 10,000 SDOF bodies near two 7 Hz modes). Each is a root of the
            determinant; the FRF is unaffected. :meth:`overlap` says which modes these are (occupants' poles
            within their half-power band). Controllers and masses have no such roots.

        Returns
        -------
        ModalProperties
            Arrays of shape (n_modes,), in the order of the empty modes.

        Raises
        ------
        HsiloopError
            The continuation could not follow a mode (steps shrank below 1e-6),
            or two modes ended on one root.
        """
        w, z = self.structure.omega_rad_s, self.structure.damping_ratio
        reference = None
        if start is not None:
            reference, s = start[0], np.asarray(start[1], dtype=complex).copy()
            if reference.structure is not self.structure or s.shape != w.shape:
                raise HsiloopError("Crowd.modes: start needs a crowd on the same structure and one pole per mode")
        else:
            s = -z * w + 1j * w * np.sqrt(np.clip(1 - z**2, 0, None))
        if self.n_occupants == 0 and reference is None:
            return _properties(s)
        scale, step = 0.0, initial_step
        slope = self._slope(s, scale, reference)
        while scale < 1.0:
            target = min(1.0, scale + step)
            # A tangent predictor along the path, then Newton's corrector.
            guess = s + slope * (target - scale)
            found, ok = self._newton(guess, target, tolerance, max_iterations, reference)
            # A step is taken only if every root is nearest its own prediction (no mode landed on another's root)
            # and none moved by more than a fifth of itself.
            nearest = np.argmin(np.abs(found[:, None] - guess[None, :]), axis=1)
            moved = np.abs(found - s)
            if ok and np.all(nearest == np.arange(s.size)) and np.all(moved < 0.2 * np.abs(s)):
                step = min(2 * (target - scale), 1.0)
                s, scale = found, target
                if scale < 1.0:
                    slope = self._slope(s, scale, reference)
            else:
                # Half the step that failed (the step may have been cut by the path's end already).
                step = (target - scale) / 2
                if step < 1e-6:
                    raise HsiloopError(
                        f"Crowd.modes: the continuation could not follow the modes past {100 * scale:.4g} % "
                        "of the crowd"
                    )
        gaps = np.where(np.eye(s.size, dtype=bool), np.inf, np.abs(s[:, None] - s[None, :]))
        if np.any(gaps < 1e-6 * np.abs(s)[:, None]):
            raise HsiloopError("Crowd.modes: two modes ended on one root; the modes are too close for the continuation")
        return _properties(s)


def _power_series(num: NDArray, den: NDArray, outer: NDArray) -> tuple[NDArray, NDArray] | None:
    """(powers of s, the people's summed coefficient matrices) where every H_j is num_j(s) / (d_j s^q), else None."""
    nonzero = den != 0
    if not (np.all(nonzero.sum(axis=1) == 1) and np.all(nonzero == nonzero[0])):
        return None
    column = int(np.argmax(nonzero[0]))
    q = den.shape[1] - 1 - column
    coefficients = num / den[:, column : column + 1]
    powers = (num.shape[1] - 1 - np.arange(num.shape[1])) - q
    return powers.astype(float), coefficients.T @ outer


def _derivative(c: NDArray) -> NDArray:
    """Coefficients (highest power first) of each polynomial's derivative."""
    degree = c.shape[1] - 1
    if degree == 0:
        return np.zeros_like(c)
    return c[:, :-1] * np.arange(degree, 0, -1)


def _properties(poles: NDArray) -> ModalProperties:
    modulus = np.abs(poles)
    return ModalProperties(modulus / (2 * np.pi), -poles.real / modulus, poles)
