"""The structure's mass from an inventory, thesis eq. 3.2: lumped masses plus the modal share of the distributed ones."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import Field

from ..settings import check_settings

_Mass = Annotated[float, Field(gt=0)]
_Fraction = Annotated[float, Field(gt=0, le=1)]

__all__ = ["CANTILEVER_EFFECTIVE_MASS_FACTOR", "Inventory"]

#: Share of a uniform cantilever's own mass that moves with a tip mass in its first mode, 33/140 = 0.2357
#: (Rayleigh's method with the static tip-load deflection shape; Chopra, Dynamics of Structures, §8.5):
#: the thesis' m_ef = 0.2357 m_tc.
CANTILEVER_EFFECTIVE_MASS_FACTOR = 33.0 / 140.0


@dataclass(frozen=True)
class Inventory:
    """What the structure is made of, for the prior of its modal mass (eq. 3.2).

    m = sum(lumped_masses_kg) + effective_mass_factor x sum(distributed_masses_kg),
    with a normal prior of standard deviation ``relative_sd`` x m.

    Parameters
    ----------
    lumped_masses_kg : mapping of str to float
        Masses that move with the measured point as rigid bodies (the thesis:
        two concrete blocks of 178 kg).
    distributed_masses_kg : mapping of str to float
        Members whose mass is spread along the mode shape (the cantilever's truss).
    effective_mass_factor : float
        The modal share of the distributed masses (33/140 for a cantilever).
    relative_sd : float
        Standard deviation of the prior over its mean. The thesis' text says
        10 %; its Table 3.1 prints 16 kg on 377 kg (4.2 %). 0.10 follows the text.

    Examples
    --------
    >>> round(Inventory({"blocks": 356.0}, {"truss": 89.1}).mass_kg, 1)
    377.0
    """

    lumped_masses_kg: Mapping[str, _Mass] = field(default_factory=dict)
    distributed_masses_kg: Mapping[str, _Mass] = field(default_factory=dict)
    effective_mass_factor: _Fraction = CANTILEVER_EFFECTIVE_MASS_FACTOR
    relative_sd: _Fraction = 0.10

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def relation_error(cls, values: Mapping[str, Any]) -> tuple[str, str] | None:
        """The first relation between the inventory's settings that ``values`` break, or None.

        Parameters
        ----------
        values : mapping
            The settings by name (each valid on its own).

        Returns
        -------
        (str, str) or None
            The setting to change and what is wrong with it.
        """
        if not values.get("lumped_masses_kg") and not values.get("distributed_masses_kg"):
            return (
                "lumped_masses_kg",
                "expected lumped_masses_kg and/or distributed_masses_kg, e.g. lumped_masses_kg = { blocks = 356.0 }",
            )
        return None

    @property
    def mass_kg(self) -> float:
        """The modal mass of eq. 3.2 [kg]."""
        return float(
            sum(self.lumped_masses_kg.values()) + self.effective_mass_factor * sum(self.distributed_masses_kg.values())
        )

    @property
    def mass_sd_kg(self) -> float:
        """The prior's standard deviation [kg]."""
        return self.relative_sd * self.mass_kg

    def describe(self) -> str:
        """The sum written out, for a prior's source."""
        lumped = " + ".join(f"{v:g} ({k})" for k, v in self.lumped_masses_kg.items())
        distributed = " + ".join(f"{v:g} ({k})" for k, v in self.distributed_masses_kg.items())
        parts = [p for p in (lumped, f"{self.effective_mass_factor:.4g} x [{distributed}]" if distributed else "") if p]
        return f"eq. 3.2 inventory: {' + '.join(parts)} = {self.mass_kg:.4g} kg, sd {100 * self.relative_sd:g} %"
