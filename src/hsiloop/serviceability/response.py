"""Responses to loads: the steady state under harmonics, and the exact periodic response of a linear model.

Any accelerance works: a model of the library (``TransferModel.evaluate``, an
empty or occupied ``ClosedLoop``), a crowd (``Crowd.frf``) or a modal
structure (``ModalStructure.accelerance``), given as a function of s.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

from ..errors import HsiloopError
from ..models import TransferModel
from .weighting import weighting_response

__all__ = [
    "HistoryBand",
    "harmonic_acceleration",
    "periodic_acceleration",
    "transient_acceleration",
    "transient_blocks",
]

Accelerance = Callable[[NDArray[np.complex128]], NDArray[np.complex128]]


@dataclass(frozen=True)
class HistoryBand:
    """An acceleration time history over posterior draws: its median and central interval at each time.

    Parameters
    ----------
    time_s : tuple of float
        Times from the force's first sample [s].
    lower, median, upper : tuple of float
        The draws' quantiles at each time [m/s^2] (2.5 %, 50 %, 97.5 % for a 95 % band).
    """

    time_s: tuple[float, ...]
    lower: tuple[float, ...]
    median: tuple[float, ...]
    upper: tuple[float, ...]

    @classmethod
    def of(cls, histories: NDArray[np.float64], sampling_rate_hz: float, *, probability: float = 0.95) -> HistoryBand:
        """The band of histories (n_draws, n_samples), sampled at ``sampling_rate_hz``.

        Parameters
        ----------
        histories : ndarray, shape (n_draws, n_samples)
        sampling_rate_hz : float
        probability : float
            The central interval's probability.

        Returns
        -------
        HistoryBand
        """
        a = np.atleast_2d(np.asarray(histories, dtype=float))
        q = 50 * (1 - probability), 50.0, 50 * (1 + probability)
        lo, mid, hi = np.percentile(a, q, axis=0)
        t = np.arange(a.shape[1]) / float(sampling_rate_hz)
        return cls(tuple(t.tolist()), tuple(lo.tolist()), tuple(mid.tolist()), tuple(hi.tolist()))


def harmonic_acceleration(
    accelerance: Accelerance, frequency_hz: ArrayLike, force_amplitude_n: ArrayLike
) -> NDArray[np.float64]:
    """Steady-state acceleration amplitudes [m/s^2] of harmonic forces (one per frequency), each alone.

    |a| = |H(i 2 pi f)| F: at an SDOF's resonance F / (2 zeta m).

    Parameters
    ----------
    accelerance : callable
        H(s): complex accelerance [1/kg] at an array of Laplace points (e.g. a model's frequency response, or a crowd's occupied FRF).
    frequency_hz : array_like
        The forces' frequencies [Hz].
    force_amplitude_n : array_like
        The forces' amplitudes [N], broadcast against ``frequency_hz``.

    Returns
    -------
    ndarray
        Acceleration amplitudes [m/s^2], one per frequency.
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    force = np.broadcast_to(np.asarray(force_amplitude_n, dtype=float), f.shape)
    if not (np.all(np.isfinite(f)) and np.all(f > 0) and np.all(np.isfinite(force))):
        raise HsiloopError("harmonic_acceleration: frequencies must be finite and > 0, forces finite")
    return np.abs(np.asarray(accelerance(2j * np.pi * f))) * np.abs(force)


def periodic_acceleration(accelerance: Accelerance, force_n: ArrayLike, sampling_rate_hz: float) -> NDArray[np.float64]:
    """The steady-state acceleration under a force that repeats with the record's length (one period given).

    Exact for a linear model: each harmonic k / T of the record is multiplied
    by the accelerance there (the mean force, at 0 Hz, gives no acceleration).

    Parameters
    ----------
    accelerance : callable
        H(s): complex accelerance [1/kg] at an array of Laplace points (e.g. a model's frequency response, or a crowd's occupied FRF).
    force_n : array_like, shape (n_samples,)
        One period of the force [N], four samples or more.
    sampling_rate_hz : float
        Samples per second of ``force_n``.

    Returns
    -------
    ndarray, shape (n_samples,)
        One period of the steady-state acceleration [m/s^2].
    """
    force = np.asarray(force_n, dtype=float)
    if force.ndim != 1 or force.size < 4 or not np.all(np.isfinite(force)):
        raise HsiloopError("periodic_acceleration: expected one period of a finite force, four samples or more")
    if not (np.isfinite(sampling_rate_hz) and sampling_rate_hz > 0):
        raise HsiloopError(f"periodic_acceleration: sampling_rate_hz must be > 0, received {sampling_rate_hz!r}")
    spectrum = np.fft.rfft(force)
    f = np.fft.rfftfreq(force.size, 1.0 / sampling_rate_hz)
    h = np.zeros(f.size, dtype=complex)
    h[1:] = accelerance((2j * np.pi * f[1:]).astype(complex))
    return np.fft.irfft(spectrum * h, force.size)


#: Draws evaluated at once by :func:`transient_acceleration` (their spectra stay a few tens of megabytes).
_TRANSIENT_BLOCK = 64
#: Longest padded record :func:`transient_acceleration` builds (2**24 samples: 128 MiB per spectrum row block).
_MAX_TRANSIENT_SAMPLES = 2**24


def transient_acceleration(
    model: TransferModel,
    force_n: ArrayLike,
    sampling_rate_hz: float,
    *,
    theta: ArrayLike | None = None,
    ring_down_s: float | None = None,
    weighting: str | None = None,
) -> NDArray[np.float64]:
    """The acceleration under a transient force (zero before and after the samples), for every draw.

    The response is the inverse FFT of H(i omega) F(omega) (times the weighting's W(i omega), if one is
    asked for: the same FFT) over the record padded with zeros for the response to ring down: by default
    seven times the slowest decay time 1 / min|Re p| over the draws' poles (what is left then is below
    e^-7 = 0.1 % of the response, the wrap-around error of the circular convolution).

    Parameters
    ----------
    model : TransferModel
        The accelerance at the response point (stable for every draw).
    force_n : array_like, shape (n_samples,)
        The force [N].
    sampling_rate_hz : float
        Samples per second.
    theta : array_like, shape (n_draws, n_params), optional
        Posterior draws (default: the model's stored values).
    ring_down_s : float, optional
        How long after the force the response is followed [s].
    weighting : {"Wb", "Wk", "Wd"}, optional
        Return the frequency-weighted acceleration (ISO 2631-1, BS 6841).

    Returns
    -------
    ndarray, shape (n_draws, n_samples + n_ring_down), or (n_samples + n_ring_down,) for one vector
        The acceleration [m/s^2] from the force's first sample on.
    """
    blocks, n_draws, keep, single = transient_blocks(
        model, force_n, sampling_rate_hz, theta=theta, ring_down_s=ring_down_s, weighting=weighting
    )
    out = np.empty((n_draws, keep))
    for rows, history in blocks:
        out[rows] = history
    return out[0] if single else out


def transient_blocks(
    model: TransferModel,
    force_n: ArrayLike,
    sampling_rate_hz: float,
    *,
    theta: ArrayLike | None = None,
    ring_down_s: float | None = None,
    weighting: str | None = None,
) -> tuple[Iterator[tuple[slice, NDArray[np.float64]]], int, int, bool]:
    """:func:`transient_acceleration` a block of draws at a time, for measures that need no more at once.

    A thousand draws of a lightly damped structure ring down for minutes: their
    histories together are gigabytes, one block a few tens of megabytes.

    Parameters
    ----------
    model, force_n, sampling_rate_hz, theta, ring_down_s, weighting
        As :func:`transient_acceleration`; the input is checked before this returns.

    Returns
    -------
    blocks : iterator of (slice, ndarray of shape (n_block, n_samples + n_ring_down))
        The draws' rows and their histories [m/s^2], in order.
    n_draws : int
    n_samples : int
        Samples per history (the force's and the ring-down's).
    single : bool
        Whether ``theta`` was one vector.
    """
    force = np.asarray(force_n, dtype=float)
    if force.ndim != 1 or force.size < 4 or not np.all(np.isfinite(force)):
        raise HsiloopError("transient_acceleration: expected a finite force of four samples or more")
    if not (np.isfinite(sampling_rate_hz) and sampling_rate_hz > 0):
        raise HsiloopError(f"transient_acceleration: sampling_rate_hz must be > 0, received {sampling_rate_hz!r}")
    batch, single = model.as_batch(theta)
    if ring_down_s is None:
        poles = np.atleast_2d(model.poles(batch, check=False))
        decay = np.where(np.isfinite(poles), -poles.real, np.inf)
        if np.any(decay <= 0):
            bad = int(np.flatnonzero(np.any(decay <= 0, axis=1))[0])
            raise HsiloopError(f"transient_acceleration: draw {bad} is not stable; its response never rings down")
        ring_down_s = 7.0 / float(np.min(decay))
    if not (np.isfinite(ring_down_s) and ring_down_s >= 0):
        raise HsiloopError(f"transient_acceleration: ring_down_s must be >= 0, received {ring_down_s!r}")
    keep = force.size + int(np.ceil(ring_down_s * sampling_rate_hz))
    if keep > _MAX_TRANSIENT_SAMPLES:
        raise HsiloopError(
            f"transient_acceleration: {keep} samples would be needed for the response to ring down "
            f"({ring_down_s:.3g} s at {sampling_rate_hz:g} Hz); give a shorter ring_down_s or a lower rate"
        )
    n_fft = sp_fft.next_fast_len(keep, real=True)
    frequency = np.fft.rfftfreq(n_fft, 1.0 / sampling_rate_hz)
    spectrum = np.fft.rfft(force, n_fft)
    if weighting is not None:
        spectrum = spectrum * weighting_response(weighting, frequency)
    s = 2j * np.pi * frequency

    def blocks() -> Iterator[tuple[slice, NDArray[np.float64]]]:
        for start in range(0, batch.shape[0], _TRANSIENT_BLOCK):
            rows = slice(start, min(start + _TRANSIENT_BLOCK, batch.shape[0]))
            h = np.atleast_2d(model.evaluate(s, batch[rows], check=False))
            yield rows, np.fft.irfft(h * spectrum[None, :], n_fft, axis=1)[:, :keep]

    return blocks(), batch.shape[0], keep, single
