"""Structure models against closed forms, scipy.signal.freqs and a direct solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from hsiloop import MDOF, SDOF, HsiloopError, PolesZeros

from .conftest import chain_matrices

OMEGA = np.linspace(1.0, 120.0, 400)


def test_sdof_matches_eq_2_2_and_scipy_freqs():
    m, c, k = 350.8, 28.9, 383e3
    g = SDOF(m=m, c=c, k=k)
    ours = g.frequency_response(OMEGA)
    s = 1j * OMEGA
    closed_form = (s**2 / m) / (s**2 + c / m * s + k / m)  # eq. 2.2 as printed
    _, scipy_h = scipy.signal.freqs([1.0, 0.0, 0.0], [m, c, k], worN=OMEGA)
    direct = -(OMEGA**2) / (k + 1j * OMEGA * c - OMEGA**2 * m)  # accelerance of the 1x1 solve
    # Same rational function evaluated three ways: agreement to rounding.
    np.testing.assert_allclose(ours, closed_form, rtol=1e-12)
    np.testing.assert_allclose(ours, scipy_h, rtol=1e-12)
    np.testing.assert_allclose(ours, direct, rtol=1e-12)


def test_sdof_modes_of_configuration_a_empty():
    modes = SDOF(m=350.8, c=28.9, k=383e3).modes()
    assert modes.natural_frequency_hz.shape == (1,)
    assert modes.natural_frequency_hz[0] == pytest.approx(5.26, abs=0.005)
    assert modes.damping_ratio[0] == pytest.approx(0.0012, abs=0.00005)
    # Closed form: zeta = c / (2 sqrt(k m)), omega_n = sqrt(k / m).
    assert modes.damping_ratio[0] == pytest.approx(28.9 / (2 * np.sqrt(383e3 * 350.8)), rel=1e-12)
    assert modes.natural_frequency_rad_s[0] == pytest.approx(np.sqrt(383e3 / 350.8), rel=1e-12)


@pytest.mark.parametrize("n_dof", [1, 2, 3, 5])
def test_mdof_matches_direct_solve_and_freqs(rng, n_dof):
    M, C, K = chain_matrices(rng.uniform(50, 500, n_dof), rng.uniform(10, 500, n_dof), rng.uniform(1e4, 1e6, n_dof))
    for i_in in range(n_dof):
        for i_out in range(n_dof):
            g = MDOF(M, C, K, input_dof=i_in, output_dof=i_out)
            f = np.zeros(n_dof)
            f[i_in] = 1.0
            x = np.linalg.solve(K[None] + 1j * OMEGA[:, None, None] * C[None] - OMEGA[:, None, None] ** 2 * M[None], f)
            direct = -(OMEGA**2) * x[:, i_out]
            num, den = g.polynomials()
            _, via_freqs = scipy.signal.freqs(num, den, worN=OMEGA)
            # Coefficients from an exact polynomial interpolation: rounding
            # error ~1e-16 relative, amplified by 1/damping near resonance.
            np.testing.assert_allclose(
                g.frequency_response(OMEGA), direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max()
            )
            np.testing.assert_allclose(via_freqs, direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max())


def test_mdof_denominator_is_det_m_times_state_characteristic_polynomial(rng):
    M, C, K = chain_matrices([200.0, 80.0, 40.0], [100.0, 50.0, 20.0], [4e5, 1e5, 5e4])
    g = MDOF(M, C, K, 0, 2)
    _, den = g.polynomials()
    n = 3
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    expected = np.linalg.det(M) * np.poly(np.linalg.eigvals(A)).real
    np.testing.assert_allclose(den, expected, rtol=1e-9)
    poles = np.sort_complex(g.poles())
    np.testing.assert_allclose(poles, np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9)


def test_poles_zeros_matches_eq_2_3_with_eq_2_4_poles():
    values = {
        "omega1": 21.8,
        "omega2": 24.7,
        "zeta1": 0.008,
        "zeta2": 0.003,
        "omega_z1": 22.7,
        "zeta_z1": 0.005,
        "K": 1 / 600,
    }
    g = PolesZeros(2, 1, **values)
    assert g.parameter_names == ("omega1", "omega2", "zeta1", "zeta2", "omega_z1", "zeta_z1", "K")

    def pair(w, z):  # eq. 2.4
        root = np.sqrt(complex((z * w) ** 2 - w**2))
        return -z * w + root, -z * w - root

    poles = [*pair(21.8, 0.008), *pair(24.7, 0.003)]
    zeros = [*pair(22.7, 0.005)]
    s = 1j * OMEGA
    eq_2_3 = values["K"] * s**2 * np.prod([s - z for z in zeros], axis=0) / np.prod([s - p for p in poles], axis=0)
    np.testing.assert_allclose(g.frequency_response(OMEGA), eq_2_3, rtol=1e-10)
    modes = g.modes()
    np.testing.assert_allclose(modes.natural_frequency_rad_s, [21.8, 24.7], rtol=1e-12)
    np.testing.assert_allclose(modes.damping_ratio, [0.008, 0.003], rtol=1e-9)
    # K is the high-frequency accelerance when zeros = poles - 1.
    assert abs(g.evaluate([1e6j])[0]) == pytest.approx(1 / 600, rel=1e-6)


def test_mdof_rejects_singular_mass_and_bad_dofs():
    M = np.diag([1.0, 0.0])
    with pytest.raises(HsiloopError, match="mass matrix must be non-singular"):
        MDOF(M, np.eye(2), np.eye(2))
    with pytest.raises(HsiloopError, match="output_dof must be an integer in 0..1, received 2"):
        MDOF(np.eye(2), np.eye(2), np.eye(2), output_dof=2)
    with pytest.raises(HsiloopError, match=r"stiffness matrix must be 2x2 like the mass matrix"):
        MDOF(np.eye(2), np.eye(2), np.eye(3))
    with pytest.raises(HsiloopError, match="damping matrix must be finite"):
        MDOF(np.eye(2), np.array([[np.nan, 0], [0, 1]]), np.eye(2))
