"""Serviceability with occupants: the human-response weightings and vibration measures (ISO 2631-1, BS 6841).

Built so far: the frequency weightings Wk, Wd, Wb as the standards' analogue filters, the r.m.s.,
running r.m.s., MTVV and VDV, and the steady-state and periodic responses of any accelerance; the design
guides' loads, the limits and the verdict with uncertainty are still to come.
"""

from .measures import mtvv, rms, running_rms, vdv
from .response import harmonic_acceleration, periodic_acceleration
from .weighting import WEIGHTINGS, Weighting, apply_weighting, weighting_response

__all__ = [
    "WEIGHTINGS",
    "Weighting",
    "apply_weighting",
    "harmonic_acceleration",
    "mtvv",
    "periodic_acceleration",
    "rms",
    "running_rms",
    "vdv",
    "weighting_response",
]
