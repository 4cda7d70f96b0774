"""Serviceability with occupants: the human-response weightings and vibration measures (ISO 2631-1, BS 6841).

Built so far: the frequency weightings Wk, Wd, Wb as the standards' analogue filters and the r.m.s.,
running r.m.s., MTVV and VDV; loads, responses and the verdict with uncertainty are still to come.
"""

from .measures import mtvv, rms, running_rms, vdv
from .weighting import WEIGHTINGS, Weighting, apply_weighting, weighting_response

__all__ = ["WEIGHTINGS", "Weighting", "apply_weighting", "mtvv", "rms", "running_rms", "vdv", "weighting_response"]
