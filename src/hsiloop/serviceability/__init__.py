"""Serviceability with occupants: the human-response weightings and vibration measures (ISO 2631-1, BS 6841).

The frequency weightings Wk, Wd, Wb as the standards' analogue filters; the r.m.s., running r.m.s.,
MTVV and VDV; the response factor against the base curve and its limits by floor use (:mod:`.limits`);
the steady-state, periodic and transient responses of any accelerance; periodic loads as Fourier series
(:class:`HarmonicLoad`, the factors the user's) and transient ones (:class:`TransientLoad`); and the check
of a load case over posterior draws against a limit, with the probability of exceeding it and the
occupants-as-masses case beside it (:func:`serviceability_check`, :func:`transient_check`). Jumping is
shipped as the half-sine pulse train's harmonics (:meth:`HarmonicLoad.jumping`), a derivation. The study
file's ``[[serviceability]]`` and ``hsiloop serviceability`` run it on calibrated models. Not shipped: the
guides' tabulated load factors and crowd rules (UK NA to BS EN 1991-2, IStructE 2008), which could not be
checked here against the published documents; a study gives its own and cites them.
"""

from .check import (
    HISTORY_AFTER_S,
    MEASURES,
    TRANSIENT_MEASURES,
    VERTICAL_WEIGHTINGS,
    Exceedance,
    LoadResponse,
    ServiceabilityCheck,
    exceedance,
    load_response,
    mass_only,
    measure_unit,
    serviceability_check,
    transient_check,
)
from .limits import (
    BASE_CURVE_RMS_M_S2,
    RESPONSE_FACTOR_LIMITS,
    RESPONSE_FACTOR_SOURCE,
    response_factor,
    response_factor_limit,
)
from .loads import HarmonicLoad, TransientLoad, half_sine_pulse_factors, jumping_source
from .measures import mtvv, rms, running_rms, vdv
from .response import (
    HistoryBand,
    harmonic_acceleration,
    periodic_acceleration,
    transient_acceleration,
    transient_blocks,
)
from .weighting import WEIGHTINGS, Weighting, apply_weighting, weighting_response

__all__ = [
    "BASE_CURVE_RMS_M_S2",
    "HISTORY_AFTER_S",
    "MEASURES",
    "RESPONSE_FACTOR_LIMITS",
    "RESPONSE_FACTOR_SOURCE",
    "TRANSIENT_MEASURES",
    "VERTICAL_WEIGHTINGS",
    "WEIGHTINGS",
    "Exceedance",
    "HarmonicLoad",
    "HistoryBand",
    "LoadResponse",
    "ServiceabilityCheck",
    "TransientLoad",
    "Weighting",
    "apply_weighting",
    "exceedance",
    "half_sine_pulse_factors",
    "harmonic_acceleration",
    "jumping_source",
    "load_response",
    "mass_only",
    "measure_unit",
    "mtvv",
    "periodic_acceleration",
    "response_factor",
    "response_factor_limit",
    "rms",
    "running_rms",
    "serviceability_check",
    "transient_acceleration",
    "transient_blocks",
    "transient_check",
    "vdv",
    "weighting_response",
]
