"""The serviceability check: periodic loads' steady state against closed forms and an FFT solution, the
exceedance probability against its binomial law, and configuration A with and without the occupant's damping."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal, stats

from hsiloop import SDOF, ClosedLoop, Mass
from hsiloop.configurations import configuration_a
from hsiloop.errors import HsiloopError
from hsiloop.serviceability import (
    BASE_CURVE_RMS_M_S2,
    RESPONSE_FACTOR_LIMITS,
    HarmonicLoad,
    TransientLoad,
    apply_weighting,
    exceedance,
    load_response,
    mass_only,
    mtvv,
    periodic_acceleration,
    response_factor,
    response_factor_limit,
    serviceability_check,
    transient_acceleration,
    transient_check,
    weighting_response,
)

M, C, K = 350.8, 28.9, 383e3  # configuration A's structure (Table 3.1's means)
FN = np.sqrt(K / M) / (2 * np.pi)
ZETA = C / (2 * np.sqrt(K * M))


def test_a_harmonic_at_resonance_gives_f_over_2_zeta_m():
    r = load_response(ClosedLoop(SDOF(m=M, c=C, k=K)), HarmonicLoad("h", FN, (100.0,)))
    # |H(i omega_n)| = omega_n^2 / (c omega_n) = 1 / (2 zeta m), exactly.
    assert r.peak_m_s2[0] == pytest.approx(100.0 / (2 * ZETA * M), rel=1e-12)
    assert r.rms_m_s2[0] == pytest.approx(100.0 / (2 * ZETA * M) / np.sqrt(2), rel=1e-12)
    # Per harmonic: the amplitude of each, |H(i 2 pi k f)| F_k, whose squares sum to twice the r.m.s.'s.
    loop = ClosedLoop(SDOF(m=M, c=C, k=K))
    two = load_response(loop, HarmonicLoad("h2", FN / 2, (50.0, 100.0)))
    h = np.abs(loop.evaluate(2j * np.pi * np.array([FN / 2, FN])))
    np.testing.assert_allclose(two.harmonic_amplitudes_m_s2[0], h * [50.0, 100.0], rtol=1e-12)
    assert two.harmonic_amplitudes_m_s2[0, 1] == pytest.approx(100.0 / (2 * ZETA * M), rel=1e-12)
    assert two.rms_m_s2[0] == pytest.approx(np.sqrt(0.5 * np.sum(two.harmonic_amplitudes_m_s2[0] ** 2)), rel=1e-12)


def test_peak_and_rms_match_the_fft_solution_of_one_period():
    # Three harmonics with phases: the exact periodic response by FFT (an independent route) over one period.
    loop = ClosedLoop(SDOF(m=M, c=C, k=K))
    load = HarmonicLoad("walking", FN / 3, (280.0, 70.0, 30.0), (0.3, 1.0, 2.0))
    n = 8192
    rate = n * load.frequency_hz
    t = np.arange(n) / rate
    a = periodic_acceleration(lambda s: loop.evaluate(s), load.force(t), rate)
    r = load_response(loop, load)
    # The peak is sampled at 64 points per period of the third harmonic: within 1 - cos(pi / 64) = 0.12 %.
    assert r.peak_m_s2[0] == pytest.approx(np.max(np.abs(a)), rel=1.3e-3)
    assert r.rms_m_s2[0] == pytest.approx(np.sqrt(np.mean(a**2)), rel=1e-9)


def test_the_weighted_rms_matches_a_filtered_time_history():
    # A steady sinusoid of the response through the analogue weighting in the time domain (apply_weighting).
    f, amplitude = 6.3, 0.02
    rate = 512.0
    t = np.arange(int(60 * rate)) / rate
    filtered = apply_weighting("Wk", amplitude * np.sin(2 * np.pi * f * t), rate)
    middle = filtered[int(20 * rate) : int(40 * rate)]
    expected = abs(weighting_response("Wk", f)) * amplitude / np.sqrt(2)
    assert np.sqrt(np.mean(middle**2)) == pytest.approx(expected, rel=2e-3)
    # load_response's weighted r.m.s. of a harmonic force on an SDOF: |W(f)| |H(f)| F / sqrt(2).
    loop = ClosedLoop(SDOF(m=M, c=C, k=K))
    r = load_response(loop, HarmonicLoad("h", f, (10.0,)), weighting="Wk")
    h = abs(loop.evaluate(np.array([2j * np.pi * f]))[0])
    assert r.weighted_rms_m_s2[0] == pytest.approx(abs(weighting_response("Wk", f)) * h * 10.0 / np.sqrt(2), rel=1e-12)


def test_a_pacing_search_finds_the_resonance():
    loop = ClosedLoop(SDOF(m=M, c=C, k=K))
    search = np.linspace(4.5, 6.0, 1501)
    r = load_response(loop, HarmonicLoad("h", 5.0, (100.0,)), pacing_hz=search, measure="peak")
    # The accelerance's peak lies at omega_n / sqrt(1 - 2 zeta^2), within a step of the grid.
    assert r.pacing_hz[0] == pytest.approx(FN / np.sqrt(1 - 2 * ZETA**2), abs=1e-3)
    # A 1 mHz grid against a 13 mHz half-power band: the grid's best point is within 0.1 % of the peak.
    assert r.peak_m_s2[0] == pytest.approx(100.0 / (2 * ZETA * M) / np.sqrt(1 - ZETA**2), rel=1e-3)


def test_the_exceedance_probability_and_its_error_follow_the_binomial_law():
    rng = np.random.default_rng(7)
    limit, n = 1.3, 2000
    truth = 1 - stats.norm.cdf(limit)
    z = []
    for _ in range(200):
        e = exceedance(rng.normal(size=n), limit)
        z.append((e.probability - truth) / e.standard_error)
    z = np.array(z)
    # Standardised errors of a binomial share: mean 0, sd 1 (200 replicates: within 0.2 and 0.8-1.2).
    assert abs(z.mean()) < 0.2 and 0.8 < z.std() < 1.2
    assert exceedance(np.full(100, 0.5), 1.0).verdict == "meets"
    assert exceedance(np.full(100, 1.5), 1.0).verdict == "exceeds"
    assert exceedance(np.r_[np.full(50, 0.5), np.full(50, 1.5)], 1.0).verdict == "cannot tell"


def test_configuration_a_the_occupants_damping_meets_a_limit_the_mass_only_model_exceeds():
    # The thesis' argument: the standing person's damping (PI, Table 4.5's means) keeps the resonant response
    # of configuration A an order of magnitude below that of the same person as a 72 kg mass. Posterior-like
    # draws: 3 % scatter on every parameter; the resonance searched over the pacing band for each draw.
    loop = configuration_a()
    rng = np.random.default_rng(3)
    theta = loop.values * (1 + 0.03 * rng.standard_normal((1000, loop.n_params)))
    load = HarmonicLoad("a 40 N harmonic", 5.0, (40.0,), source="test load")
    check = serviceability_check(
        loop, load, limit=5.0, theta=theta, pacing_hz=np.linspace(4.0, 6.0, 401), masses_kg=[72.0]
    )
    assert check.occupied.verdict == "meets" and check.occupied.upper < 5.0
    assert check.mass_only is not None and check.mass_only.verdict == "exceeds" and check.mass_only.lower > 5.0
    assert check.mass_only.median > 10 * check.occupied.median
    assert "occupants as mass only" in check.text() and "test load" in check.text()


def test_mass_only_keeps_the_structure_and_replaces_the_occupants():
    loop = configuration_a()
    bare, theta = mass_only(loop, [72.0])
    assert bare.parameter_names == ("structure.m", "structure.c", "structure.k", "occupant1.m")
    expected = ClosedLoop(SDOF(m=M, c=C, k=K), [Mass(m=72.0)])
    s = 2j * np.pi * np.linspace(1, 10, 50)
    assert np.allclose(bare.evaluate(s, theta[0]), expected.evaluate(s), rtol=1e-13)


def _footfall(rate: float = 1000.0) -> tuple[np.ndarray, float]:
    t = np.arange(int(0.5 * rate)) / rate
    return np.where(t < 0.05, 500.0 * np.sin(np.pi * t / 0.05) ** 2, 0.0), rate


def test_a_transient_response_matches_scipy_lsim():
    # An independent route: the SDOF's accelerance s^2 / (m s^2 + c s + k) simulated by scipy.signal.lsim.
    m, c, k = M, 10 * C, K  # 1.2 % damping: rings down in a few seconds
    force, rate = _footfall()
    a = transient_acceleration(ClosedLoop(SDOF(m=m, c=c, k=k)), force, rate)
    t = np.arange(a.size) / rate
    padded = np.zeros(a.size)
    padded[: force.size] = force
    _, y, _ = signal.lti([1.0 / m, 0.0, 0.0], [1.0, c / m, k / m]).output(padded, t)
    # The default ring-down (seven decay times) leaves e^-7 = 9.1e-4 of the response to wrap around onto
    # the start; lsim holds the force linearly between samples where the FFT treats it as band-limited
    # (8e-5 of the peak at 1 kHz for a 50 ms pulse, measured with a long ring-down).
    assert np.max(np.abs(a - y)) < 1.5e-3 * np.max(np.abs(y))
    longer = transient_acceleration(ClosedLoop(SDOF(m=m, c=c, k=k)), force, rate, ring_down_s=40.0)
    t = np.arange(longer.size) / rate
    padded = np.zeros(longer.size)
    padded[: force.size] = force
    _, y, _ = signal.lti([1.0 / m, 0.0, 0.0], [1.0, c / m, k / m]).output(padded, t)
    assert np.max(np.abs(longer - y)) < 2e-4 * np.max(np.abs(y))


def test_the_weighted_transient_matches_weighting_the_history_afterwards():
    force, rate = _footfall(500.0)
    loop = configuration_a()
    weighted = transient_acceleration(loop, force, rate, weighting="Wb")
    plain = transient_acceleration(loop, force, rate)
    # apply_weighting pads the history to twice its length before its own FFT: the two routes agree once the
    # response has rung down (both within its e^-7 tail).
    after = apply_weighting("Wb", plain, rate)
    assert np.max(np.abs(weighted - after)) < 2e-3 * np.max(np.abs(after))


def test_configuration_a_footfall_the_occupant_lowers_the_mtvv():
    force, rate = _footfall(500.0)
    loop = configuration_a()
    rng = np.random.default_rng(5)
    theta = loop.values * (1 + 0.03 * rng.standard_normal((200, loop.n_params)))
    load = TransientLoad.from_array("footfall", force, rate, source="half-sine squared, 0.5 kN, 50 ms")
    check = transient_check(loop, load, limit=0.3, theta=theta, measure="mtvv", masses_kg=[72.0])
    assert check.mass_only is not None and check.mass_only.median > 1.2 * check.occupied.median
    # The MTVV of one draw recomputed from its history through the public measures.
    one = transient_acceleration(loop, force, rate, theta=theta[:1], weighting="Wb")
    assert float(mtvv(one[0], rate)) == pytest.approx(
        transient_check(loop, load, limit=0.3, theta=theta[:1], measure="mtvv").occupied.median, rel=1e-12
    )
    assert "Wb-weighted MTVV" in check.text()


def test_the_response_factor_at_resonance_is_the_weighted_closed_form_over_the_base_curve():
    # R = |Wb(fn)| F / (2 zeta m) / sqrt(2) / 0.005 m/s^2 for a harmonic at an SDOF's resonance (P354's route).
    loop = ClosedLoop(SDOF(m=M, c=C, k=K))
    load = HarmonicLoad("h", FN, (2.0,))
    expected = abs(weighting_response("Wb", FN)) * 2.0 / (2 * ZETA * M) / np.sqrt(2) / 0.005
    check = serviceability_check(loop, load, limit=response_factor_limit("office"), measure="response_factor")
    assert check.occupied.median == pytest.approx(expected, rel=1e-12)
    assert check.occupied.limit == 4.0 and "response factor" in check.text() and "m/s" not in check.text()
    # A transient's response factor is its Wb-weighted MTVV over the same 0.005 m/s^2.
    force, rate = _footfall(500.0)
    footfall = TransientLoad.from_array("footfall", force, rate)
    r = transient_check(configuration_a(), footfall, limit=8.0, measure="response_factor").occupied.median
    m = transient_check(configuration_a(), footfall, limit=0.04, measure="mtvv").occupied.median
    assert r == pytest.approx(m / 0.005, rel=1e-12)
    # The base curve is the vertical one: a horizontal weighting is refused.
    with pytest.raises(HsiloopError, match="vertical weighting"):
        serviceability_check(loop, load, limit=4.0, measure="response_factor", weighting="Wd")


def test_the_shipped_floor_limits_are_the_published_mtvv_limits_over_the_base_curve():
    # The recommended MTVV limits after BS 6472-1:2008 and SCI P354 [m/s^2], as tabulated in the source cited.
    published = {"hospital": 0.005, "residential": 0.010, "office": 0.020, "workshop": 0.040}
    assert {use: BASE_CURVE_RMS_M_S2 * response_factor_limit(use) for use in published} == pytest.approx(published)
    assert set(RESPONSE_FACTOR_LIMITS) == set(published)
    with pytest.raises(HsiloopError, match="use must be one of"):
        response_factor_limit("hotel")
    with pytest.raises(HsiloopError, match="finite"):
        response_factor([0.01, -1.0])


def test_a_transient_checks_history_band_is_the_draws_quantiles_at_every_time():
    from hsiloop.serviceability import HISTORY_AFTER_S

    force, rate = _footfall(500.0)
    loop = configuration_a()
    theta = loop.values * (1 + 0.03 * np.random.default_rng(3).standard_normal((120, loop.n_params)))
    load = TransientLoad.from_array("footfall", force, rate)
    check = transient_check(loop, load, limit=0.5, theta=theta, measure="mtvv", masses_kg=[72.0])
    a = transient_acceleration(loop, force, rate, theta=theta, weighting="Wb")
    kept = len(force) + round(HISTORY_AFTER_S * rate)
    stride = -(-kept // 1000)  # at most 1000 points kept: every stride-th sample
    lo, mid, hi = np.percentile(a[:, :kept], [2.5, 50, 97.5], axis=0)[:, ::stride]
    assert check.history is not None and len(check.history.time_s) == mid.size
    # The same histories (the transient test above); the quantiles' interpolation rounds alike to 1e-15.
    for got, expected in ((check.history.lower, lo), (check.history.median, mid), (check.history.upper, hi)):
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    assert check.history.time_s[1] == pytest.approx(stride / rate)
    # The mass-only band rings on: at the end of the window it is wider than the occupied one.
    assert check.mass_only_history is not None
    end = slice(-50, None)
    width = np.subtract(check.mass_only_history.upper, check.mass_only_history.lower)[end].mean()
    assert width > np.subtract(check.history.upper, check.history.lower)[end].mean()
    # A periodic load's check has none.
    periodic = serviceability_check(loop, HarmonicLoad("h", 2.0, (100.0,)), limit=1.0, theta=theta)
    assert periodic.history is None


def test_the_transient_blocks_are_the_whole_histories_in_order():
    from hsiloop.serviceability import transient_blocks

    force, rate = _footfall(500.0)
    loop = configuration_a()
    theta = loop.values * (1 + 0.02 * np.random.default_rng(2).standard_normal((150, loop.n_params)))
    whole = transient_acceleration(loop, force, rate, theta=theta, weighting="Wb")
    blocks, n_draws, n_samples, single = transient_blocks(loop, force, rate, theta=theta, weighting="Wb")
    parts = list(blocks)
    assert (n_draws, n_samples, single) == (150, whole.shape[1], False) and len(parts) == 3  # blocks of 64
    np.testing.assert_array_equal(np.concatenate([a for _, a in parts]), whole)
    assert [(rows.start, rows.stop) for rows, _ in parts] == [(0, 64), (64, 128), (128, 150)]


@pytest.mark.parametrize("contact_ratio", [0.25, 1 / 3, 0.5, 2 / 3, 0.8, 1.0])
def test_the_jumping_load_is_the_fourier_series_of_its_half_sine_pulse_train(contact_ratio):
    # The pulse train itself (mean force = weight), sampled over one period, against the series' terms by FFT.
    weight, f, n = 700.0, 2.5, 1 << 14
    t = np.arange(n) / (n * f)
    t_p = contact_ratio / f
    pulses = np.where(t < t_p, weight * np.pi / (2 * contact_ratio) * np.sin(np.pi * t / t_p), 0.0)
    spectrum = np.fft.rfft(pulses) / n
    load = HarmonicLoad.jumping("jump", weight_n=weight, frequency_hz=f, contact_ratio=contact_ratio, n_harmonics=6)
    assert spectrum[0].real == pytest.approx(weight, rel=1e-6)  # the mean is the weight
    # Each harmonic's amplitude and phase: the sampled pulse's DFT to O(1/n^2) (its kinks), phases where it is not 0.
    np.testing.assert_allclose(load.amplitudes_n, 2 * np.abs(spectrum[1:7]), rtol=0, atol=1e-4 * weight)
    series = weight + load.force(t)
    direct = weight + sum(2 * np.real(spectrum[k] * np.exp(2j * np.pi * k * f * t)) for k in range(1, 7))
    np.testing.assert_allclose(series, direct, rtol=0, atol=1e-3 * weight)
    assert "half-sine pulses" in load.source


def test_the_jumping_factors_of_two_thirds_contact_are_the_closed_form():
    from hsiloop.serviceability import half_sine_pulse_factors

    # |2 cos(n pi a) / (1 - (2 n a)^2)| at a = 2/3: 9/7, 9/55, 2/15 (the low-impact jumping factors).
    factors, _ = half_sine_pulse_factors(2 / 3, 3)
    np.testing.assert_allclose(factors, [9 / 7, 9 / 55, 2 / 15], rtol=1e-12)
    # At 2 n a = 1 the limit pi / 2, and the force is a continuous contact at a = 1.
    assert half_sine_pulse_factors(0.5, 1)[0][0] == pytest.approx(np.pi / 2, rel=1e-12)
    with pytest.raises(HsiloopError, match="contact_ratio must be in"):
        half_sine_pulse_factors(1.5, 3)


def test_an_unstable_draw_has_no_transient_response():
    loop = configuration_a()
    theta = loop.values.copy()
    theta[3] = -500.0  # a large negative gain: the loop is unstable
    with pytest.raises(HsiloopError, match="is not stable"):
        transient_acceleration(loop, _footfall()[0], 1000.0, theta=theta[None, :])


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: HarmonicLoad("x", -1.0, (1.0,)), "frequency_hz"),
        (lambda: HarmonicLoad("x", 2.0, ()), "amplitudes_n"),
        (lambda: HarmonicLoad("x", 2.0, (1.0, 2.0), (0.1,)), "phases_rad"),
        (lambda: HarmonicLoad.from_factors("x", weight_n=0.0, frequency_hz=2.0, factors=(0.4,)), "weight_n"),
        (lambda: exceedance([1.0, np.nan], 1.0), "finite"),
        (lambda: exceedance([1.0], -1.0), "limit"),
        (lambda: load_response(configuration_a(), HarmonicLoad("x", 2.0, (1.0,)), weighting="Wz"), "weighting"),
        (lambda: mass_only(configuration_a(), [72.0, 80.0]), "one mass per occupant"),
        (lambda: TransientLoad("x", (1.0, 2.0), 100.0), "four or more"),
        (
            lambda: transient_check(configuration_a(), TransientLoad("x", (0.0,) * 8, 100.0), limit=1.0, measure="rms"),
            "measure",
        ),
    ],
)
def test_bad_input_names_the_field(make, message):
    with pytest.raises(HsiloopError, match=message):
        make()
