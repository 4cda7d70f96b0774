"""Human-response weightings against the standards' tabulated factors, and the measures against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop.errors import HsiloopError
from hsiloop.serviceability import apply_weighting, mtvv, rms, running_rms, vdv, weighting_response

THIRD_OCTAVES = np.array(
    [
        0.5,
        0.63,
        0.8,
        1.0,
        1.25,
        1.6,
        2.0,
        2.5,
        3.15,
        4.0,
        5.0,
        6.3,
        8.0,
        10.0,
        12.5,
        16.0,
        20.0,
        25.0,
        31.5,
        40.0,
        50.0,
        63.0,
        80.0,
    ]
)
#: ISO 2631-1:1997 Table 3, Wk (factors x 1000 / 1000), at the one-third-octave centres above.
WK_TABLE = np.array(
    [
        0.418,
        0.459,
        0.477,
        0.482,
        0.484,
        0.494,
        0.531,
        0.631,
        0.804,
        0.967,
        1.039,
        1.054,
        1.036,
        0.988,
        0.902,
        0.768,
        0.636,
        0.513,
        0.405,
        0.314,
        0.246,
        0.186,
        0.132,
    ]
)
#: ISO 2631-1:1997 Table 3, Wd, at 0.5, 1, 2, 4, 8, 16 and 31.5 Hz.
WD_POINTS = {0.5: 0.853, 1.0: 1.011, 2.0: 0.890, 4.0: 0.512, 8.0: 0.253, 16.0: 0.125, 31.5: 0.0631}


def test_wk_reproduces_the_standards_table():
    # At the nominal band centres; the table prints three decimals: within one unit of the last (0.7e-3 at most,
    # at 16 Hz).
    np.testing.assert_allclose(np.abs(weighting_response("Wk", THIRD_OCTAVES)), WK_TABLE, rtol=0, atol=1e-3)


def test_wd_and_wb_shapes():
    for f, value in WD_POINTS.items():
        assert abs(weighting_response("Wd", f)) == pytest.approx(value, rel=0.01)
    wb = np.abs(weighting_response("Wb", np.array([1.0, 8.0, 80.0])))
    assert 0.35 < wb[0] < 0.42 and wb[1] == pytest.approx(1.0, abs=0.02) and wb[2] < 0.2
    with pytest.raises(HsiloopError, match="unknown weighting 'Wz'"):
        weighting_response("Wz", 1.0)


def test_rms_vdv_and_mtvv_of_a_sinusoid_are_the_closed_forms():
    rate, seconds, amplitude = 1000.0, 8.0, 0.3
    t = np.arange(int(rate * seconds)) / rate
    a = amplitude * np.sin(2 * np.pi * 5.0 * t)
    assert rms(a, rate) == pytest.approx(amplitude / np.sqrt(2), rel=1e-6)
    assert vdv(a, rate) == pytest.approx(amplitude * (3 * seconds / 8) ** 0.25, rel=1e-6)
    assert mtvv(a, rate) == pytest.approx(amplitude / np.sqrt(2), rel=1e-6)  # whole periods in every second
    assert running_rms(a, rate).shape == (t.size - 999,)


def test_the_mtvv_of_many_histories_is_the_largest_running_rms_block_by_block(monkeypatch):
    # Decaying bursts of different lengths (the largest window late in some), in blocks of two rows.
    from hsiloop.serviceability import measures

    rng = np.random.default_rng(4)
    a = rng.standard_normal((3, 5, 4000)) * np.exp(-np.arange(4000) / rng.uniform(300, 3000, (3, 5, 1)))
    a[0, 0, 3000:3400] += 5.0
    expected = np.max(running_rms(a, 400.0), axis=-1)
    monkeypatch.setattr(measures, "_BLOCK_SAMPLES", 8000)
    assert mtvv(a, 400.0).shape == (3, 5)
    np.testing.assert_array_equal(mtvv(a, 400.0), expected)  # the same sums, the root taken once
    with pytest.raises(HsiloopError, match="window must fit"):
        mtvv(a[..., :100], 400.0)


def test_weighting_a_time_history_scales_a_sinusoid_by_the_response():
    rate = 400.0
    t = np.arange(int(rate * 20)) / rate
    a = np.sin(2 * np.pi * 6.3 * t)
    weighted = apply_weighting("Wk", a, rate)
    steady = weighted[int(5 * rate) : int(15 * rate)]  # away from the ends' transients
    assert rms(steady, rate) * np.sqrt(2) == pytest.approx(abs(weighting_response("Wk", 6.3)), rel=0.01)


def test_the_resonant_response_of_an_sdof_is_f_over_2_zeta_m():
    from hsiloop import SDOF
    from hsiloop.serviceability import harmonic_acceleration

    m, zeta, f0 = 350.8, 0.012, 5.26
    w = 2 * np.pi * f0
    floor = SDOF(m=m, c=2 * zeta * w * m, k=w**2 * m)
    assert harmonic_acceleration(floor.evaluate, f0, 280.0)[0] == pytest.approx(280.0 / (2 * zeta * m), rel=1e-12)


def test_the_periodic_response_matches_a_time_domain_simulation():
    """A walking-like periodic force (three harmonics of 1.8 Hz) on an occupied SDOF: the FFT-exact steady state
    against scipy.signal.lsim run from rest until the transient has died out."""
    from scipy import signal

    from hsiloop import PI, SDOF, ClosedLoop
    from hsiloop.serviceability import periodic_acceleration

    loop = ClosedLoop(SDOF(m=350.8, c=28.9 * 20, k=383e3), [PI(kp=33.7, ti=0.036)])
    # 1 kHz: lsim interpolates the force linearly between samples, an error of (omega dt)^2 / 12 = 1e-4 at 5.4 Hz.
    rate, period = 1000.0, 1 / 1.8 * 9  # nine steps of 1.8 Hz: 5 s
    n = round(rate * period)
    t = np.arange(n) / rate
    pace = 1.8
    force = 280.0 * (
        0.4 * np.sin(2 * np.pi * pace * t) + 0.1 * np.sin(4 * np.pi * pace * t) + 0.06 * np.sin(6 * np.pi * pace * t)
    )
    steady = periodic_acceleration(loop.evaluate, force, rate)
    num, den = loop.rational().full_numerator()[0], loop.rational().full_denominator()[0]
    repeats = 40
    _, y, _ = signal.lsim((num, den), np.tile(force, repeats), np.arange(n * repeats) / rate)
    np.testing.assert_allclose(y[-n:], steady, atol=2e-3 * np.max(np.abs(steady)))
