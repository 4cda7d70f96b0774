"""A virtual laboratory: impact tests simulated exactly on any model of the library.

As chapter 3 describes: a half-sine hammer pulse of a few milliseconds and
about a kilonewton, sampled at 1652 Hz, 20 s records starting 4 s before the
impact, sensor noise on both channels, resampled to 150 Hz. The response is
exact for the sampled force read as piecewise linear (a first-order hold):
each mode of the model's partial-fraction expansion is integrated in closed
form over a step and run as a first-order recursive filter; no Euler loop.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field
from scipy import signal

from ..errors import HsiloopError
from ..models import Occupant, TransferModel
from ..settings import check_settings
from .record import ANTI_ALIAS_WINDOW, Record, resample

__all__ = ["MEASURED_LIKE", "ImpactTest", "measured_like", "simulate_hits", "simulate_impact", "thesis_conditions"]


# Constraints of the settings, declared with their fields (see hsiloop.settings).
_Positive = Annotated[float, Field(gt=0)]
_NonNegative = Annotated[float, Field(ge=0)]
_Scatter = Annotated[float, Field(ge=0, le=0.3)]  # a relative standard deviation


@dataclass(frozen=True)
class ImpactTest:
    """Settings of a simulated impact test (defaults: the thesis' chapter 3).

    Parameters
    ----------
    sampling_rate_hz : float
        Acquisition rate (1652 Hz, NI 9234).
    duration_s, pretrigger_s : float
        Record length and time before the impact (20 s, 4 s).
    pulse_duration_s, peak_force_n : float
        Half-sine hammer pulse (4 ms, 1 kN).
    force_noise_n, response_noise : float
        Standard deviations of the white noise on the force [N] and the
        response [m/s^2] channels at the acquisition rate: 0.1 N is an
        0.23 mV/N hammer on an NI 9234; 0.002 m/s^2 (0.2 mg) is accelerometer
        noise plus a laboratory floor's ambient vibration.
    resample_to_hz : float or None
        Rate of the returned record (150 Hz); None keeps the acquisition rate.
    double_hit_delay_s, double_hit_fraction : float or None
        Fault: a second pulse this long after the first, this fraction as strong.
    clip_response_at : float or None
        Fault: the response channel saturates at this level [m/s^2].
    oversampling : int
        The signals are computed at this multiple of the acquisition rate and
        brought down to it through an anti-aliasing filter, as a delta-sigma
        acquisition module (NI 9234) does; 1 samples the exact response
        directly (and then aliasing of the hammer pulse's wide spectrum biases
        H1 by ~1e-4 near resonance).
    gain_scatter : float
        Between-hit variability: each hit's response is multiplied by a gain
        drawn from Normal(1, gain_scatter) (0.08: the 8 % a real floor shows
        from hit to hit, from hammer-tip placement, sensor seating and the
        structure's support conditions).
    frequency_drift : float
        Relative standard deviation of a per-hit scaling of every pole and zero
        of the model (H(s) becomes H(s / (1 + delta)); frequencies move, the
        damping ratios stay).
    damping_drift : float
        Relative standard deviation of a per-hit scaling of every pole's decay
        rate (the damping ratios move, the frequencies almost not).
    delay_s : float
        The response channel lags the force channel by this much (a channel
        delay of a few ms: filters, a sensor's phase).
    zero_before_impact_s : float or None
        The records are pre-cleaned: both channels exact zeros up to this long
        before the impact (no pre-trigger noise left to estimate from).
    cutoff_s : float or None
        Both channels exact zeros from this time on (a record cleaned after a
        cut-off); with a lightly damped structure the response is then cut
        while still ringing, as it is with a short ``duration_s``.
    """

    sampling_rate_hz: _Positive = 1652.0
    duration_s: _Positive = 20.0
    pretrigger_s: _NonNegative = 4.0
    pulse_duration_s: _Positive = 0.004
    peak_force_n: _Positive = 1000.0
    force_noise_n: _NonNegative = 0.1
    response_noise: _NonNegative = 2e-3
    resample_to_hz: _Positive | None = 150.0
    double_hit_delay_s: _Positive | None = None
    double_hit_fraction: _NonNegative = 0.5
    clip_response_at: _Positive | None = None
    oversampling: Annotated[int, Field(ge=1)] = 8
    gain_scatter: _Scatter = 0.0
    frequency_drift: _Scatter = 0.0
    damping_drift: _Scatter = 0.0
    delay_s: _NonNegative = 0.0
    zero_before_impact_s: _NonNegative | None = None
    cutoff_s: _Positive | None = None

    def __post_init__(self) -> None:
        check_settings(self)
        if self.pretrigger_s + self.pulse_duration_s >= self.duration_s:
            raise HsiloopError(
                f"ImpactTest: the pulse ({self.pretrigger_s:g} s + {self.pulse_duration_s:g} s) must end before "
                f"the record does ({self.duration_s:g} s)"
            )
        if self.zero_before_impact_s is not None and not (0 <= self.zero_before_impact_s <= self.pretrigger_s):
            raise HsiloopError(
                f"ImpactTest: zero_before_impact_s must be in [0, pretrigger_s = {self.pretrigger_s:g}], "
                f"received {self.zero_before_impact_s!r}"
            )
        if self.cutoff_s is not None and not (
            self.pretrigger_s + self.pulse_duration_s < self.cutoff_s <= self.duration_s
        ):
            raise HsiloopError(
                f"ImpactTest: cutoff_s must lie after the pulse and within the record "
                f"({self.pretrigger_s + self.pulse_duration_s:g} s to {self.duration_s:g} s), received {self.cutoff_s!r}"
            )
        if self.resample_to_hz is not None and not (0 < self.resample_to_hz <= self.sampling_rate_hz):
            raise HsiloopError(
                f"ImpactTest: resample_to_hz must be in (0, {self.sampling_rate_hz:g}] or None, received {self.resample_to_hz!r}"
            )


#: The realism of measured records, as the "measured-like" preset: what a real floor's
#: impact-hammer records showed (issue 10). 8 % gain scatter between hits (the
#: driving-point gain 1/K ranged 477-515 kg over a handful of hits), frequencies
#: drifting by 0.2 % and damping by 5 % from hit to hit, a 3 ms channel delay,
#: 0.5 N force noise (a hammer with a noisier conditioner), files cleaned to exact
#: zeros up to 50 ms before the impact (no pre-trigger noise left) and after 16 s
#: (a lightly damped structure is cut while still ringing).
MEASURED_LIKE = {
    "gain_scatter": 0.08,
    "frequency_drift": 0.002,
    "damping_drift": 0.05,
    "delay_s": 0.003,
    "force_noise_n": 0.5,
    "zero_before_impact_s": 0.05,
    "cutoff_s": 16.0,
}


def measured_like(**overrides) -> ImpactTest:
    """An :class:`ImpactTest` with the realism of measured records (:data:`MEASURED_LIKE`), ``overrides`` applied.

    Parameters
    ----------
    **overrides
        ImpactTest fields to set instead of the preset's (e.g. ``gain_scatter=0.03``).

    Returns
    -------
    ImpactTest

    Examples
    --------
    >>> measured_like(gain_scatter=0.03).gain_scatter
    0.03
    """
    unknown = [k for k in overrides if k not in ImpactTest.__dataclass_fields__]
    if unknown:
        raise HsiloopError(f"measured_like: ImpactTest has no setting {unknown[0]!r}")
    return ImpactTest(**{**MEASURED_LIKE, **overrides})


def _force(test: ImpactTest, rate_hz: float) -> np.ndarray:
    t = np.arange(round(test.duration_s * test.sampling_rate_hz) * round(rate_hz / test.sampling_rate_hz)) / rate_hz
    force = np.zeros_like(t)
    pulses = [(test.pretrigger_s, 1.0)]
    if test.double_hit_delay_s is not None:
        pulses.append((test.pretrigger_s + test.double_hit_delay_s, test.double_hit_fraction))
    for start, scale in pulses:
        inside = (t >= start) & (t <= start + test.pulse_duration_s)
        force[inside] += scale * test.peak_force_n * np.sin(np.pi * (t[inside] - start) / test.pulse_duration_s)
    return force


def _foh_response(num: np.ndarray, den: np.ndarray, force: np.ndarray, dt: float) -> np.ndarray:
    """Exact response to the samples of ``force`` joined by straight lines.

    The transfer function is split into partial fractions r / (s - p) + D;
    each first-order mode is integrated exactly over a step with a linear
    input and run as a first-order recursive filter. This stays accurate
    where the transfer-function form of an oversampled, lightly damped
    discrete system would not (its poles crowd z = 1).
    """
    lead = np.flatnonzero(den)[0]
    num = np.trim_zeros(num / den[lead], "f") if np.any(num) else np.zeros(1)
    den = den[lead:] / den[lead]
    residues, poles, direct = signal.residue(num, den)
    if np.unique(np.round(poles, 9)).size != poles.size:
        raise HsiloopError("simulate_impact: the model has repeated poles; partial fractions do not apply")
    z = poles * dt
    small = np.abs(z) < 1e-8
    zs = np.where(small, 1.0, z)
    i0 = np.where(small, dt, dt * np.expm1(zs) / zs)  # integral of e^{p (h - tau)}
    i1 = np.where(small, dt / 2, dt * (np.expm1(zs) - zs) / zs**2)  # ... times tau / h
    response = np.zeros(force.size)
    for r, e, a0, a1 in zip(residues, np.exp(z), i0, i1):
        response += signal.lfilter([r * a1, r * (a0 - a1)], [1.0, -e], force.astype(complex)).real
    if direct.size:
        response += direct[0] * force
    return response


def _drifted(
    num: np.ndarray, den: np.ndarray, frequency_factor: float, decay_factor: float
) -> tuple[np.ndarray, np.ndarray]:
    """The polynomials with every root's frequency scaled, then every root's decay rate scaled.

    H(s / a) scales every pole and zero by a and keeps the damping ratios and
    the high-frequency gain; then the real parts of the non-zero roots are
    scaled by ``decay_factor`` (roots at s = 0, an accelerance's, stay).
    """
    out = []
    for p in (num, den):
        p = np.trim_zeros(np.asarray(p, dtype=float), "f")
        degree = p.size - 1
        p = p * frequency_factor ** -(degree - np.arange(p.size, dtype=float))
        if decay_factor != 1.0 and degree > 0:
            roots = np.roots(p)
            roots = np.where(
                np.abs(roots) > 1e-9 * np.max(np.abs(roots)), roots.real * decay_factor + 1j * roots.imag, roots
            )
            p = p[0] * np.real(np.poly(roots))
        out.append(p)
    return out[0], out[1]


def simulate_impact(
    model: TransferModel,
    rng: int | np.random.Generator,
    *,
    theta: ArrayLike | None = None,
    test: ImpactTest | None = None,
    source: str = "virtual lab",
) -> Record:
    """One simulated hit on ``model`` (its stored values, or ``theta``).

    Parameters
    ----------
    model : TransferModel
        Any structure or closed loop of the model library; it must be stable.
    rng : int or numpy.random.Generator
        The only source of randomness (the sensor noise).
    theta : array_like, optional
        One parameter vector, instead of the model's stored values.
    test : ImpactTest, optional
    source : str
        Label stored in the record.

    Returns
    -------
    Record
        The simulated force and response.
    """
    test = test or ImpactTest()
    rng = np.random.default_rng(rng)  # a Generator is used as it is (SPEC 7)
    num, den = model.polynomials(theta)
    if int(model.stability(theta)) != 0:
        raise HsiloopError(f"simulate_impact: the {model.kind} model is not stable; an impact test would diverge")
    n_samples = round(test.duration_s * test.sampling_rate_hz)
    # Noise first, then the hit's own variability: a test without scatter gives
    # the same records as before these settings existed.
    force_noise = rng.normal(0.0, test.force_noise_n, n_samples)
    response_noise = rng.normal(0.0, test.response_noise, n_samples)
    gain = 1.0 + test.gain_scatter * rng.standard_normal() if test.gain_scatter > 0 else 1.0
    if test.frequency_drift > 0 or test.damping_drift > 0:
        delta = test.frequency_drift * rng.standard_normal() if test.frequency_drift > 0 else 0.0
        eps = test.damping_drift * rng.standard_normal() if test.damping_drift > 0 else 0.0
        num, den = _drifted(num, den, 1.0 + delta, 1.0 + eps)
    internal_rate = test.sampling_rate_hz * test.oversampling
    force = _force(test, internal_rate)
    response = gain * _foh_response(num, den, force, 1.0 / internal_rate)
    lag = round(test.delay_s * internal_rate)
    if lag > 0:  # the response channel lags the force channel
        response = np.concatenate([np.zeros(lag), response[:-lag]])
    if test.oversampling > 1:  # the acquisition's anti-aliasing filter and decimation
        force = signal.resample_poly(force, 1, test.oversampling, window=ANTI_ALIAS_WINDOW)
        response = signal.resample_poly(response, 1, test.oversampling, window=ANTI_ALIAS_WINDOW)
    measured_force = force + force_noise
    measured_response = response + response_noise
    if test.clip_response_at is not None:  # the acquisition saturates, noise included
        measured_response = np.clip(measured_response, -test.clip_response_at, test.clip_response_at)
    record = Record(
        measured_force,
        measured_response[None, :],
        test.sampling_rate_hz,
        ("acceleration",),
        "N",
        "m/s^2",
        source,
        {"model": repr(model), "impact_time_s": test.pretrigger_s, "gain": gain},
    )
    record = record if test.resample_to_hz is None else resample(record, test.resample_to_hz)
    return _cleaned(record, test)


def _cleaned(record: Record, test: ImpactTest) -> Record:
    """The record as a cleaned file holds it: exact zeros before the impact's margin and after the cut-off."""
    if test.zero_before_impact_s is None and test.cutoff_s is None:
        return record
    t = np.arange(record.force.size) / record.sampling_rate_hz
    cleaned = np.zeros(t.size, dtype=bool)
    if test.zero_before_impact_s is not None:
        cleaned |= t < test.pretrigger_s - test.zero_before_impact_s
    if test.cutoff_s is not None:
        cleaned |= t >= test.cutoff_s
    force, responses = record.force.copy(), record.responses.copy()
    force[cleaned] = 0.0
    responses[:, cleaned] = 0.0
    return replace(record, force=force, responses=responses)


def simulate_hits(
    model: TransferModel,
    rng: int | np.random.Generator,
    n_hits: int = 3,
    *,
    theta: ArrayLike | None = None,
    test: ImpactTest | None = None,
    label: str = "virtual lab",
) -> list[Record]:
    """``n_hits`` independent hits (the thesis' D1, D2, D3 for ``n_hits=3``), deterministic for a seed.

    Parameters
    ----------
    model : TransferModel
        Any stable structure or closed loop of the model library.
    rng : int or numpy.random.Generator
        Each hit gets its own stream spawned from it.
    n_hits : int
        Number of hits.
    theta : array_like, optional
        One parameter vector, instead of the model's stored values.
    test : ImpactTest, optional
        The test's settings (default: the thesis' chapter 3).
    label : str
        Label stored in the records (with the hit's number).

    Returns
    -------
    list of Record
        The hits, in order.
    """
    if not (isinstance(n_hits, int) and n_hits >= 1):
        raise HsiloopError(f"simulate_hits: n_hits must be an integer >= 1, received {n_hits!r}")
    streams = np.random.default_rng(rng).spawn(n_hits)
    return [
        simulate_impact(model, stream, theta=theta, test=test, source=f"{label} D{i + 1}")
        for i, stream in enumerate(streams)
    ]


def thesis_conditions(
    configuration: str,
    rng: int | np.random.Generator,
    *,
    occupant: Occupant | None | str = "default",
    test: ImpactTest | None = None,
    n_hits: int = 3,
) -> dict[str, list[Record]]:
    """The thesis' test conditions, ``n_hits`` hits each (D1, D2, D3 for three).

    Parameters
    ----------
    configuration : {"A", "B"}
        "A": the empty structure and one occupant (``occupant``, by default
        the PI posterior means of Table 4.5). "B": empty, P1, P2, P3 alone
        and the pairs P1+P2, P1+P3, P2+P3 (Table 4.15's PI means).
    rng : int or numpy.random.Generator
        Every condition gets its own stream spawned from it.
    test : ImpactTest, optional
        The test's settings (e.g. :func:`measured_like`).
    n_hits : int
        Hits per condition; the first three of a condition are the same
        records whatever ``n_hits`` is.
    occupant : Occupant, None or "default"
        Configuration A's occupant ("default": Table 4.5's PI means).

    Returns
    -------
    dict of condition name to list of Record
        Names "empty", "occupied" (A) or "empty", "P1", ..., "P2+P3" (B).
    """
    from ..configurations import configuration_a, configuration_b

    if configuration == "A":
        models = {"empty": configuration_a(None), "occupied": configuration_a(occupant)}
    elif configuration == "B":
        groups = [(), ("P1",), ("P2",), ("P3",), ("P1", "P2"), ("P1", "P3"), ("P2", "P3")]
        models = {("+".join(g) or "empty"): configuration_b(g) for g in groups}
    else:
        raise HsiloopError(f"thesis_conditions: configuration must be 'A' or 'B', received {configuration!r}")
    streams: list[int | np.random.Generator]
    if isinstance(rng, int | np.integer):  # an integer seed: the records every earlier version simulated from it
        streams = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(int(rng)).spawn(len(models))]
    else:
        streams = [*np.random.default_rng(rng).spawn(len(models))]
    return {
        name: simulate_hits(model, s, n_hits, test=test, label=f"configuration {configuration} {name}")
        for (name, model), s in zip(models.items(), streams)
    }
