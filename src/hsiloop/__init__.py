"""hsiloop: human–structure interaction with occupants as feedback controllers.

The public API is listed in ``__all__``; see the README for a tour.
"""

from importlib.metadata import PackageNotFoundError, version

from .errors import HsiloopError
from .models import (
    MDOF,
    PD,
    PI,
    PID,
    SDOF,
    ClosedLoop,
    Mass,
    ModalProperties,
    Occupant,
    Parameter,
    PolesZeros,
    RationalOccupant,
    SDOFBody,
    Structure,
    TransferModel,
    TwoDOFBody,
)
from .stability import RouthResult, Stability, routh_hurwitz, routh_hurwitz_batch, stability_from_roots

try:
    __version__ = version("hsiloop")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"

__all__ = [
    "MDOF",
    "PD",
    "PI",
    "PID",
    "SDOF",
    "ClosedLoop",
    "HsiloopError",
    "Mass",
    "ModalProperties",
    "Occupant",
    "Parameter",
    "PolesZeros",
    "RationalOccupant",
    "RouthResult",
    "SDOFBody",
    "Stability",
    "Structure",
    "TransferModel",
    "TwoDOFBody",
    "__version__",
    "routh_hurwitz",
    "routh_hurwitz_batch",
    "stability_from_roots",
]
