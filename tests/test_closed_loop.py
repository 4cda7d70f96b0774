"""The closed loop of eq. 2.8: Appendix A coefficients, thesis modal values, batches."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import PD, PI, PID, SDOF, ClosedLoop, Mass, SDOFBody
from hsiloop.configurations import configuration_a, configuration_b

# Coefficients computed in a different order of operations than the thesis'
# expressions differ by a few units in the last place.
RTOL_ROUNDING = 1e-14


def _random_sdof_controller_batch(rng, n):
    m = rng.normal(350.9, 12.3, n)
    c = rng.normal(28.9, 4.9, n)
    k = rng.normal(383e3, 13e3, n)
    kp = rng.uniform(-1e4, 1e4, n)
    td = rng.uniform(-1e4, 1e4, n)
    ti = rng.uniform(-1e4, 1e4, n)
    return m, c, k, kp, td, ti


def test_pid_on_sdof_is_eq_a_1(rng):
    m, c, k, kp, td, ti = _random_sdof_controller_batch(rng, 500)
    loop = ClosedLoop(SDOF(), [PID()])
    num, den = loop.polynomials(np.column_stack([m, c, k, kp, td, ti]))
    zeros = np.zeros_like(m)
    np.testing.assert_allclose(num, np.column_stack([ti, zeros, zeros]), rtol=RTOL_ROUNDING, atol=0)
    a1 = np.column_stack([kp * td * ti, kp * ti + m * ti, kp + ti * c, ti * k])
    np.testing.assert_allclose(den, a1, rtol=RTOL_ROUNDING, atol=0)


def test_pi_on_sdof_is_eq_a_2(rng):
    m, c, k, kp, _, ti = _random_sdof_controller_batch(rng, 500)
    num, den = ClosedLoop(SDOF(), [PI()]).polynomials(np.column_stack([m, c, k, kp, ti]))
    zeros = np.zeros_like(m)
    np.testing.assert_allclose(num, np.column_stack([ti, zeros, zeros]), rtol=RTOL_ROUNDING, atol=0)
    np.testing.assert_allclose(den, np.column_stack([ti * (kp + m), kp + ti * c, ti * k]), rtol=RTOL_ROUNDING, atol=0)


def test_pd_on_sdof_is_eq_a_3(rng):
    m, c, k, kp, td, _ = _random_sdof_controller_batch(rng, 500)
    num, den = ClosedLoop(SDOF(), [PD()]).polynomials(np.column_stack([m, c, k, kp, td]))
    ones, zeros = np.ones_like(m), np.zeros_like(m)
    np.testing.assert_allclose(num, np.column_stack([ones, zeros, zeros]), rtol=0, atol=0)
    np.testing.assert_allclose(den, np.column_stack([kp * td, kp + m, c, k]), rtol=RTOL_ROUNDING, atol=0)


def test_uncancelled_polynomials_carry_the_common_s():
    loop = configuration_a()
    num, den = loop.polynomials(cancel_common_s=False)
    num_c, den_c = loop.polynomials()
    np.testing.assert_array_equal(num, np.append(num_c, 0.0))
    np.testing.assert_array_equal(den, np.append(den_c, 0.0))


def test_table_4_5_pi_means_give_the_thesis_modal_values():
    occupied = configuration_a().modes()
    empty = configuration_a(None).modes()
    assert occupied.natural_frequency_hz[0] == pytest.approx(5.02, abs=0.005)
    assert occupied.damping_ratio[0] == pytest.approx(0.040, abs=0.0005)
    assert empty.natural_frequency_hz[0] == pytest.approx(5.26, abs=0.005)
    assert empty.damping_ratio[0] == pytest.approx(0.0012, abs=0.00005)
    # Closed form from eq. A.2: omega^2 = k / (kp + m), 2 zeta omega = (kp / ti + c) / (kp + m).
    m, c, k, kp, ti = 350.8, 28.9, 383e3, 33.7, 0.036
    wn = np.sqrt(k / (kp + m))
    assert occupied.natural_frequency_rad_s[0] == pytest.approx(wn, rel=1e-12)
    assert occupied.damping_ratio[0] == pytest.approx((kp / ti + c) / (kp + m) / (2 * wn), rel=1e-10)


def test_configuration_b_p1_modes_sit_near_20_9_and_23_6_rad_s():
    modes = configuration_b(["P1"]).modes()
    np.testing.assert_allclose(modes.natural_frequency_rad_s, [20.9, 23.6], atol=0.06)


def test_no_occupants_gives_the_structure():
    g = SDOF(m=350.8, c=28.9, k=383e3)
    w = np.linspace(20, 40, 50)
    np.testing.assert_array_equal(ClosedLoop(g).frequency_response(w), g.frequency_response(w))
    np.testing.assert_array_equal(ClosedLoop(g, []).frequency_response(w), g.frequency_response(w))


def test_closed_loop_equals_eq_2_8_evaluated_directly(rng):
    g = SDOF(m=350.8, c=28.9, k=383e3)
    hs = [PI(kp=33.7, ti=0.036), PID(kp=20.0, td=0.01, ti=0.5), SDOFBody.from_modal(72, 5, 0.4), Mass(m=30.0)]
    loop = ClosedLoop(g, hs)
    s = 1j * np.linspace(5, 60, 200) + 1 / 3.0  # also off the imaginary axis
    gs = g.evaluate(s)
    expected = gs / (1 + gs * sum(h.evaluate(s) for h in hs))
    np.testing.assert_allclose(loop.evaluate(s), expected, rtol=1e-10)


def test_batch_shapes_and_rows(rng):
    loop = ClosedLoop(SDOF(), [PI()])
    n = 1000
    theta = np.column_stack(
        [
            rng.normal(350, 5, n),
            rng.normal(29, 2, n),
            rng.normal(383e3, 5e3, n),
            rng.normal(34, 2, n),
            rng.normal(0.036, 0.003, n),
        ]
    )
    omega = np.linspace(28, 38, 25)
    out = loop.frequency_response(omega, theta)
    assert out.shape == (n, 25) and out.dtype == np.complex128
    for i in (0, 499, 999):
        np.testing.assert_allclose(out[i], loop.frequency_response(omega, theta[i]), rtol=1e-15)
    modes = loop.modes(theta)
    assert modes.natural_frequency_hz.shape == (n, 1)
    assert loop.stability(theta).shape == (n,)


def test_exponential_window_shift_evaluates_at_complex_s():
    loop = configuration_a(None)
    tau = 2.0
    omega = np.linspace(28, 38, 25)
    shifted = loop.evaluate(1j * omega + 1 / tau)
    m, c, k = 350.8, 28.9, 383e3
    s = 1j * omega + 1 / tau
    np.testing.assert_allclose(shifted, s**2 / (m * s**2 + c * s + k), rtol=1e-13)


def test_parameter_names_and_units_compose():
    loop = ClosedLoop(SDOF(), {"P1": PI(), "P2": PID()})
    assert loop.parameter_names == (
        "structure.m",
        "structure.c",
        "structure.k",
        "P1.kp",
        "P1.ti",
        "P2.kp",
        "P2.td",
        "P2.ti",
    )
    assert loop.units["structure.k"] == "N/m"
    assert loop.units["P1.kp"] == "kg"
    assert loop.units["P2.td"] == "s"
    assert loop.values is None
    parts = loop.split(np.arange(8.0))
    np.testing.assert_array_equal(parts["P2"], [5.0, 6.0, 7.0])


def test_to_control_round_trip():
    control = pytest.importorskip("control")
    loop = configuration_a()
    tf = loop.to_control()
    assert isinstance(tf, control.TransferFunction)
    w = np.linspace(28, 38, 25)
    np.testing.assert_allclose(np.squeeze(tf(1j * w)), loop.frequency_response(w), rtol=1e-12)
