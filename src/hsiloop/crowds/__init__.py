"""Crowds on multi-mode structures: modal models with positions, occupants at their own points, the occupied FRF
in the m x m modal form and the occupied modes by continuation."""

from .crowd import Crowd, OccupantGroup, istructe_active, istructe_passive
from .modal import ModalStructure

__all__ = ["Crowd", "ModalStructure", "OccupantGroup", "istructe_active", "istructe_passive"]
