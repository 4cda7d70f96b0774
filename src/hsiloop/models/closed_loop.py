"""The human–structure closed loop, thesis eq. 2.8: TF = G / (1 + G (H_1 + ... + H_n))."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError
from ..polynomial import poly_mul
from .base import Occupant, Parameter, Structure, TransferModel
from .rational import RationalBatch, add_shifted

__all__ = ["ClosedLoop"]


class ClosedLoop(TransferModel):
    """A structure occupied by any number and mix of occupants (eq. 2.8).

    With G = nG / dG and H_i = nH_i / dH_i the polynomials are composed
    without cancellation,

        num = nG prod_i dH_i
        den = dG prod_i dH_i + nG sum_i nH_i prod_{j != i} dH_j,

    and only the common factor s**k (from the acceleration output's s**2
    and any integral action's 1/s) is then removed, exactly. For one PID, PI
    or PD occupant on an SDOF structure this gives thesis eq. A.1–A.3.

    Parameters
    ----------
    structure : Structure
    occupants : sequence of Occupant, or mapping of name to Occupant, optional
        With a sequence they are named ``occupant1``, ``occupant2``, ...
        None or empty gives the empty structure.

    Attributes
    ----------
    parameter_names : tuple of str
        Composed names such as ``structure.m`` and ``occupant1.kp``, in the
        column order of ``theta``: the structure's, then each occupant's.

    Examples
    --------
    >>> from hsiloop import SDOF, PI
    >>> loop = ClosedLoop(SDOF(m=350.8, c=28.9, k=383e3), [PI(kp=33.7, ti=0.036)])
    >>> loop.parameter_names
    ('structure.m', 'structure.c', 'structure.k', 'occupant1.kp', 'occupant1.ti')
    >>> modes = loop.modes()
    >>> round(float(modes.natural_frequency_hz[0]), 2), round(float(modes.damping_ratio[0]), 3)
    (5.02, 0.04)
    """

    kind = "ClosedLoop"

    def __init__(
        self,
        structure: Structure,
        occupants: Sequence[Occupant] | Mapping[str, Occupant] | None = None,
    ) -> None:
        if not isinstance(structure, Structure):
            raise HsiloopError(
                f"ClosedLoop: structure must be a Structure model (SDOF, PolesZeros, MDOF), "
                f"received {type(structure).__name__}"
            )
        if occupants is None:
            named: dict[str, Occupant] = {}
        elif isinstance(occupants, Mapping):
            named = dict(occupants)
        elif isinstance(occupants, (str, bytes)) or not isinstance(occupants, Sequence):
            raise HsiloopError(
                f"ClosedLoop: occupants must be a list or a dict of Occupant models, received {type(occupants).__name__}"
            )
        else:
            named = {f"occupant{i + 1}": h for i, h in enumerate(occupants)}
        for label, h in named.items():
            if not (isinstance(label, str) and label.isidentifier() and label != "structure"):
                raise HsiloopError(
                    f"ClosedLoop: occupant names must be identifiers other than 'structure', received {label!r}"
                )
            if not isinstance(h, Occupant):
                raise HsiloopError(
                    f"ClosedLoop: occupant '{label}' must be an Occupant model (PD, PI, PID, Mass, SDOFBody, "
                    f"TwoDOFBody, RationalOccupant), received {type(h).__name__}"
                )
        self.structure = structure
        self.occupants: dict[str, Occupant] = named
        parts: list[tuple[str, TransferModel]] = [("structure", structure), *named.items()]
        params: list[Parameter] = []
        self._slices: list[slice] = []
        start = 0
        for label, model in parts:
            params += [Parameter(f"{label}.{p.name}", p.unit, p.description, p.constraint) for p in model.parameters]
            self._slices.append(slice(start, start + model.n_params))
            start += model.n_params
        super().__init__(tuple(params), {})
        if all(model.values is not None for _, model in parts):
            self._values = np.concatenate([model.values for _, model in parts]) if params else np.zeros(0)

    @property
    def parameter_slices(self) -> tuple[slice, ...]:
        """Where each component's parameters sit in theta: the structure's, then each occupant's."""
        return tuple(self._slices)

    def occupant_polynomials(self, theta: NDArray[np.float64]) -> tuple[NDArray, int, NDArray, int]:
        """prod_i dH_i and sum_i nH_i prod_{j != i} dH_j of a batch, each as (coefficients, power of s).

        The occupants' sum H_1 + ... + H_n is the second over the first; the
        characteristic polynomial is dG prod dH + nG sum (the continuation of
        :func:`~hsiloop.models.tracking.track_modes` scales the second term).
        """
        hs = [h.rational(theta[:, sl], check=False) for h, sl in zip(self.occupants.values(), self._slices[1:])]
        prod_den, prod_power = hs[0].denominator, hs[0].denominator_s_power
        sum_num, sum_power = hs[0].numerator, hs[0].numerator_s_power
        for h in hs[1:]:
            sum_num, sum_power = add_shifted(
                poly_mul(sum_num, h.denominator),
                sum_power + h.denominator_s_power,
                poly_mul(h.numerator, prod_den),
                h.numerator_s_power + prod_power,
            )
            prod_den = poly_mul(prod_den, h.denominator)
            prod_power += h.denominator_s_power
        return prod_den, prod_power, sum_num, sum_power

    def _rational(self, theta: NDArray[np.float64]) -> RationalBatch:
        g = self.structure.rational(theta[:, self._slices[0]], check=False)
        if not self.occupants:
            return g
        prod_den, prod_power, sum_num, sum_power = self.occupant_polynomials(theta)
        num = poly_mul(g.numerator, prod_den)
        num_power = g.numerator_s_power + prod_power
        den, den_power = add_shifted(
            poly_mul(g.denominator, prod_den),
            g.denominator_s_power + prod_power,
            poly_mul(g.numerator, sum_num),
            g.numerator_s_power + sum_power,
        )
        return RationalBatch(num, den, num_power, den_power)

    def split(self, theta: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The columns of ``theta`` that belong to each component, by name."""
        arr = np.asarray(theta, dtype=float)
        labels = ["structure", *self.occupants]
        return {label: arr[..., sl] for label, sl in zip(labels, self._slices)}

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self.occupants.items())
        return f"ClosedLoop({self.structure!r}{', ' if inner else ''}{inner})"
