"""Periodic loads as Fourier series: walking, jumping, bobbing, or any measured pacing force.

A person's periodic force is ``F(t) = sum_k F_k sin(2 pi k f t + phi_k)`` with
``F_k = alpha_k G``: ``G`` the person's weight [N], ``f`` the pacing frequency
and ``alpha_k`` the dynamic load factor of harmonic ``k``. The design guides
give the factors (and, for crowds, how they are reduced for coordination):
the UK National Annex to BS EN 1991-2 for walking and jogging, the IStructE
(2008) grandstand guidance for jumping and bobbing. Those tables are not
shipped (their curves and tables could not be checked against the published
documents here); a user gives the factors of the guide that applies, with
its name in ``source``, and every check reports it.

One load model is shipped because it is a derivation, not a table: jumping
as a train of half-sine pulses (Bachmann and Ammann, *Vibrations in
structures induced by man and machines*, IABSE 1987; the model behind the
jumping loads of BS 6399-1 and of the grandstand guidance). Each jump presses
on the floor for a share ``a`` of the period (the contact ratio) with
``G k_p sin(pi t / t_p)``, ``k_p = pi / (2 a)`` so that the mean force is the
weight; its harmonics have the factors ``|2 cos(n pi a) / (1 - (2 n a)^2)|``
(:func:`half_sine_pulse_factors`, checked against the FFT of the pulse train).
The contact ratio is the user's (and the guide's) choice; a crowd's loss of
coordination is not in it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import HsiloopError

__all__ = ["HarmonicLoad", "TransientLoad", "half_sine_pulse_factors", "jumping_source"]


def jumping_source(contact_ratio: float) -> str:
    """The jumping load model's citation, as loads and reports give it.

    Parameters
    ----------
    contact_ratio : float
        The half-sine pulse train's contact ratio.

    Returns
    -------
    str
    """
    return f"half-sine pulses, contact ratio {float(contact_ratio):g} (Bachmann and Ammann 1987)"


def half_sine_pulse_factors(contact_ratio: float, n_harmonics: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Dynamic load factors and phases of a train of half-sine pulses of mean 1 (a person jumping).

    Parameters
    ----------
    contact_ratio : float
        The share of each period in contact with the floor, 0 < a <= 1
        (t_p / T_p; with 1 the force never leaves the floor).
    n_harmonics : int
        Harmonics returned, 1 or more.

    Returns
    -------
    factors : ndarray, shape (n_harmonics,)
        Harmonic n's amplitude over the weight, ``|2 cos(n pi a) / (1 - (2 n a)^2)|`` (pi / 2 where
        ``2 n a = 1``).
    phases_rad : ndarray, shape (n_harmonics,)
        Their phases in the sine series of :class:`HarmonicLoad`, with the pulse starting at t = 0.

    Examples
    --------
    >>> factors, _ = half_sine_pulse_factors(0.5, 3)
    >>> [round(float(f), 4) for f in factors]
    [1.5708, 0.6667, 0.0]
    """
    a = float(contact_ratio)
    if not (np.isfinite(a) and 0.0 < a <= 1.0):
        raise HsiloopError(f"half_sine_pulse_factors: contact_ratio must be in (0, 1], received {contact_ratio!r}")
    if not (isinstance(n_harmonics, (int, np.integer)) and n_harmonics >= 1):
        raise HsiloopError(f"half_sine_pulse_factors: n_harmonics must be an integer >= 1, received {n_harmonics!r}")
    n = np.arange(1, int(n_harmonics) + 1, dtype=float)
    # The pulse's complex Fourier coefficient over the weight: c_n = k_p w (1 + e^(-i 2 pi n a)) / (w^2 - b^2)
    # with w = pi / a, b = 2 pi n; where b = w (2 n a = 1) its limit, k_p a / (2 i).
    k_p, w, b = np.pi / (2 * a), np.pi / a, 2 * np.pi * n
    resonant = np.isclose(2 * n * a, 1.0, rtol=0.0, atol=1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(resonant, k_p * a / 2j, k_p * w * (1 + np.exp(-1j * b * a)) / (w**2 - b**2))
    # 2 Re(c_n e^(i 2 pi n f t)) = 2 |c_n| sin(2 pi n f t + arg c_n + pi / 2).
    factors = 2 * np.abs(c)
    phases = np.where(factors > 1e-12, np.angle(c) + np.pi / 2, 0.0)
    return factors, np.mod(phases + np.pi, 2 * np.pi) - np.pi


@dataclass(frozen=True)
class HarmonicLoad:
    """A periodic force: harmonics of a fundamental frequency, with amplitudes and phases.

    Parameters
    ----------
    name : str
        The load case ("walking at 2.0 Hz").
    frequency_hz : float
        The fundamental (pacing) frequency [Hz].
    amplitudes_n : tuple of float
        The amplitude of harmonic k = 1, 2, ... [N].
    phases_rad : tuple of float
        The phase of each harmonic [rad]; empty: all zero (sine series). Phases
        change the peak of the response, not its r.m.s.
    source : str
        Where the factors come from (a guide and its table).

    Examples
    --------
    >>> load = HarmonicLoad.from_factors("walking", weight_n=700.0, frequency_hz=2.0, factors=(0.4, 0.1))
    >>> load.amplitudes_n
    (280.0, 70.0)
    """

    name: str
    frequency_hz: float
    amplitudes_n: tuple[float, ...]
    phases_rad: tuple[float, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise HsiloopError(
                f"HarmonicLoad: frequency_hz must be a finite number > 0, received {self.frequency_hz!r}"
            )
        amplitudes = np.asarray(self.amplitudes_n, dtype=float)
        if (
            amplitudes.ndim != 1
            or amplitudes.size == 0
            or not np.all(np.isfinite(amplitudes))
            or np.any(amplitudes < 0)
        ):
            raise HsiloopError(
                f"HarmonicLoad: amplitudes_n must be one or more finite amplitudes >= 0, received {self.amplitudes_n!r}"
            )
        if self.phases_rad and (len(self.phases_rad) != amplitudes.size or not np.all(np.isfinite(self.phases_rad))):
            raise HsiloopError(
                f"HarmonicLoad: phases_rad must give one finite phase per harmonic ({amplitudes.size}), "
                f"received {self.phases_rad!r}"
            )

    @classmethod
    def from_factors(
        cls,
        name: str,
        *,
        weight_n: float,
        frequency_hz: float,
        factors: Sequence[float],
        phases_rad: Sequence[float] = (),
        source: str = "",
    ) -> HarmonicLoad:
        """A person's load from dynamic load factors: F_k = alpha_k G.

        Parameters
        ----------
        name : str
            The load case.
        weight_n : float
            The person's weight G [N] (mass times 9.81 m/s^2).
        frequency_hz : float
            The pacing frequency [Hz].
        factors : sequence of float
            The dynamic load factor alpha_k of each harmonic.
        phases_rad : sequence of float
            The phases (empty: all zero).
        source : str
            The guide and table the factors come from.

        Returns
        -------
        HarmonicLoad
        """
        if not (np.isfinite(weight_n) and weight_n > 0):
            raise HsiloopError(f"HarmonicLoad: weight_n must be a finite number > 0, received {weight_n!r}")
        return cls(
            name,
            float(frequency_hz),
            tuple(float(a) * float(weight_n) for a in factors),
            tuple(float(p) for p in phases_rad),
            source,
        )

    @classmethod
    def jumping(
        cls,
        name: str,
        *,
        weight_n: float,
        frequency_hz: float,
        contact_ratio: float,
        n_harmonics: int = 3,
        source: str = "",
    ) -> HarmonicLoad:
        """A person jumping: the half-sine pulse train's harmonics (:func:`half_sine_pulse_factors`).

        Parameters
        ----------
        name : str
            The load case.
        weight_n : float
            The person's weight G [N].
        frequency_hz : float
            The jumping frequency [Hz].
        contact_ratio : float
            The share of each period on the floor (e.g. the guide's for the activity).
        n_harmonics : int
            Harmonics kept.
        source : str
            Where the contact ratio comes from; the model's own source is added.

        Returns
        -------
        HarmonicLoad

        Examples
        --------
        >>> load = HarmonicLoad.jumping("jumping", weight_n=700.0, frequency_hz=2.0, contact_ratio=0.5)
        >>> [round(a, 1) for a in load.amplitudes_n]
        [1099.6, 466.7, 0.0]
        """
        factors, phases = half_sine_pulse_factors(contact_ratio, n_harmonics)
        model = jumping_source(contact_ratio)
        return cls.from_factors(
            name,
            weight_n=weight_n,
            frequency_hz=frequency_hz,
            factors=tuple(factors),
            phases_rad=tuple(phases),
            source="; ".join(s for s in (source, model) if s),
        )

    @property
    def harmonics_hz(self) -> NDArray[np.float64]:
        """The frequency of each harmonic [Hz]: k f for k = 1, 2, ..."""
        return self.frequency_hz * np.arange(1, len(self.amplitudes_n) + 1, dtype=float)

    @property
    def phases(self) -> NDArray[np.float64]:
        """Each harmonic's phase [rad] (zeros when none were given)."""
        return np.asarray(self.phases_rad, dtype=float) if self.phases_rad else np.zeros(len(self.amplitudes_n))

    def force(self, time_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The force [N] at the times ``time_s`` [s].

        Parameters
        ----------
        time_s : ndarray
            Times [s].

        Returns
        -------
        ndarray
            The force, the shape of ``time_s``.
        """
        t = np.asarray(time_s, dtype=float)
        arg = 2 * np.pi * self.harmonics_hz[:, None] * t.reshape(1, -1) + self.phases[:, None]
        return (np.asarray(self.amplitudes_n)[:, None] * np.sin(arg)).sum(axis=0).reshape(t.shape)


@dataclass(frozen=True)
class TransientLoad:
    """A force time history (a footfall, a jump, a measured record), zero before and after it.

    Parameters
    ----------
    name : str
        The load case.
    force_n : tuple of float
        The force samples [N].
    sampling_rate_hz : float
        Samples per second.
    source : str
        Where the record or its model comes from.
    """

    name: str
    force_n: tuple[float, ...]
    sampling_rate_hz: float
    source: str = ""

    def __post_init__(self) -> None:
        force = np.asarray(self.force_n, dtype=float)
        if force.ndim != 1 or force.size < 4 or not np.all(np.isfinite(force)):
            raise HsiloopError("TransientLoad: force_n must hold four or more finite samples")
        if not (np.isfinite(self.sampling_rate_hz) and self.sampling_rate_hz > 0):
            raise HsiloopError(
                f"TransientLoad: sampling_rate_hz must be a finite number > 0, received {self.sampling_rate_hz!r}"
            )

    @classmethod
    def from_array(
        cls, name: str, force_n: NDArray[np.float64], sampling_rate_hz: float, *, source: str = ""
    ) -> TransientLoad:
        """A transient load from an array of samples (a record's force channel, say).

        Parameters
        ----------
        name : str
            The load case.
        force_n : ndarray, shape (n_samples,)
            The force [N].
        sampling_rate_hz : float
            Samples per second.
        source : str
            Where it comes from.

        Returns
        -------
        TransientLoad
        """
        return cls(
            name, tuple(float(v) for v in np.asarray(force_n, dtype=float).reshape(-1)), float(sampling_rate_hz), source
        )
