"""Records, checks, FRF estimation and the virtual laboratory (thesis chapter 3)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from hsiloop import HsiloopError
from hsiloop.configurations import configuration_a, configuration_b
from hsiloop.measurements import (
    ImpactTest,
    Record,
    estimate_frf,
    inspect_hit,
    resample,
    simulate_hits,
    simulate_impact,
    thesis_conditions,
)

BAND = (28.0, 38.0)  # rad/s, the thesis' configuration A band
# A force window that clears the resampling filter's ringing (see
# estimate_frf's pretrigger) and keeps the hammer's noise out of the force
# spectrum: standard impact-testing practice.
FORCE_WINDOW_S = 0.2


def _magnitude_error(frf, model) -> np.ndarray:
    obs = frf.select_band(*BAND)
    exact = model.evaluate(obs.s)
    return np.abs(np.abs(obs.values) - np.abs(exact)) / np.abs(exact)


@pytest.mark.parametrize("seed", range(5))
def test_occupied_configuration_a_h1_within_2_percent(seed):
    model = configuration_a()
    hits = simulate_hits(model, rng=seed)
    frf = estimate_frf(hits, force_window_s=FORCE_WINDOW_S)
    assert frf.n_hits == 3 and all(h.accepted for h in frf.hits)
    assert _magnitude_error(frf, model).max() < 0.02


@pytest.mark.parametrize("seed", range(5))
def test_empty_configuration_a_needs_the_exponential_window(seed):
    model = configuration_a(None)  # 0.12 % damping: far from decayed after 16 s
    hits = simulate_hits(model, rng=100 + seed)
    windowed = estimate_frf(hits, exponential_tau_s=2.0, force_window_s=FORCE_WINDOW_S)
    assert _magnitude_error(windowed, model).max() < 0.02
    plain = estimate_frf(hits, force_window_s=FORCE_WINDOW_S)
    assert _magnitude_error(plain, model).max() > 0.2  # leakage
    # The window adds damping 1 / (tau omega_n): 1.5 % at 5.26 Hz for tau = 2 s.
    assert windowed.added_damping_ratio(5.26) == pytest.approx(1 / (2.0 * 2 * np.pi * 5.26))
    np.testing.assert_allclose(windowed.s, 1j * windowed.omega_rad_s + 0.5)


def test_h1_equals_scipy_csd_over_welch_with_a_rectangular_window(rng):
    hits = simulate_hits(configuration_a(), rng=5)
    frf = estimate_frf(hits)
    n = hits[0].n_samples
    opts = {"fs": hits[0].sampling_rate_hz, "window": "boxcar", "nperseg": n, "noverlap": 0, "detrend": False}
    pxy = np.mean([scipy.signal.csd(h.force, h.response(0), **opts)[1] for h in hits], axis=0)
    pxx = np.mean([scipy.signal.welch(h.force, **opts)[1] for h in hits], axis=0)
    pyy = np.mean([scipy.signal.welch(h.response(0), **opts)[1] for h in hits], axis=0)
    np.testing.assert_allclose(frf.h1[1:], (pxy / pxx)[1:], rtol=1e-10)
    np.testing.assert_allclose(frf.h2[1:], (pyy / np.conj(pxy))[1:], rtol=1e-10)
    np.testing.assert_allclose(frf.coherence[1:], (np.abs(pxy) ** 2 / (pxx * pyy))[1:], rtol=1e-10)
    f, _ = scipy.signal.welch(hits[0].force, **opts)
    np.testing.assert_allclose(frf.frequency_hz, f, rtol=1e-12)


def test_h1_and_h2_equal_pyfrf():
    pyFRF = pytest.importorskip("pyFRF")
    hits = simulate_hits(configuration_a(), rng=6)
    frf = estimate_frf(hits)
    peer = pyFRF.FRF(
        int(hits[0].sampling_rate_hz),  # pyFRF accepts an int rate only
        exc=np.stack([h.force for h in hits]),
        resp=np.stack([h.response(0) for h in hits]),
        exc_type="f",
        resp_type="a",
        window="none",
    )
    h1 = peer.get_FRF("H1", frf_form="accelerance")[0, 0]
    h2 = peer.get_FRF("H2", frf_form="accelerance")[0, 0]
    np.testing.assert_allclose(peer.get_f_axis(), frf.frequency_hz, rtol=1e-12)
    np.testing.assert_allclose(frf.h1[1:], h1[1:], rtol=1e-10)
    np.testing.assert_allclose(frf.h2[1:], h2[1:], rtol=1e-10)


def test_virtual_lab_is_deterministic_and_thesis_shaped():
    a = simulate_hits(configuration_a(), rng=11)
    b = simulate_hits(configuration_a(), rng=11)
    c = simulate_hits(configuration_a(), rng=12)
    np.testing.assert_array_equal(a[0].responses, b[0].responses)
    assert not np.array_equal(a[0].responses, c[0].responses)
    assert not np.array_equal(a[0].responses, a[1].responses)  # D1, D2, D3 differ
    raw = simulate_impact(configuration_a(), 1, test=ImpactTest(resample_to_hz=None))
    assert raw.sampling_rate_hz == 1652.0 and raw.n_samples == 20 * 1652
    assert a[0].sampling_rate_hz == 150.0 and a[0].n_samples == 3000
    report = inspect_hit(raw)
    assert report.accepted and report.trigger_time_s == pytest.approx(4.0, abs=2e-3)
    assert 900 < report.peak_force < 1100


@pytest.mark.parametrize("model", [configuration_a(None), configuration_a(), configuration_b(["P1", "P3"])])
def test_virtual_lab_response_is_exact_for_the_piecewise_linear_force(model):
    # scipy's lsim integrates a linearly interpolated input with matrix
    # exponentials: an independent exact solution of the same problem.
    test = ImpactTest(resample_to_hz=None, force_noise_n=0.0, response_noise=0.0, duration_s=8.0, oversampling=1)
    record = simulate_impact(model, 0, test=test)
    num, den = model.polynomials()
    _, expected, _ = scipy.signal.lsim((num, den), record.force, record.time_s)
    np.testing.assert_allclose(record.response(0), expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_configuration_b_pairs_simulate():
    hits = simulate_hits(configuration_b(["P1", "P2"]), rng=3)
    frf = estimate_frf(hits, force_window_s=FORCE_WINDOW_S)
    obs = frf.select_peak(100)
    assert obs.values.size == 100 and np.all(np.diff(obs.indices) == 1)
    peak_omega = obs.omega_rad_s[np.argmax(np.abs(obs.values))]
    modes = configuration_b(["P1", "P2"]).modes().natural_frequency_rad_s
    assert np.min(np.abs(modes - peak_omega)) < 0.5  # the peak is a closed-loop mode
    assert abs(np.median(obs.omega_rad_s) - peak_omega) < 0.5  # centred on it


def test_double_hit_and_clipping_are_rejected_with_reasons():
    model = configuration_a()
    good = simulate_impact(model, 1, test=ImpactTest(resample_to_hz=None))
    double = simulate_impact(model, 2, test=ImpactTest(resample_to_hz=None, double_hit_delay_s=0.06), source="double")
    clipped = simulate_impact(model, 3, test=ImpactTest(resample_to_hz=None, clip_response_at=0.02), source="clipped")
    reports = [inspect_hit(r) for r in (good, double, clipped)]
    assert reports[0].accepted and reports[0].problems == ()
    assert not reports[1].accepted and reports[1].problems[0].startswith("double impact")
    assert any(p.startswith("overload: channel 'acceleration'") for p in reports[2].problems)
    frf = estimate_frf([good, double, clipped])
    assert frf.n_hits == 1
    assert [h.accepted for h in frf.hits] == [True, False, False]
    # The double hit is still caught after resampling to 150 Hz.
    assert not inspect_hit(resample(double, 150.0)).accepted


def test_no_pulse_and_full_scale_overload():
    rng = np.random.default_rng(0)
    noise = Record(rng.normal(0, 1, 3000), rng.normal(0, 1e-3, 3000), 150.0, source="noise only")
    report = inspect_hit(noise)
    assert not report.accepted and report.problems[0].startswith("no pulse")
    with pytest.raises(HsiloopError, match="every hit was rejected .*'noise only': no pulse"):
        estimate_frf([noise])
    hit = simulate_impact(configuration_a(), 4, test=ImpactTest(resample_to_hz=None))
    saturated = Record(np.clip(hit.force, -500, 500), hit.responses, hit.sampling_rate_hz, source="hammer")
    report = inspect_hit(saturated, full_scale={"force": 500.0})
    assert any("overload: channel 'force' at full scale 500" in p for p in report.problems)


def test_resample_1652_to_150_keeps_the_band():
    raw = simulate_impact(configuration_a(), 5, test=ImpactTest(resample_to_hz=None, force_noise_n=0, response_noise=0))
    low = resample(raw, 150.0)
    assert low.sampling_rate_hz == 150.0 and low.n_samples == 3000
    assert low.metadata["resampled_from_hz"] == 1652.0
    f_raw = estimate_frf([raw], force_window_s=FORCE_WINDOW_S).select_band(*BAND)
    f_low = estimate_frf([low], force_window_s=FORCE_WINDOW_S).select_band(*BAND)
    np.testing.assert_allclose(f_low.omega_rad_s, f_raw.omega_rad_s)
    np.testing.assert_allclose(np.abs(f_low.values), np.abs(f_raw.values), rtol=2e-3)


def test_point_selection():
    frf = estimate_frf(simulate_hits(configuration_a(), rng=9), force_window_s=FORCE_WINDOW_S)
    peak = frf.select_peak(25)
    assert peak.values.size == 25 and np.all(np.diff(peak.indices) == 1)
    band = frf.select_band(*BAND)
    assert band.omega_rad_s.min() >= 28 and band.omega_rad_s.max() <= 38
    # 25 points around the occupied peak at 31.6 rad/s span about 28-36 rad/s.
    assert 27 < peak.omega_rad_s.min() < 29 and 34 < peak.omega_rad_s.max() < 37
    with pytest.raises(HsiloopError, match=r"beyond the Nyquist frequency 471.2 rad/s"):
        frf.select_band(28, 500)
    with pytest.raises(HsiloopError, match=r"holds 0 point\(s\) at a resolution of 0.3142 rad/s, fewer than the 1"):
        frf.select_band(30.0, 30.1)
    with pytest.raises(HsiloopError, match=r"holds 3 point\(s\).*fewer than the 25 asked for"):
        frf.select_band(30, 31, min_points=25)
    with pytest.raises(HsiloopError, match="n_points must be an integer in 1..1500"):
        frf.select_peak(5000)


def test_record_bad_input():
    ok = np.zeros(100)
    ok[10] = 1.0
    with pytest.raises(HsiloopError, match=r"record 'lab.csv': channel 'acc' must hold finite samples, received 1 NaN"):
        Record(ok, np.where(np.arange(100) == 5, np.nan, 0.0), 150.0, ("acc",), source="lab.csv")
    with pytest.raises(
        HsiloopError,
        match=r"every channel must have as many samples as the force \(100\), received response channels of 99",
    ):
        Record(ok, np.zeros(99), 150.0)
    with pytest.raises(HsiloopError, match="force channel is empty"):
        Record(np.zeros(100), np.zeros(100), 150.0)
    with pytest.raises(HsiloopError, match="force must be a non-empty 1-D channel"):
        Record(np.zeros(0), np.zeros(0), 150.0)
    with pytest.raises(HsiloopError, match="sampling_rate_hz must be a finite number > 0, received -1"):
        Record(ok, ok, -1.0)
    a = Record(ok, ok, 150.0, source="a")
    b = Record(ok, ok, 128.0, source="b")
    with pytest.raises(HsiloopError, match="share a sampling rate; 'a' has 150 Hz, 'b' has 128 Hz"):
        estimate_frf([a, b])
    with pytest.raises(HsiloopError, match="exponential_tau_s must be a finite number > 0"):
        estimate_frf([a], exponential_tau_s=0.0)
    with pytest.raises(HsiloopError, match="at least one record"):
        estimate_frf([])
    with pytest.raises(HsiloopError, match="no response channel 'v'"):
        a.response("v")


def test_unstable_model_cannot_be_tested():
    from hsiloop import PD, SDOF, ClosedLoop

    unstable = ClosedLoop(SDOF(m=350.8, c=28.9, k=383e3), [PD(kp=100.0, td=1.0)])
    with pytest.raises(HsiloopError, match="not stable"):
        simulate_impact(unstable, 0)


def test_thesis_conditions():
    a = thesis_conditions("A", rng=1)
    assert list(a) == ["empty", "occupied"] and all(len(v) == 3 for v in a.values())
    b = thesis_conditions("B", rng=1)
    assert list(b) == ["empty", "P1", "P2", "P3", "P1+P2", "P1+P3", "P2+P3"]
    assert b["P1+P2"][0].source == "configuration B P1+P2 D1"
    again = thesis_conditions("B", rng=1)
    np.testing.assert_array_equal(b["P2"][2].responses, again["P2"][2].responses)
    assert not np.array_equal(b["P2"][0].responses, b["P3"][0].responses)
    with pytest.raises(HsiloopError, match="configuration must be 'A' or 'B', received 'C'"):
        thesis_conditions("C", rng=1)


def test_randomness_is_an_integer_seed_or_a_generator():
    # SPEC 7: `rng` takes a seed or a Generator; a seed gives the records it always gave (the streams spawned from
    # SeedSequence(seed)), a Generator its own reproducible ones.
    by_seed = thesis_conditions("A", rng=4)
    streams = np.random.SeedSequence(4).spawn(2)
    first = simulate_hits(configuration_a(None), int(streams[0].generate_state(1)[0]), label="configuration A empty")
    np.testing.assert_array_equal(by_seed["empty"][1].responses, first[1].responses)
    a = thesis_conditions("A", rng=np.random.default_rng(4))
    b = thesis_conditions("A", rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a["occupied"][0].responses, b["occupied"][0].responses)
    assert not np.array_equal(a["occupied"][0].responses, by_seed["occupied"][0].responses)
    hits = simulate_hits(configuration_a(), np.random.default_rng(8), n_hits=2)
    again = simulate_hits(configuration_a(), np.random.default_rng(8), n_hits=2)
    np.testing.assert_array_equal(hits[1].force, again[1].force)
