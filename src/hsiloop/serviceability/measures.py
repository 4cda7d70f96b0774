"""Vibration measures of ISO 2631-1:1997: r.m.s., running r.m.s. (1 s), MTVV and VDV of a weighted acceleration."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError

__all__ = ["mtvv", "rms", "running_rms", "vdv"]

#: Samples per block of histories in :func:`mtvv` (8 MB of doubles: the cumulative sums stay in cache-sized pieces).
_BLOCK_SAMPLES = 1 << 20


def _check(a: ArrayLike, rate: float) -> NDArray[np.float64]:
    x = np.asarray(a, dtype=float)
    if x.shape[-1] < 1 or not np.all(np.isfinite(x)):
        raise HsiloopError("expected a finite acceleration time history")
    if not (np.isfinite(rate) and rate > 0):
        raise HsiloopError(f"sampling_rate_hz must be > 0, received {rate!r}")
    return x


def rms(acceleration: ArrayLike, sampling_rate_hz: float) -> NDArray[np.float64]:
    """[1/T int a^2 dt]^(1/2) over the whole record (eq. 1), along the last axis.

    Parameters
    ----------
    acceleration : array_like, shape (..., n_samples)
        Acceleration time histories [m/s^2] (weighted for a human-response measure), time along the last axis.
    sampling_rate_hz : float
        Samples per second.

    Returns
    -------
    ndarray
        The r.m.s. of each history [m/s^2], shape (...).
    """
    a = _check(acceleration, sampling_rate_hz)
    return np.sqrt(np.mean(a**2, axis=-1))


def running_rms(
    acceleration: ArrayLike, sampling_rate_hz: float, *, integration_time_s: float = 1.0
) -> NDArray[np.float64]:
    """The running r.m.s. with linear integration over the last ``integration_time_s`` (eq. 2, tau = 1 s).

    Values start once a whole window is available: shape (..., n - window + 1).

    Parameters
    ----------
    acceleration : array_like, shape (..., n_samples)
        Acceleration time histories [m/s^2] (weighted for a human-response measure), time along the last axis.
    sampling_rate_hz : float
        Samples per second.
    integration_time_s : float
        Length of the running window [s] (ISO 2631-1's 1 s).

    Returns
    -------
    ndarray, shape (..., n_samples - window + 1)
        The running r.m.s. [m/s^2] at the end of each whole window.
    """
    a = _check(acceleration, sampling_rate_hz)
    window = round(integration_time_s * sampling_rate_hz)
    if not 1 <= window <= a.shape[-1]:
        raise HsiloopError(
            f"running_rms: the {integration_time_s:g} s window must fit the record "
            f"({a.shape[-1] / sampling_rate_hz:g} s)"
        )
    c = np.cumsum(np.concatenate([np.zeros(a.shape[:-1] + (1,)), a**2], axis=-1), axis=-1)
    return np.sqrt(np.maximum(c[..., window:] - c[..., :-window], 0.0) / window)


def mtvv(acceleration: ArrayLike, sampling_rate_hz: float, *, integration_time_s: float = 1.0) -> NDArray[np.float64]:
    """The maximum transient vibration value: the largest running r.m.s. (eq. 3).

    Parameters
    ----------
    acceleration : array_like, shape (..., n_samples)
        Acceleration time histories [m/s^2] (weighted for a human-response measure), time along the last axis.
    sampling_rate_hz : float
        Samples per second.
    integration_time_s : float
        Length of the running window [s] (ISO 2631-1's 1 s).

    Returns
    -------
    ndarray
        The MTVV of each history [m/s^2], shape (...).

    Notes
    -----
    The same window sums as :func:`running_rms`, with the square root taken
    once, of the largest, and a block of histories at a time: the running
    r.m.s. of a thousand minutes-long ring-downs is gigabytes of temporaries.
    """
    a = _check(acceleration, sampling_rate_hz)
    window = round(integration_time_s * sampling_rate_hz)
    n = a.shape[-1]
    if not 1 <= window <= n:
        raise HsiloopError(
            f"mtvv: the {integration_time_s:g} s window must fit the record ({n / sampling_rate_hz:g} s)"
        )
    flat = a.reshape(-1, n)
    largest = np.empty(flat.shape[0])
    rows = max(1, _BLOCK_SAMPLES // n)
    for start in range(0, flat.shape[0], rows):
        c = np.cumsum(np.square(flat[start : start + rows]), axis=1)
        sums = c[:, window - 1 :]
        sums[:, 1:] -= c[:, : n - window]
        largest[start : start + rows] = np.max(sums, axis=1)
    return np.sqrt(np.maximum(largest, 0.0) / window).reshape(a.shape[:-1])


def vdv(acceleration: ArrayLike, sampling_rate_hz: float) -> NDArray[np.float64]:
    """The fourth-power vibration dose value [int a^4 dt]^(1/4) [m/s^1.75] (eq. 5).

    Parameters
    ----------
    acceleration : array_like, shape (..., n_samples)
        Acceleration time histories [m/s^2] (weighted for a human-response measure), time along the last axis.
    sampling_rate_hz : float
        Samples per second.

    Returns
    -------
    ndarray
        The VDV of each history [m/s^1.75], shape (...).
    """
    a = _check(acceleration, sampling_rate_hz)
    return (np.sum(a**4, axis=-1) / sampling_rate_hz) ** 0.25
