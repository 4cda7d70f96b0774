"""Transfer-function models: structures G(s), occupants H(s) and the closed loop."""

from .base import Occupant, Parameter, Structure, TransferModel
from .closed_loop import ClosedLoop
from .modal import ModalProperties, modal_properties
from .occupants import PD, PI, PID, Mass, RationalOccupant, SDOFBody, TwoDOFBody
from .rational import RationalBatch
from .structures import MDOF, SDOF, PolesZeros
from .tracking import TrackedModes, track_modes

__all__ = [
    "ClosedLoop",
    "MDOF",
    "Mass",
    "ModalProperties",
    "Occupant",
    "PD",
    "PI",
    "PID",
    "Parameter",
    "PolesZeros",
    "RationalBatch",
    "RationalOccupant",
    "SDOF",
    "SDOFBody",
    "Structure",
    "TrackedModes",
    "TransferModel",
    "TwoDOFBody",
    "modal_properties",
    "track_modes",
]
