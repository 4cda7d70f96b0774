"""Closed loops against python-control on random configurations (a peer we did not write)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from hsiloop import PI, PID, SDOF, ClosedLoop, Mass, SDOFBody

from .conftest import random_occupant, random_structure

control = pytest.importorskip("control")

N_CONFIGURATIONS = 1000
# Both sides evaluate the same polynomials by Horner's rule and find roots as
# companion-matrix eigenvalues; what differs is the order of the coefficient
# arithmetic, i.e. rounding. 1e-9 leaves room for the conditioning of poles
# of polynomials up to degree ~12.
RTOL = 1e-9


def _control_loop(loop: ClosedLoop):
    g = loop.structure.to_control()
    if not loop.occupants:
        return g
    h_sum = None
    for h in loop.occupants.values():
        th = h.to_control()
        h_sum = th if h_sum is None else h_sum + th
    return control.feedback(g, h_sum)


def _match(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return a[i], b[j]


def test_closed_loop_matches_python_control_on_random_configurations():
    rng = np.random.default_rng(7)
    n_three_mixed = 0
    for trial in range(N_CONFIGURATIONS):
        n_occ = [0, 1, 2, 3][trial % 4]
        occupants = [random_occupant(rng) for _ in range(n_occ)]
        loop = ClosedLoop(random_structure(rng), occupants)
        if n_occ == 3 and len({type(h) for h in occupants}) > 1:
            n_three_mixed += 1
        ref = _control_loop(loop)
        w = np.linspace(2.0, 100.0, 60)
        ours = loop.frequency_response(w)
        theirs = np.squeeze(ref(1j * w))
        np.testing.assert_allclose(ours, theirs, rtol=RTOL, atol=0, err_msg=repr(loop))
        # python-control's feedback does not cancel the common s factor, so
        # compare with our uncancelled denominator's roots.
        our_poles = loop_poles_uncancelled(loop)
        ref_poles = np.asarray(control.poles(ref), dtype=complex)
        assert our_poles.size == ref_poles.size, repr(loop)
        a, b = _match(our_poles, ref_poles)
        scale = max(1.0, np.abs(ref_poles).max())
        np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * scale, err_msg=repr(loop))
    assert n_three_mixed >= 100


def loop_poles_uncancelled(loop: ClosedLoop) -> np.ndarray:
    from hsiloop.polynomial import poly_roots

    _, den = loop.polynomials(cancel_common_s=False)
    return poly_roots(np.trim_zeros(den, "f")[None, :])[0]


def test_cancelled_poles_are_python_control_poles_minus_the_common_origin_roots():
    loop = ClosedLoop(
        SDOF(m=350.8, c=28.9, k=383e3),
        [PI(kp=33.7, ti=0.036), PID(kp=20, td=0.01, ti=0.4), SDOFBody.from_modal(72, 5, 0.4), Mass(m=10.0)],
    )
    ref = np.asarray(control.poles(_control_loop(loop)), dtype=complex)
    ours = loop.poles()
    n_common = ref.size - ours.size
    assert n_common == 2  # one 1/s per integral action
    nonzero = ref[np.argsort(np.abs(ref))][n_common:]
    a, b = _match(ours, nonzero)
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * np.abs(ref).max())
