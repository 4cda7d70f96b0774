"""Occupant apparent masses against their defining equations and the M, C, K form."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import PD, PI, PID, Mass, RationalOccupant, SDOFBody, TwoDOFBody

OMEGA = np.linspace(0.5, 150.0, 300)
S = 1j * OMEGA


def test_controllers_match_eq_2_5_to_2_7():
    kp, td, ti = 35.1, 0.015, 0.025
    np.testing.assert_allclose(PID(kp=kp, td=td, ti=ti).evaluate(S), kp * (1 + td * S + 1 / (ti * S)), rtol=1e-13)
    np.testing.assert_allclose(PD(kp=kp, td=td).evaluate(S), kp * (1 + td * S), rtol=1e-13)
    np.testing.assert_allclose(PI(kp=kp, ti=ti).evaluate(S), kp * (1 + 1 / (ti * S)), rtol=1e-13)
    np.testing.assert_allclose(Mass(m=72.0).evaluate(S), np.full(S.shape, 72.0), rtol=0)


def test_sdof_body_is_the_apparent_mass_of_eq_1_1():
    m, c, k = 74.2, 3710.0, 96.5e3  # Griffin, Table 1.2
    h = SDOFBody(m=m, c=c, k=k)
    # Base displacement x_b, body x: m s^2 x = (c s + k)(x_b - x); force on the
    # structure F = (c s + k)(x_b - x); apparent mass F / (s^2 x_b).
    z = c * S + k
    x_over_xb = z / (m * S**2 + z)
    expected = z * (1 - x_over_xb) / S**2
    np.testing.assert_allclose(h.evaluate(S), expected, rtol=1e-10)
    # A rigid mass at low frequency, nothing at high frequency.
    assert h.evaluate([1e-4j])[0] == pytest.approx(m, rel=1e-6)


def test_sdof_body_from_modal():
    h = SDOFBody.from_modal(72.0, 5.0, 0.4)
    m, c, k = h.values
    assert np.sqrt(k / m) / (2 * np.pi) == pytest.approx(5.0, rel=1e-12)
    assert c / (2 * np.sqrt(k * m)) == pytest.approx(0.4, rel=1e-12)


@pytest.mark.parametrize(
    "values",
    [
        {"m1": 74.4, "c1": 2850.0, "k1": 149.2e3, "m2": 7.3, "c2": 86.0, "k2": 15.4e3},  # Farah, Table 1.2
        {"m1": 62.0, "c1": 1460.0, "k1": 62e3, "m2": 13.0, "c2": 930.0, "k2": 80e3},  # ISO 5982
        {"m1": 41.3, "c1": 2670.0, "k1": 316.1e3, "m2": 28.4, "c2": 850.0, "k2": 39.8e3},  # Griffin
    ],
)
def test_two_dof_body_matches_the_mck_form_of_eq_1_2(values):
    h = TwoDOFBody(**values)
    M, C, K = h.matrices()
    # Body on a base moving by x_b: (M s^2 + C s + K) x = [Z1 x_b, 0]; the force
    # on the base is Z1 (x_b - x1).
    z1 = values["c1"] * S + values["k1"]
    dyn = M[None] * S[:, None, None] ** 2 + C[None] * S[:, None, None] + K[None]
    rhs = np.stack([z1, np.zeros_like(z1)], axis=1)
    x = np.linalg.solve(dyn, rhs[..., None])[..., 0]
    expected = z1 * (1 - x[:, 0]) / S**2
    np.testing.assert_allclose(h.evaluate(S), expected, rtol=1e-9)
    assert h.evaluate([1e-5j])[0].real == pytest.approx(values["m1"] + values["m2"], rel=1e-6)


def test_rational_occupant_reproduces_built_in_models():
    pi = PI(kp=33.7, ti=0.036)
    user = RationalOccupant(["a", "b"], ["c", 0.0], values={"a": 33.7 * 0.036, "b": 33.7, "c": 0.036})
    np.testing.assert_allclose(user.evaluate(S), pi.evaluate(S), rtol=1e-13)
    # The trailing literal zero is a structural power of s, like PI's 1/s.
    r = user.rational()
    assert (r.numerator_s_power, r.denominator_s_power) == (0, 1)
    fixed = RationalOccupant([75.0], [1.0])
    assert fixed.parameter_names == ()
    np.testing.assert_allclose(fixed.evaluate(S), 75.0)


def test_batch_rows_equal_single_draw_evaluation(rng):
    h = PID()
    theta = np.column_stack([rng.uniform(10, 60, 50), rng.uniform(0, 0.05, 50), rng.uniform(0.01, 0.1, 50)])
    batch = h.evaluate(S, theta)
    assert batch.shape == (50, S.size)
    for i in (0, 17, 49):
        np.testing.assert_allclose(batch[i], h.evaluate(S, theta[i]), rtol=0)


def test_two_dof_body_from_its_stages():
    rng = np.random.default_rng(3)
    m1, m2 = rng.uniform(20, 120, 50), rng.uniform(2, 60, 50)
    f1, f2 = rng.uniform(1, 20, 50), rng.uniform(1, 20, 50)
    z1, z2 = rng.uniform(0, 1, 50), rng.uniform(0, 1, 50)
    rows = TwoDOFBody.stage_parameters(m1, m2, f1, f2, z1, z2)
    assert rows.shape == (50, 6)
    for (m, c, k), f, z in (
        ((rows[:, 0], rows[:, 1], rows[:, 2]), f1, z1),
        ((rows[:, 3], rows[:, 4], rows[:, 5]), f2, z2),
    ):
        np.testing.assert_allclose(np.sqrt(k / m) / (2 * np.pi), f, rtol=1e-12)
        np.testing.assert_allclose(c / (2 * np.sqrt(k * m)), z, rtol=1e-12)
    # The benchmark's generator, from its stages: m2 19 kg at 4.37 Hz, 13.9 % of critical.
    body = TwoDOFBody(m1=62.0, c1=2300.0, k1=1.1e5, m2=19.0, c2=145.0, k2=1.43e4)
    stage = [np.sqrt(1.1e5 / 62.0) / (2 * np.pi), np.sqrt(1.43e4 / 19.0) / (2 * np.pi)]
    zeta = [2300.0 / (2 * np.sqrt(1.1e5 * 62.0)), 145.0 / (2 * np.sqrt(1.43e4 * 19.0))]
    np.testing.assert_allclose(TwoDOFBody.stage_parameters(62.0, 19.0, *stage, *zeta)[0], body.values, rtol=1e-12)
    assert np.all(TwoDOFBody.stage_parameters([50.0, 60.0], 10.0, 5.0, 8.0, 0.3, 0.2)[:, 3] == 10.0)  # broadcast


@pytest.mark.parametrize("field", ["m1_kg", "frequency2_hz", "damping_ratio1"])
def test_two_dof_body_stages_refuse_impossible_values(field):
    from hsiloop.errors import HsiloopError

    values = {"m1_kg": 60.0, "m2_kg": 15.0, "frequency1_hz": 5.0, "frequency2_hz": 8.0}
    values |= {"damping_ratio1": 0.3, "damping_ratio2": 0.2, field: -1.0}
    with pytest.raises(HsiloopError, match="stage_parameters"):
        TwoDOFBody.stage_parameters(**values)


# Each nesting that the models declare (Occupant.nests), as parameters near its limit and the nested model.
_LIMITS = {
    ("PID", "PI"): (PID(kp=35.1, td=1e-12, ti=0.025), PI(kp=35.1, ti=0.025)),
    ("PID", "PD"): (PID(kp=35.1, td=0.015, ti=1e12), PD(kp=35.1, td=0.015)),
    ("PID", "Mass"): (PID(kp=35.1, td=1e-12, ti=1e12), Mass(m=35.1)),
    ("PI", "Mass"): (PI(kp=35.1, ti=1e12), Mass(m=35.1)),
    ("PD", "Mass"): (PD(kp=35.1, td=1e-12), Mass(m=35.1)),
    ("SDOFBody", "Mass"): (SDOFBody(m=74.2, c=3710.0, k=1e16), Mass(m=74.2)),
    ("TwoDOFBody", "SDOFBody"): (
        TwoDOFBody(m1=60.0, c1=1200.0, k1=40e3, m2=1e-9, c2=400.0, k2=8e3),
        SDOFBody(m=60.0, c=1200.0, k=40e3),
    ),
    ("TwoDOFBody", "Mass"): (TwoDOFBody(m1=60.0, c1=1200.0, k1=1e16, m2=1e-9, c2=400.0, k2=8e3), Mass(m=60.0)),
}


def test_every_declared_nesting_is_a_limit_of_the_parameters():
    from hsiloop.models.occupants import OCCUPANT_MODELS

    declared = {(outer, inner) for outer, kind in OCCUPANT_MODELS.items() for inner in kind().nests}
    assert declared == set(_LIMITS)
    for outer, inner in _LIMITS.values():
        # the limits are 1e-9 to 1e-12 away: the apparent masses agree to that, far below any measurable difference
        np.testing.assert_allclose(outer.evaluate(S), inner.evaluate(S), rtol=1e-7)
