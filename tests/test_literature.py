"""Table 1.2's literature bodies, both readings of Tables 4.6/4.8, Table 1.1 as a reference case, and people's
measured masses in a study."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop.errors import HsiloopError
from hsiloop.inference.tables import thesis_priors
from hsiloop.literature import (
    FALATI_TABLE_1_1,
    LITERATURE_BODIES,
    falati_slab,
    literature_body,
    literature_table,
    table_1_1_predictions,
)
from hsiloop.study import parse_study, prepare


def _sdof_by_hand(m: float, c: float, k: float) -> tuple[float, float]:
    return np.sqrt(k / m) / (2 * np.pi), c / (2 * np.sqrt(k * m))


def _state_space_modes(m, c, k) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-base modes of eq. 1.2's matrices from the first-order state matrix (not the model's rational form)."""
    minv = np.linalg.inv(m)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ k, -minv @ c]])
    poles = np.linalg.eigvals(a)
    poles = poles[poles.imag > 0]
    poles = poles[np.argsort(np.abs(poles))]  # by natural frequency, as ModalProperties
    return np.abs(poles) / (2 * np.pi), -poles.real / np.abs(poles)


def test_sdof_bodies_against_hand_computed_values():
    rows = {r["name"]: r for r in literature_table(person_mass_kg=75.0)}
    # Griffin: sqrt(96500 / 74.2) / 2 pi = 5.74 Hz (the "5.7" of Tables 4.6/4.8), zeta 0.69.
    assert rows["griffin_sdof"]["natural_frequency_hz"][0] == pytest.approx(5.7396, abs=1e-3)
    for name, m in (("griffin_sdof", 74.2), ("brownjohn_sdof", 75.0), ("falati_sdof", 25.0)):
        body = LITERATURE_BODIES[name]
        p = body.parameters(person_mass_kg=75.0)
        assert p["m"] == pytest.approx(m)
        f, z = _sdof_by_hand(p["m"], p["c"], p["k"])
        assert rows[name]["natural_frequency_hz"][0] == pytest.approx(f, rel=1e-9)
        assert rows[name]["damping_ratio"][0] == pytest.approx(z, rel=1e-9)
    assert rows["brownjohn_sdof"]["natural_frequency_hz"][0] == pytest.approx(5.26, abs=0.01)
    assert rows["falati_sdof"]["damping_ratio"][0] == pytest.approx(0.50, abs=0.005)


@pytest.mark.parametrize("name", ["farah_2dof", "iso5982_2dof", "griffin_2dof"])
def test_2dof_bodies_against_the_state_space_of_eq_1_2(name):
    body = literature_body(name)
    f, z = _state_space_modes(*body.matrices())
    row = next(r for r in literature_table() if r["name"] == name)
    np.testing.assert_allclose(row["natural_frequency_hz"], f, rtol=1e-8)
    np.testing.assert_allclose(row["damping_ratio"], z, rtol=1e-8)
    assert 3.0 < row["natural_frequency_hz"][0] < 8.0  # a standing body's first resonance


def test_a_mass_share_needs_a_persons_mass_and_unknown_names_are_refused():
    assert LITERATURE_BODIES["falati_sdof"].parameters(person_mass_kg=72.0)["m"] == pytest.approx(24.0)
    with pytest.raises(HsiloopError, match="person_mass_kg"):
        LITERATURE_BODIES["falati_sdof"].parameters(person_mass_kg=-1.0)
    with pytest.raises(HsiloopError, match="unknown body 'gryffin_sdof'"):
        literature_body("gryffin_sdof")


def test_both_readings_of_the_body_frequency_gamma():
    # Gamma(8.143, 1.429) has mean 5.70: 5.70 rad/s (0.91 Hz) as printed, 5.70 Hz read in Hz.
    printed = thesis_priors("table_4_6", "o").derived[0]
    in_hz = thesis_priors("table_4_6_hz", "o").derived[0]
    values = {"o.k": np.array([1e5]), "o.m": np.array([72.0]), "o.c": np.array([1e3])}
    f_hz = np.sqrt(1e5 / 72.0) / (2 * np.pi)
    assert printed.distribution.mean == pytest.approx(5.698, abs=1e-3)
    assert in_hz.label.endswith("/ (2 pi)") and not printed.label.endswith("/ (2 pi)")
    assert in_hz.function(values)[0] == pytest.approx(f_hz)
    assert printed.function(values)[0] == pytest.approx(2 * np.pi * f_hz)
    assert thesis_priors("table_4_8_hz", "o").derived[0].label.endswith("/ (2 pi)")


def test_priors_centred_on_each_literature_body():
    for body in LITERATURE_BODIES.values():
        spec = thesis_priors(f"literature_{body.name}", "o")
        values = body.parameters(person_mass_kg=74.0)
        assert {k.removeprefix("o.") for k in spec.blocks} == set(values)
        for key, v in values.items():
            assert np.exp(spec.blocks[f"o.{key}"].mu) == pytest.approx(v)  # the lognormal's median


def test_table_1_1_modal_mass_from_the_mass_rows_and_the_mass_models_miss():
    plain = falati_slab("plain")
    # One 75 kg mass moves 8.0 Hz to 7.7 Hz: M = 75 / ((8.0 / 7.7)^2 - 1) = 944 kg.
    assert plain.modal_mass_kg == pytest.approx(75.0 / ((8.0 / 7.7) ** 2 - 1.0))
    assert plain.mass_rows["one mass"]["predicted"][0] == pytest.approx(7.7, abs=1e-6)
    screed = falati_slab("two screed layers")
    for row in ("one mass", "two masses"):
        assert screed.mass_rows[row]["predicted"][0] == pytest.approx(
            FALATI_TABLE_1_1["two screed layers"][row][0], abs=0.05
        )


def test_table_1_1_a_mass_cannot_give_the_occupied_damping_a_body_moves_it_the_right_way():
    rows = table_1_1_predictions()
    assert [(r["slab"], r["row"]) for r in rows] == [
        ("plain", "one person"),
        ("two screed layers", "one person"),
        ("two screed layers", "two persons"),
    ]
    for r in rows:
        f_meas, z_meas = r["measured"]
        empty_z = FALATI_TABLE_1_1[r["slab"]]["empty"][1]
        z_mass = r["predicted"]["mass"][1]
        # A mass only lowers the damping ratio (c fixed, M grows): it cannot reach 3.1-3.8 %.
        assert z_mass < empty_z < z_meas
        for name in LITERATURE_BODIES:
            f_body, z_body = r["predicted"][name]
            assert z_body > empty_z, (r["row"], name)  # every body adds damping, as the people did
            assert abs(f_body - f_meas) < 0.3
        # The best body comes within a fifth of the measured damping; the mass is off by a factor of three.
        best = min(abs(r["predicted"][n][1] - z_meas) for n in LITERATURE_BODIES)
        assert best < 0.2 * z_meas and abs(z_mass - z_meas) > 0.6 * z_meas


STUDY = """
[study]
name = "people"
seed = 1
[data]
virtual_lab = {{ configuration = "B", seed = 1 }}
[structure]
model = "PolesZeros"
priors = "table_3_2"
[people.P1]
mass_kg = {mass}
height_m = 1.73
[models.P1body]
occupant = "SDOFBody"
occupant_name = "P1"
condition = "P1"
priors = "{table}"
[models.P1PI]
occupant = "PI"
occupant_name = "P1"
condition = "P1"
priors = "table_4_3"
"""


def test_a_persons_measured_mass_sets_the_body_mass_prior():
    study = parse_study(STUDY.format(mass="73.0", table="table_4_6_hz"))
    assert study.people["P1"].height_m == 1.73
    body, pi = study.models
    assert body.occupant_mass_kg == 73.0 and pi.occupant_mass_kg is None  # a controller has no mass
    prior = prepare(study).models["P1body"].occupant_prior
    assert prior.blocks["P1.m"].mu == 73.0 and "measured mass, 73 kg" in prior.sources["P1.m"]
    # Per condition, and Falati's body takes a third of the person.
    study = parse_study(STUDY.format(mass='{ P1 = 67.0, "*" = 70.0 }', table="literature_falati_sdof"))
    prior = prepare(study).models["P1body"].occupant_prior
    assert prior.blocks["P1.m"].mu == pytest.approx(67.0 / 3)


@pytest.mark.parametrize(
    "mass, message",
    [
        ("-73.0", "expected a number >= 10, received -73"),
        ("700.0", r"people\.P1\.mass_kg \(line \d+\): at most 300, received 700"),
        ("5.0", r"people\.P1\.mass_kg \(line \d+\): expected a number >= 10, received 5"),
        ("{ P1 = 500.0 }", r"people\.P1\.mass_kg\.P1 .*at most 300"),
        ("{ P9 = 70.0 }", r"people\.P1\.mass_kg\.P9.*no such condition"),
    ],
)
def test_bad_people_entries_are_one_line_with_the_key(mass, message):
    with pytest.raises(HsiloopError, match=message):
        parse_study(STUDY.format(mass=mass, table="table_4_6"))
