"""Occupied modes followed from the empty ones by continuation: one-to-one, where nearest matching is not."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import SDOF, ClosedLoop, HsiloopError, Mass, PolesZeros, SDOFBody
from hsiloop.configurations import CONFIGURATION_B_STRUCTURE, configuration_b
from hsiloop.models import track_modes
from hsiloop.study.summary import occupied_modes

STRUCTURE_B = PolesZeros(2, 1, **CONFIGURATION_B_STRUCTURE)


def _nearest(loop, reference_rad_s):
    """What matching by nearest frequency reports: for each empty mode, the closest occupied one."""
    f = loop.modes().natural_frequency_hz * 2 * np.pi
    return np.array([f[np.argmin(np.abs(f - w))] for w in reference_rad_s])


def test_a_mode_moved_past_half_the_spacing_is_still_itself():
    loop = ClosedLoop(STRUCTURE_B, [Mass(m=300.0)])  # mode 2 falls to 23.06 rad/s, nearer 21.8 than 24.7
    nearest = _nearest(loop, [21.8, 24.7])
    assert nearest[0] == nearest[1]  # mode 2 twice: the defect
    tracked = track_modes(loop)
    w = tracked.occupied.natural_frequency_hz * 2 * np.pi
    np.testing.assert_allclose(w, np.sort(loop.modes().natural_frequency_hz) * 2 * np.pi, rtol=1e-9)
    assert w[0] < 20.0 < w[1] < 23.5
    assert tracked.occupant.natural_frequency_hz.size == 0  # a mass has no mode of its own


@pytest.mark.parametrize("persons", [("P1", "P2"), ("P1", "P2", "P3")])
def test_pairs_and_three_people_agree_with_the_sorted_poles_over_draws(persons, rng):
    base = configuration_b(persons)
    n = 300
    theta = np.repeat(base.values[None], n, axis=0)
    occupant_cols = [i for i, name in enumerate(base.parameter_names) if not name.startswith("structure.")]
    theta[:, occupant_cols] *= rng.uniform(0.7, 1.3, size=(n, len(occupant_cols)))  # other people
    stable = base.is_stable(theta)
    theta = theta[stable]
    tracked = track_modes(base, theta)
    poles = base.modes(theta)
    pairs = np.isfinite(poles.natural_frequency_hz).sum(axis=1)
    two = pairs == 2  # the PI controllers add only real poles: the two pairs are the structure's
    assert two.mean() > 0.9
    np.testing.assert_allclose(
        tracked.occupied.natural_frequency_hz[two], poles.natural_frequency_hz[two, :2], rtol=1e-8
    )
    np.testing.assert_allclose(tracked.occupied.damping_ratio[two], poles.damping_ratio[two, :2], rtol=1e-6, atol=1e-10)
    # Every draw reports each mode once.
    assert np.all(tracked.occupied.natural_frequency_hz[:, 0] < tracked.occupied.natural_frequency_hz[:, 1])


def test_a_body_mode_is_reported_apart_from_the_structural_mode():
    structure = SDOF(m=350.8, c=28.9, k=383e3)
    loop = ClosedLoop(structure, [SDOFBody.from_modal(80.0, 5.0, 0.4)])
    tracked = track_modes(loop)
    all_modes = np.sort(loop.modes().natural_frequency_hz)
    found = np.sort(np.concatenate([tracked.occupied.natural_frequency_hz, tracked.occupant.natural_frequency_hz]))
    np.testing.assert_allclose(found, all_modes, rtol=1e-9)
    # The body near 5 Hz on a 5.26 Hz structure: the structural mode is the one that starts at 5.26 Hz.
    assert tracked.empty.natural_frequency_hz[0] == pytest.approx(structure.modes().natural_frequency_hz[0])
    assert tracked.occupied.natural_frequency_hz[0] < 5.0 < tracked.occupant.natural_frequency_hz[0]


def test_summary_modes_are_one_to_one_for_a_far_moved_mode():
    loop = ClosedLoop(STRUCTURE_B, {"P1": Mass(m=300.0)})
    samples = np.column_stack([np.repeat(loop.values[None], 50, axis=0), np.full(50, 1e-4)])
    structural, own = occupied_modes(loop, samples)
    means = [float(np.mean(m["frequency_hz"])) * 2 * np.pi for m in structural]
    assert len(structural) == 2 and means[0] < 20.0 < means[1] and own == []


def test_bad_input():
    with pytest.raises(HsiloopError, match="at least one occupant"):
        track_modes(ClosedLoop(STRUCTURE_B))
    with pytest.raises(HsiloopError, match="n_steps"):
        track_modes(configuration_b(["P1"]), n_steps=0)
