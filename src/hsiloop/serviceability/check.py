"""The serviceability check with uncertainty: a load's response over posterior draws, against a limit.

For a periodic load (:class:`~.loads.HarmonicLoad`) the steady-state
acceleration at the measured point is exact for a linear model: harmonic k
of amplitude F_k gives ``A_k = |H(i 2 pi k f)| F_k`` with phase ``arg H``, so

- the peak is the largest value of ``sum_k A_k sin(2 pi k f t + phi_k + arg H_k)``
  over one period (sampled at 64 points per period of the highest harmonic:
  within 0.12 % of the exact peak),
- the r.m.s. is ``sqrt(sum_k A_k^2 / 2)``, and the frequency-weighted r.m.s.
  (ISO 2631-1 Wk or Wd, BS 6841 Wb) ``sqrt(sum_k |W(k f)|^2 A_k^2 / 2)``.

Every posterior draw of the model gives one value, all draws in one batch
(``TransferModel.evaluate``). With a range of pacing frequencies the value of
a draw is its largest over the range: the resonance search the design guides
ask for. The probability of exceeding a limit is the share of draws above it,
with its Monte Carlo standard error; the verdict says "meets" or "exceeds"
only when that probability is clearly below or above the chosen risk, and
"cannot tell" otherwise. The same load on the structure with the occupants as
masses only (:func:`mass_only`) goes beside it: what the occupants' damping
changes.

The response factor (``measure="response_factor"``, :mod:`.limits`) is the
weighted r.m.s. (a transient's MTVV) over the base curve's 0.005 m/s^2; its
limits by floor use are shipped with their source. Other limits are the
user's (a guide's, cited in the report).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import HsiloopError
from ..models import ClosedLoop, Mass, TransferModel
from .limits import response_factor
from .loads import HarmonicLoad, TransientLoad
from .measures import mtvv, vdv
from .response import HistoryBand, transient_blocks
from .weighting import WEIGHTINGS, weighting_response

__all__ = [
    "HISTORY_AFTER_S",
    "MEASURES",
    "TRANSIENT_MEASURES",
    "VERTICAL_WEIGHTINGS",
    "Exceedance",
    "LoadResponse",
    "ServiceabilityCheck",
    "exceedance",
    "load_response",
    "mass_only",
    "measure_unit",
    "serviceability_check",
    "transient_check",
]

#: The response measures of a periodic load's check.
MEASURES = ("peak", "rms", "weighted_rms", "response_factor")
#: The response measures of a transient load's check, each of the weighted acceleration (ISO 2631-1).
TRANSIENT_MEASURES = ("peak", "mtvv", "vdv", "response_factor")
#: The weightings of vertical vibration, which the response factor's base curve is for.
VERTICAL_WEIGHTINGS = ("Wb", "Wk")
#: How long after a transient force its checks keep the draws' history band [s].
HISTORY_AFTER_S = 3.0
#: Points of a history band kept at most.
_HISTORY_POINTS = 1000


@dataclass(frozen=True)
class LoadResponse:
    """The steady-state response to one load, for every draw.

    Parameters
    ----------
    load : HarmonicLoad
        The load (its pacing frequency the one that gave each draw's value when a range was searched).
    pacing_hz : ndarray, shape (n_draws,)
        The pacing frequency that gave each draw's value (the load's own without a search).
    peak_m_s2, rms_m_s2, weighted_rms_m_s2 : ndarray, shape (n_draws,)
        Peak, r.m.s. and weighted r.m.s. acceleration [m/s^2].
    weighting : str
        The weighting of ``weighted_rms_m_s2``.
    harmonic_amplitudes_m_s2 : ndarray, shape (n_draws, n_harmonics)
        The steady-state acceleration amplitude of each harmonic [m/s^2] (unweighted), at each draw's
        pacing frequency: |H(i 2 pi k f)| F_k.
    """

    load: HarmonicLoad
    pacing_hz: NDArray[np.float64]
    peak_m_s2: NDArray[np.float64]
    rms_m_s2: NDArray[np.float64]
    weighted_rms_m_s2: NDArray[np.float64]
    weighting: str
    harmonic_amplitudes_m_s2: NDArray[np.float64]

    def measure(self, name: str) -> NDArray[np.float64]:
        """One measure's values, by name (:data:`MEASURES`).

        Parameters
        ----------
        name : {"peak", "rms", "weighted_rms", "response_factor"}
            The measure (the response factor is the weighted r.m.s. over 0.005 m/s^2, dimensionless).

        Returns
        -------
        ndarray, shape (n_draws,)
        """
        if name not in MEASURES:
            raise HsiloopError(f"LoadResponse: measure must be one of {', '.join(MEASURES)}, received {name!r}")
        if name == "response_factor":
            return response_factor(self.weighted_rms_m_s2)
        return {"peak": self.peak_m_s2, "rms": self.rms_m_s2, "weighted_rms": self.weighted_rms_m_s2}[name]


def load_response(
    model: TransferModel,
    load: HarmonicLoad,
    *,
    theta: ArrayLike | None = None,
    pacing_hz: ArrayLike | None = None,
    weighting: str = "Wb",
    measure: str = "weighted_rms",
) -> LoadResponse:
    """The steady-state response of ``model`` (its stored values, or each draw of ``theta``) to ``load``.

    Parameters
    ----------
    model : TransferModel
        The accelerance at the response point: an empty or occupied structure.
    load : HarmonicLoad
        The periodic force at the same point.
    theta : array_like, shape (n_draws, n_params), optional
        Posterior draws of the model's parameters.
    pacing_hz : array_like, optional
        Pacing frequencies to search [Hz]: each draw's response is the largest ``measure`` over them.
    weighting : {"Wb", "Wk", "Wd"}
        The frequency weighting of the weighted r.m.s.
    measure : {"peak", "rms", "weighted_rms"}
        What the search maximises.

    Returns
    -------
    LoadResponse
    """
    if weighting not in WEIGHTINGS:
        raise HsiloopError(f"load_response: weighting must be one of {', '.join(WEIGHTINGS)}, received {weighting!r}")
    if measure not in MEASURES:
        raise HsiloopError(f"load_response: measure must be one of {', '.join(MEASURES)}, received {measure!r}")
    frequencies = np.atleast_1d(np.asarray(load.frequency_hz if pacing_hz is None else pacing_hz, dtype=float))
    if frequencies.ndim != 1 or frequencies.size == 0 or not np.all(np.isfinite(frequencies) & (frequencies > 0)):
        raise HsiloopError(f"load_response: pacing_hz must hold finite frequencies > 0, received {pacing_hz!r}")
    n_harmonics = len(load.amplitudes_n)
    k = np.arange(1, n_harmonics + 1, dtype=float)
    harmonics = (frequencies[:, None] * k[None, :]).reshape(-1)  # (n_pacing * K,)
    h = np.atleast_2d(model.evaluate(2j * np.pi * harmonics, theta))  # (n_draws, n_pacing * K)
    h = h.reshape(h.shape[0], frequencies.size, n_harmonics)
    amplitude = np.abs(h) * np.asarray(load.amplitudes_n)[None, None, :]  # (n_draws, n_pacing, K)
    rms = np.sqrt(0.5 * np.sum(amplitude**2, axis=2))
    w = np.abs(weighting_response(weighting, harmonics)).reshape(frequencies.size, n_harmonics)
    weighted = np.sqrt(0.5 * np.sum((w[None] * amplitude) ** 2, axis=2))
    phase = np.angle(h) + load.phases[None, None, :]
    rows = np.arange(h.shape[0])
    if measure == "peak":
        peak = _peaks(amplitude, phase)
        best = np.argmax(peak, axis=1)
        peak_best = peak[rows, best]
    else:  # the search is by an r.m.s.: the peak is needed at each draw's worst pacing frequency only
        best = np.argmax(rms if measure == "rms" else weighted, axis=1)
        peak_best = _peaks(amplitude[rows, best][:, None, :], phase[rows, best][:, None, :])[:, 0]
    return LoadResponse(
        load, frequencies[best], peak_best, rms[rows, best], weighted[rows, best], weighting, amplitude[rows, best]
    )


def _peaks(amplitude: NDArray[np.float64], phase: NDArray[np.float64]) -> NDArray[np.float64]:
    """The largest |a(t)| over one period of the fundamental, 64 samples per period of the highest harmonic.

    ``amplitude`` and ``phase`` are (n_draws, n_pacing, K); the waves are built a block of draws at a time
    so that the (draws, pacing, samples) temporary stays a few megabytes.
    """
    n_draws, n_pacing, n_harmonics = amplitude.shape
    n_t = 64 * n_harmonics
    angle = 2 * np.pi * np.outer(np.arange(1, n_harmonics + 1), np.arange(n_t) / n_t)  # (K, n_t)
    sin_t, cos_t = np.sin(angle), np.cos(angle)
    out = np.empty((n_draws, n_pacing))
    block = max(1, 2**19 // (n_pacing * n_t))
    for start in range(0, n_draws, block):
        a, p = amplitude[start : start + block], phase[start : start + block]
        wave = (a * np.cos(p)) @ sin_t + (a * np.sin(p)) @ cos_t
        out[start : start + block] = np.max(np.abs(wave), axis=2)
    return out


@dataclass(frozen=True)
class Exceedance:
    """A measure's distribution over draws against a limit.

    Parameters
    ----------
    median, lower, upper : float
        The median and the central 95 % interval of the measure [m/s^2].
    limit : float
        The limit [m/s^2].
    probability : float
        The share of draws above the limit.
    standard_error : float
        Its Monte Carlo standard error, sqrt(p (1 - p) / n) (at least 1 / n).
    n_draws : int
        Draws used.
    verdict : {"meets", "exceeds", "cannot tell"}
        "meets" when the probability is below ``risk`` by two standard errors, "exceeds" when it is above
        ``1 - risk`` by two, "cannot tell" otherwise.
    """

    median: float
    lower: float
    upper: float
    limit: float
    probability: float
    standard_error: float
    n_draws: int
    verdict: str


def exceedance(values: ArrayLike, limit: float, *, risk: float = 0.05) -> Exceedance:
    """The share of ``values`` above ``limit``, its standard error and the verdict.

    Parameters
    ----------
    values : array_like, shape (n_draws,)
        The measure, one value per draw.
    limit : float
        The limit.
    risk : float
        The probability of exceeding that still "meets" (and one minus it, the one that "exceeds").

    Returns
    -------
    Exceedance
    """
    x = np.asarray(values, dtype=float).reshape(-1)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise HsiloopError("exceedance: expected one or more finite values")
    if not (np.isfinite(limit) and limit > 0):
        raise HsiloopError(f"exceedance: the limit must be a finite number > 0, received {limit!r}")
    if not 0 < risk < 0.5:
        raise HsiloopError(f"exceedance: risk must be in (0, 0.5), received {risk!r}")
    p = float(np.mean(x > limit))
    se = max(float(np.sqrt(p * (1 - p) / x.size)), 1.0 / x.size)
    verdict = "meets" if p + 2 * se < risk else "exceeds" if p - 2 * se > 1 - risk else "cannot tell"
    lower, median, upper = (float(v) for v in np.quantile(x, [0.025, 0.5, 0.975]))
    return Exceedance(median, lower, upper, float(limit), p, se, int(x.size), verdict)


@dataclass(frozen=True)
class ServiceabilityCheck:
    """One load case checked: the occupied structure and, beside it, the occupants as masses only.

    Parameters
    ----------
    load : HarmonicLoad
        The load case.
    measure : str
        The measure checked (:data:`MEASURES`).
    weighting : str
        The weighting of a weighted measure.
    occupied : Exceedance
        The occupied model's distribution against the limit.
    mass_only : Exceedance or None
        The same load with the occupants as their masses.
    history, mass_only_history : HistoryBand or None
        A transient load's (weighted) acceleration over the draws, from the force's start to
        :data:`HISTORY_AFTER_S` after its end: occupied, and with the occupants as masses.
    """

    load: HarmonicLoad | TransientLoad
    measure: str
    weighting: str | None
    occupied: Exceedance
    mass_only: Exceedance | None
    history: HistoryBand | None = None
    mass_only_history: HistoryBand | None = None

    def text(self) -> str:
        """The check in words, as the report prints it.

        Returns
        -------
        str
        """
        unit = measure_unit(self.measure)
        label = {"mtvv": "MTVV", "vdv": "VDV", "rms": "r.m.s.", "response_factor": "response factor"}.get(
            self.measure, self.measure
        )
        if self.measure == "weighted_rms":
            what = f"{self.weighting}-weighted r.m.s."
        elif isinstance(self.load, TransientLoad) and self.weighting is not None:
            what = f"{self.weighting}-weighted {label}"
        else:
            what = label

        def line(label: str, e: Exceedance) -> str:
            return (
                f"{label}: {what} {e.median:.3g}{unit and ' ' + unit} (95 % {e.lower:.3g} to {e.upper:.3g}), "
                f"P(> {e.limit:.3g}) = {100 * e.probability:.1f} % ± {100 * e.standard_error:.1f}: {e.verdict}"
            )

        parts = [f"{self.load.name}: " + line("occupied", self.occupied)]
        if self.mass_only is not None:
            parts.append(line("occupants as mass only", self.mass_only))
        if self.load.source:
            parts.append(f"load factors: {self.load.source}")
        return "; ".join(parts)


def measure_unit(measure: str) -> str:
    """The unit of a measure's values and limit ("" for the response factor).

    Parameters
    ----------
    measure : str
        One of :data:`MEASURES` or :data:`TRANSIENT_MEASURES`.

    Returns
    -------
    str
    """
    return {"vdv": "m/s^1.75", "response_factor": ""}.get(measure, "m/s^2")


def mass_only(
    loop: ClosedLoop, masses_kg: Sequence[float], theta: ArrayLike | None = None
) -> tuple[ClosedLoop, NDArray[np.float64]]:
    """The structure of ``loop`` with each occupant replaced by its mass, and its parameter draws.

    Parameters
    ----------
    loop : ClosedLoop
        The occupied model.
    masses_kg : sequence of float
        Each occupant's mass [kg], in the loop's order.
    theta : array_like, shape (n_draws, n_params), optional
        The occupied model's draws (default: its stored values); the structure's columns are kept.

    Returns
    -------
    model : ClosedLoop
        The structure with :class:`~hsiloop.models.Mass` occupants of the same names.
    theta : ndarray, shape (n_draws, n_structure + n_occupants)
        The structure's draws and the masses.
    """
    names = list(loop.occupants)
    if len(masses_kg) != len(names):
        raise HsiloopError(f"mass_only: give one mass per occupant ({len(names)}), received {len(masses_kg)}")
    batch, _ = loop.as_batch(theta)
    structure = batch[:, : loop.structure.n_params]
    masses = np.broadcast_to(np.asarray(masses_kg, dtype=float), (batch.shape[0], len(names)))
    model = ClosedLoop(loop.structure, {n: Mass() for n in names})
    return model, np.column_stack([structure, masses])


def serviceability_check(
    model: TransferModel,
    load: HarmonicLoad,
    *,
    limit: float,
    theta: ArrayLike | None = None,
    pacing_hz: ArrayLike | None = None,
    measure: str = "weighted_rms",
    weighting: str = "Wb",
    masses_kg: Sequence[float] | None = None,
    risk: float = 0.05,
) -> ServiceabilityCheck:
    """Check one load case on an occupied model over its draws, and beside it with the occupants as masses.

    Parameters
    ----------
    model : TransferModel
        The occupied structure (a :class:`~hsiloop.models.ClosedLoop`) or any accelerance model.
    load : HarmonicLoad
        The load case.
    limit : float
        The limit of ``measure`` [m/s^2] (the applicable guide's).
    theta : array_like, shape (n_draws, n_params), optional
        Posterior draws (default: the model's stored values, one "draw").
    pacing_hz : array_like, optional
        Pacing frequencies to search (each draw's worst).
    measure : {"peak", "rms", "weighted_rms", "response_factor"}
        The measure checked (the response factor's limit is dimensionless, e.g.
        :func:`~.limits.response_factor_limit`).
    weighting : {"Wb", "Wk", "Wd"}
        The weighting of the weighted r.m.s. (Wb for the response factor).
    masses_kg : sequence of float, optional
        The occupants' masses, for the mass-only comparison (``model`` must then be a closed loop).
    risk : float
        The probability of exceeding that still meets the limit.

    Returns
    -------
    ServiceabilityCheck
    """

    def values(m: TransferModel, draws: ArrayLike | None) -> tuple[NDArray[np.float64], None]:
        response = load_response(m, load, theta=draws, pacing_hz=pacing_hz, weighting=weighting, measure=measure)
        return response.measure(measure), None

    return _checked("serviceability_check", model, theta, masses_kg, values, load, measure, weighting, limit, risk)


def transient_check(
    model: TransferModel,
    load: TransientLoad,
    *,
    limit: float,
    theta: ArrayLike | None = None,
    measure: str = "mtvv",
    weighting: str | None = "Wb",
    masses_kg: Sequence[float] | None = None,
    risk: float = 0.05,
    ring_down_s: float | None = None,
) -> ServiceabilityCheck:
    """Check a transient load (a footfall, a jump, a measured force) over draws, and with the occupants as masses.

    Each draw's weighted acceleration time history (:func:`~.response.transient_acceleration`, the
    response followed until it has rung down) gives its peak, MTVV (1 s running r.m.s.) or VDV.

    Parameters
    ----------
    model : TransferModel
        The occupied structure or any accelerance model.
    load : TransientLoad
        The force.
    limit : float
        The limit of ``measure`` [m/s^2, m/s^1.75 for the VDV].
    theta : array_like, shape (n_draws, n_params), optional
        Posterior draws (default: the model's stored values).
    measure : {"mtvv", "vdv", "peak", "response_factor"}
        The measure of the weighted acceleration (the response factor: the MTVV over 0.005 m/s^2).
    weighting : {"Wb", "Wk", "Wd"} or None
        The frequency weighting (None: the unweighted acceleration).
    masses_kg : sequence of float, optional
        The occupants' masses, for the mass-only comparison.
    risk : float
        The probability of exceeding that still meets the limit.
    ring_down_s : float, optional
        How long after the force the response is followed (default: ten decay times).

    Returns
    -------
    ServiceabilityCheck
    """
    if measure not in TRANSIENT_MEASURES:
        raise HsiloopError(
            f"transient_check: measure must be one of {', '.join(TRANSIENT_MEASURES)}, received {measure!r}"
        )
    if weighting is not None and weighting not in WEIGHTINGS:
        raise HsiloopError(
            f"transient_check: weighting must be one of {', '.join(WEIGHTINGS)} or None, received {weighting!r}"
        )
    rate = load.sampling_rate_hz

    def values(m: TransferModel, draws: ArrayLike | None) -> tuple[NDArray[np.float64], HistoryBand]:
        # A block of draws' histories at a time: together they can be gigabytes (minutes of ring-down).
        blocks, n_draws, n_samples, _ = transient_blocks(
            m, load.force_n, rate, theta=draws, ring_down_s=ring_down_s, weighting=weighting
        )
        kept = min(n_samples, len(load.force_n) + round(HISTORY_AFTER_S * rate))
        out, start = np.empty(n_draws), np.empty((n_draws, kept))
        for rows, a in blocks:
            start[rows] = a[:, :kept]
            if measure == "peak":
                out[rows] = np.max(np.abs(a), axis=1)
            else:
                out[rows] = vdv(a, rate) if measure == "vdv" else mtvv(a, rate)
        # Every k-th sample's band (at most _HISTORY_POINTS: a figure's, not a record's).
        stride = max(1, -(-kept // _HISTORY_POINTS))
        band = HistoryBand.of(start[:, ::stride], rate / stride)
        return (response_factor(out) if measure == "response_factor" else out), band

    return _checked("transient_check", model, theta, masses_kg, values, load, measure, weighting, limit, risk)


def _checked(
    caller: str,
    model: TransferModel,
    theta: ArrayLike | None,
    masses_kg: Sequence[float] | None,
    values: Callable[[TransferModel, ArrayLike | None], tuple[NDArray[np.float64], HistoryBand | None]],
    load: HarmonicLoad | TransientLoad,
    measure: str,
    weighting: str | None,
    limit: float,
    risk: float,
) -> ServiceabilityCheck:
    """The occupied model's measure against the limit, and the occupants-as-masses model's beside it."""
    if measure == "response_factor" and weighting not in VERTICAL_WEIGHTINGS:
        raise HsiloopError(
            f"{caller}: the response factor needs a vertical weighting ({', '.join(VERTICAL_WEIGHTINGS)}): its "
            f"base curve is the vertical one; received {weighting!r}"
        )
    beside, beside_history = None, None
    if masses_kg is not None:
        if not isinstance(model, ClosedLoop):
            raise HsiloopError(f"{caller}: the mass-only comparison needs an occupied ClosedLoop")
        bare, bare_theta = mass_only(model, masses_kg, theta)
        bare_values, beside_history = values(bare, bare_theta)
        beside = exceedance(bare_values, limit, risk=risk)
    occupied, history = values(model, theta)
    return ServiceabilityCheck(
        load, measure, weighting, exceedance(occupied, limit, risk=risk), beside, history, beside_history
    )
