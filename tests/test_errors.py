"""Bad input raises HsiloopError (a ValueError) naming the model, parameter, expectation and value."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import PI, PID, SDOF, ClosedLoop, HsiloopError, PolesZeros, RationalOccupant, SDOFBody, TwoDOFBody


def test_error_type_is_a_value_error():
    assert issubclass(HsiloopError, ValueError)


@pytest.mark.parametrize(
    "build, pattern",
    [
        (lambda: SDOF(m=-1.0, c=1.0, k=1.0), r"SDOF: parameter 'm' \[kg\] must be a finite number > 0, received -1.0"),
        (lambda: SDOF(m=0.0, c=1.0, k=1.0), r"'m' \[kg\] must be a finite number > 0, received 0.0"),
        (lambda: SDOF(m=1.0, c=1.0, k=-5.0), r"'k' \[N/m\] must be a finite number > 0, received -5.0"),
        (lambda: SDOF(m=np.nan, c=1.0, k=1.0), r"'m' \[kg\] must be a finite number > 0, received nan"),
        (lambda: SDOF(m=1.0, c=np.inf, k=1.0), r"'c' \[N s/m\] must be a finite number >= 0, received inf"),
        (lambda: SDOF(m=1.0), r"SDOF: give all parameter values or none; missing c, k"),
        (lambda: PI(kp=1.0, ti=0.0), r"PI: parameter 'ti' \[s\] must be a finite non-zero number, received 0.0"),
        (lambda: SDOFBody(m=72.0, c=100.0, k=-1.0), r"SDOFBody: parameter 'k'"),
        (lambda: TwoDOFBody(1, 1, 1, -2, 1, 1), r"TwoDOFBody: parameter 'm2' \[kg\]"),
        (lambda: PolesZeros(2, 1, omega3=1.0), r"PolesZeros: unknown parameter\(s\) omega3"),
        (lambda: PolesZeros(0, 1), r"n_poles must be an integer >= 1, received 0"),
        (lambda: SDOFBody.from_modal(72, -5, 0.4), r"natural_frequency_hz must be a finite number > 0, received -5"),
        (lambda: RationalOccupant([], [1.0]), r"the numerator needs at least one coefficient"),
        (lambda: RationalOccupant([1.0], [0.0, 0.0]), r"denominator is identically zero"),
        (lambda: RationalOccupant(["a b"], [1.0]), r"parameter names must be identifiers, received 'a b'"),
        (lambda: ClosedLoop(PI(), []), r"structure must be a Structure model .* received PI"),
        (lambda: ClosedLoop(SDOF(), [SDOF()]), r"occupant 'occupant1' must be an Occupant model .* received SDOF"),
        (lambda: ClosedLoop(SDOF(), {"structure": PI()}), r"occupant names must be identifiers other than 'structure'"),
    ],
)
def test_bad_model_input(build, pattern):
    with pytest.raises(HsiloopError, match=pattern):
        build()


def test_bad_batches_name_the_composed_parameter_and_draw():
    loop = ClosedLoop(SDOF(), [PID()])
    theta = np.tile([350.0, 29.0, 383e3, 30.0, 0.01, 0.03], (5, 1))
    with pytest.raises(
        HsiloopError,
        match=r"expected 6 parameter column\(s\) \(structure.m, .*occupant1.ti\), received an array of shape \(5, 5\)",
    ):
        loop.frequency_response([30.0], theta[:, :5])
    bad = theta.copy()
    bad[3, 0] = -2.0
    with pytest.raises(
        HsiloopError,
        match=r"ClosedLoop: parameter 'structure.m' \[kg\] must be a finite number > 0, received -2.0 \(draw 3\)",
    ):
        loop.frequency_response([30.0], bad)
    bad = theta.copy()
    bad[1, 4] = np.nan
    with pytest.raises(HsiloopError, match=r"'occupant1.td' \[s\] must be a finite number, received nan \(draw 1\)"):
        loop.evaluate([30j], bad)
    # Samplers mask their draws themselves and skip the check.
    assert loop.in_domain(bad).tolist() == [True, False, True, True, True]


def test_non_finite_frequencies_and_missing_values():
    g = SDOF(m=1.0, c=1.0, k=1.0)
    with pytest.raises(HsiloopError, match=r"finite frequencies omega \[rad/s\], received non-finite values"):
        g.frequency_response([1.0, np.inf])
    with pytest.raises(HsiloopError, match=r"finite complex s, received non-finite values"):
        g.evaluate([complex(np.nan, 1.0)])
    with pytest.raises(HsiloopError, match=r"1-D array of finite frequencies"):
        g.frequency_response(np.ones((2, 2)))
    with pytest.raises(HsiloopError, match=r"SDOF: no parameter values stored; pass theta with columns \(m, c, k\)"):
        SDOF().frequency_response([1.0])
    with pytest.raises(HsiloopError, match=r"parameters must be numbers"):
        g.frequency_response([1.0], ["a", "b", "c"])
