"""The response factor of floors: a weighted acceleration against the base curve, and its limits by use.

The response factor R of ISO 10137 (after ISO 2631-2:1989 and BS 6472) is a
vertical r.m.s. acceleration divided by the base curve, the threshold of
perception, at its frequency. Through the frequency weighting the base
curve's shape is already in the acceleration (the weighting is flat, near 1,
over the base curve's most sensitive band of 4-8 Hz and falls where the curve
rises), so R is the weighted r.m.s. over the base curve's value in that band,

    R = a_w,rms / 0.005 m/s^2,

the route of the Steel Construction Institute's P354 (Smith, Hicks and
Devine, *Design of floors for vibration: a new approach*, 2007), here with
the vertical weighting Wb. For a periodic load a_w,rms is the
steady state's weighted r.m.s.; for a transient one, its MTVV (the largest
1 s running r.m.s., ISO 2631-1).

A floor meets a use when R is below that use's multiplying factor. The
factors below are the recommended limits after BS 6472-1:2008 and P354,
tabulated as MTVV limits of 0.005, 0.010, 0.020 and 0.040 m/s^2 (hospital,
residential, office, workshop), i.e. R = 1, 2, 4 and 8. Other guides differ
(the Concrete Centre's CCIP-016, for instance, allows a general office more
than a high-quality one), and a residential floor's factor is often given
as a range: a study that follows another guide states its own limit
(``limit_response_factor``) and cites it.

The base curve's own shape outside 4-8 Hz (and the horizontal curve) is not
shipped: the weighting carries it, and its published formulas could not be
checked here.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError

__all__ = [
    "BASE_CURVE_RMS_M_S2",
    "RESPONSE_FACTOR_LIMITS",
    "RESPONSE_FACTOR_SOURCE",
    "response_factor",
    "response_factor_limit",
]

#: The vertical base curve's r.m.s. acceleration over its most sensitive band (4-8 Hz) [m/s^2].
BASE_CURVE_RMS_M_S2 = 0.005

#: Multiplying factors (the largest response factor a use accepts), continuous vibration.
RESPONSE_FACTOR_LIMITS = MappingProxyType({"hospital": 1.0, "residential": 2.0, "office": 4.0, "workshop": 8.0})

#: Where :data:`RESPONSE_FACTOR_LIMITS` come from, as the report cites it.
RESPONSE_FACTOR_SOURCE = (
    "response factor R = a_w,rms / 0.005 m/s^2 (Wb, SCI P354, 2007); limits after BS 6472-1:2008 and "
    "SCI P354: hospital 1, residential 2, office 4, workshop 8"
)


def response_factor(weighted_rms_m_s2: ArrayLike) -> NDArray[np.float64]:
    """The response factor R of weighted r.m.s. accelerations (vertical, Wb-weighted).

    Parameters
    ----------
    weighted_rms_m_s2 : array_like
        Frequency-weighted r.m.s. accelerations [m/s^2] (a transient's MTVV).

    Returns
    -------
    ndarray
        R, the acceleration over the base curve's 0.005 m/s^2 (1: the threshold of perception).

    Examples
    --------
    >>> float(response_factor(0.02))
    4.0
    """
    a = np.asarray(weighted_rms_m_s2, dtype=float)
    if not np.all(np.isfinite(a) & (a >= 0)):
        raise HsiloopError("response_factor: expected finite weighted r.m.s. accelerations >= 0 [m/s^2]")
    return a / BASE_CURVE_RMS_M_S2


def response_factor_limit(use: str) -> float:
    """The multiplying factor of a floor's use: the largest response factor it accepts.

    Parameters
    ----------
    use : {"hospital", "residential", "office", "workshop"}
        The floor's use (:data:`RESPONSE_FACTOR_LIMITS`).

    Returns
    -------
    float

    Examples
    --------
    >>> response_factor_limit("office")
    4.0
    """
    if use not in RESPONSE_FACTOR_LIMITS:
        raise HsiloopError(
            f"response_factor_limit: use must be one of {', '.join(RESPONSE_FACTOR_LIMITS)}, received {use!r}"
        )
    return RESPONSE_FACTOR_LIMITS[use]
