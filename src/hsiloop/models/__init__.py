"""Transfer-function models: structures G(s), occupants H(s) and the closed loop."""

from .base import Occupant, Parameter, Structure, TransferModel
from .closed_loop import ClosedLoop
from .modal import ModalProperties, modal_properties
from .occupants import PD, PI, PID, Mass, RationalOccupant, SDOFBody, TwoDOFBody
from .rational import RationalBatch
from .structures import MDOF, SDOF, PolesZeros
from .tracking import TrackedModes, track_modes

__all__ = [
    "MDOF",
    "PD",
    "PI",
    "PID",
    "SDOF",
    "ClosedLoop",
    "Mass",
    "ModalProperties",
    "Occupant",
    "Parameter",
    "PolesZeros",
    "RationalBatch",
    "RationalOccupant",
    "SDOFBody",
    "Structure",
    "TrackedModes",
    "TransferModel",
    "TwoDOFBody",
    "modal_properties",
    "track_modes",
]
