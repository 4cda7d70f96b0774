"""Priors from the records (thesis chapter 3.3): peak picking, half-power and free-decay damping, eq. 3.2, and
the derived priors' coverage of the virtual lab's true structures over many seeds."""

from __future__ import annotations

import textwrap
import tomllib

import numpy as np
import pytest

from hsiloop import SDOF, ClosedLoop
from hsiloop.cli import main
from hsiloop.configurations import (
    CONFIGURATION_A_STRUCTURE,
    CONFIGURATION_B_STRUCTURE,
    configuration_a,
    configuration_b,
)
from hsiloop.errors import HsiloopError
from hsiloop.identification import Inventory, free_decay, pick_modes, structure_priors
from hsiloop.measurements import ImpactTest, estimate_frf, measured_like, simulate_hits
from hsiloop.study import load_study, parse_study, prepare

TRUE_A = configuration_a(None).modes()
TRUE_B = configuration_b().modes()


def _z(entry, truth: float) -> float:
    """Distance of the truth from a normal prior's mean in its sds; 0 inside a uniform's support, inf outside."""
    s = entry.spec
    if s["distribution"] == "Uniform":
        return 0.0 if s["lower"] <= truth <= s["upper"] else np.inf
    return (truth - s["mu"]) / s["sigma"]


@pytest.mark.parametrize("seed", range(4))
def test_free_decay_matches_the_exact_damping_within_its_stated_error(seed):
    # Configuration A (0.125 %, isolated) and both of B's modes (0.8 %, 0.3 %, 0.46 Hz apart, so the band-pass
    # must be narrow). The least-squares slope's standard error ignores that band-passed peaks are correlated,
    # so the bar is three standard errors plus 1 % of the value.
    r = simulate_hits(configuration_a(None), seed, 1)[0]
    d = free_decay(r, TRUE_A.natural_frequency_rad_s[0])
    assert abs(d.damping_ratio - TRUE_A.damping_ratio[0]) < 3 * d.damping_ratio_se + 0.01 * TRUE_A.damping_ratio[0]
    assert d.n_cycles > 50
    r = simulate_hits(configuration_b(), seed, 1)[0]
    for i in range(2):
        d = free_decay(r, TRUE_B.natural_frequency_rad_s[i], half_bandwidth_rad_s=1.2)
        assert abs(d.damping_ratio - TRUE_B.damping_ratio[i]) < 3 * d.damping_ratio_se + 0.01 * TRUE_B.damping_ratio[i]


def test_half_power_and_free_decay_agree_where_both_are_good():
    # A 2 % SDOF without a window on 40 s records: the half-power band spans 16 lines.
    loop = ClosedLoop(SDOF(m=100.0, c=2 * 0.02 * np.sqrt(4e5 * 100), k=4e5))
    for seed in range(3):
        recs = simulate_hits(loop, seed, 1, test=ImpactTest(duration_s=40.0))
        mode = pick_modes([estimate_frf(recs)], n_poles=1)[0]
        decay = free_decay(recs[0], mode.omega_rad_s)
        assert mode.damping_ratio == pytest.approx(0.02, rel=0.03)
        assert decay.damping_ratio == pytest.approx(0.02, rel=0.015)
        assert mode.omega_rad_s == pytest.approx(np.sqrt(4e3), rel=2e-3)


def test_the_window_correction_of_the_half_power_width():
    # The windowed FRF is the model at s = i omega + 1/tau: its half-power width is the structure's damping plus
    # 1 / (tau omega), which pick_modes removes and reports.
    recs = simulate_hits(configuration_a(None), 5, 1)
    mode = pick_modes([estimate_frf(recs, exponential_tau_s=1.0)], n_poles=1)[0]
    w = TRUE_A.natural_frequency_rad_s[0]
    assert mode.window_damping_ratio == pytest.approx(1 / w, rel=3e-3)
    assert mode.apparent_damping_ratio == pytest.approx(TRUE_A.damping_ratio[0] + 1 / w, rel=0.02)
    # What is left is the difference of two close numbers: 0.15 % against the true 0.125 %.
    assert abs(mode.damping_ratio - TRUE_A.damping_ratio[0]) < 0.5 * TRUE_A.damping_ratio[0]


def test_poles_and_zeros_are_picked_one_to_one():
    recs = simulate_hits(configuration_b(), 7, 2)
    modes = pick_modes(
        [estimate_frf([r], exponential_tau_s=4.0) for r in recs], n_poles=2, n_zeros=1, band_rad_s=(18, 28)
    )
    assert [m.kind for m in modes] == ["pole", "pole", "zero"]
    expected = [21.8, 24.7, 22.7]
    for m, e in zip(modes, expected):
        assert m.omega_rad_s == pytest.approx(e, rel=0.01)  # Table 3.2's 1 % sd covers peak picking's bias
        assert len(m.omega_hits_rad_s) == 2


@pytest.mark.parametrize("realism", ["thesis", "measured-like"])
def test_derived_priors_contain_the_true_structure_over_20_seeds(realism):
    # Issue 16's check: every parameter within two sds (inside the support for the uniform damping ranges), on
    # configurations A and B, clean and measured-like, each seed one D1 hit (the default) and three hits.
    test = measured_like() if realism == "measured-like" else None
    worst: dict[str, float] = {}
    for seed in range(20):
        hits = 1 + 2 * (seed % 2)
        recs = simulate_hits(configuration_a(None), 1000 + seed, hits, test=test)
        frfs = [estimate_frf([r], exponential_tau_s=1.0, force_window_s=0.2) for r in recs]
        for e in structure_priors(recs, frfs).entries:
            worst[f"A.{e.parameter}"] = max(
                worst.get(f"A.{e.parameter}", 0), abs(_z(e, CONFIGURATION_A_STRUCTURE[e.parameter]))
            )
        recs = simulate_hits(configuration_b(), 2000 + seed, hits, test=test)
        frfs = [estimate_frf([r], exponential_tau_s=4.0, force_window_s=0.2) for r in recs]
        for e in structure_priors(recs, frfs, model="PolesZeros", band_rad_s=(18, 28)).entries:
            worst[f"B.{e.parameter}"] = max(
                worst.get(f"B.{e.parameter}", 0), abs(_z(e, CONFIGURATION_B_STRUCTURE[e.parameter]))
            )
    assert set(worst) == {"A.m", "A.c", "A.k", *(f"B.{k}" for k in CONFIGURATION_B_STRUCTURE)}
    assert max(worst.values()) < 2.0, worst


def test_the_inventory_is_eq_3_2_and_sets_the_mass():
    # The thesis: two 178 kg blocks plus 0.2357 of the truss; 89 kg of truss makes Table 3.1's 377 kg.
    inv = Inventory({"blocks": 356.0}, {"truss": 89.1})
    assert inv.mass_kg == pytest.approx(356.0 + 33 / 140 * 89.1)
    assert inv.mass_sd_kg == pytest.approx(0.1 * inv.mass_kg)
    recs = simulate_hits(configuration_a(None), 3, 1)
    frfs = [estimate_frf(recs, exponential_tau_s=1.0)]
    priors = {e.parameter: e for e in structure_priors(recs, frfs, inventory=inv).entries}
    assert priors["m"].spec == {"distribution": "Normal", "mu": inv.mass_kg, "sigma": inv.mass_sd_kg}
    assert "eq. 3.2" in priors["m"].source
    # k and c follow the inventory's mass: omega^2 m and 2 zeta omega m.
    w = TRUE_A.natural_frequency_rad_s[0]
    assert priors["k"].spec["mu"] == pytest.approx(w**2 * inv.mass_kg, rel=0.01)
    assert priors["c"].spec["mu"] == pytest.approx(2 * TRUE_A.damping_ratio[0] * w * inv.mass_kg, rel=0.05)
    # Without the inventory the FRF's gain gives the mass (the lab's 350.8 kg).
    priors = {e.parameter: e for e in structure_priors(recs, frfs).entries}
    assert priors["m"].spec["mu"] == pytest.approx(350.8, rel=0.01)


@pytest.mark.parametrize(
    "lumped, message",
    [({"blocks": -356.0}, "lumped_masses_kg.blocks"), ({}, "expected lumped_masses_kg and/or distributed_masses_kg")],
)
def test_a_bad_inventory_is_one_clear_error(lumped, message):
    with pytest.raises(HsiloopError, match=message):
        Inventory(lumped)


def test_a_band_without_a_peak_and_a_decay_too_short_are_clear_errors():
    recs = simulate_hits(configuration_a(None), 1, 1)
    frf = estimate_frf(recs, exponential_tau_s=1.0)
    with pytest.raises(HsiloopError, match=r"has 0 peak\(s\) between .* fewer than the 1 pole pair"):
        pick_modes([frf], n_poles=1, band_rad_s=(40.0, 60.0))  # rising to the mass line: no local maximum
    short = simulate_hits(configuration_a(None), 1, 1, test=ImpactTest(duration_s=4.6, pretrigger_s=4.0))[0]
    with pytest.raises(HsiloopError, match="fewer than the 4 needed"):
        free_decay(short, TRUE_A.natural_frequency_rad_s[0])


STUDY = """
[study]
name = "from records"
seed = 5

[data]
virtual_lab = {{ configuration = "A", seed = 2, realism = "measured-like", hits = {{ D1 = 3, D2 = 1, D3 = 1 }} }}

[frf]
force_window_s = 0.2
exponential_tau_s = 1.0
selection = {{ method = "peak", n_points = 25 }}

[structure]
model = "SDOF"
priors = {priors}
{inventory}

[models.PI]
occupant = "PI"
condition = "occupied"
priors = "table_4_3"
"""


def _study(tmp_path, priors='"from_records"', inventory=""):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY.format(priors=priors, inventory=inventory)))
    return path


def test_a_study_prepares_with_priors_from_records_and_says_where_each_came_from(tmp_path):
    inventory = "[structure.inventory]\nlumped_masses_kg = { blocks = 330.0 }\ndistributed_masses_kg = { truss = 89.0 }"
    prepared = prepare(load_study(_study(tmp_path, inventory=inventory)))
    prior = prepared.structure_prior
    assert set(prior.blocks) == {"structure.m", "structure.c", "structure.k"}
    assert "eq. 3.2" in prior.sources["structure.m"] and "free decay" in prior.sources["structure.c"]
    assert prepared.record_priors is not None and len(prepared.record_priors.hits) == 3  # the D1 hits
    assert prior.blocks["structure.m"].mu == pytest.approx(330.0 + 33 / 140 * 89.0)


def test_the_priors_command_writes_a_file_a_study_reads_back(tmp_path, capsys):
    study = _study(tmp_path, priors='"table_3_1"')
    out = tmp_path / "priors.toml"
    assert main(["priors", str(study), "--out", str(out)]) == 0
    text = out.read_text()
    data = tomllib.loads(text)
    assert data["structure"]["model"] == "SDOF" and set(data["structure"]["priors"]) == {"m", "c", "k"}
    assert all(entry["source"] for entry in data["structure"]["priors"].values())
    assert main(["priors", str(study), "--out", str(out)]) == 2  # never replaced without --force
    assert "exists" in capsys.readouterr().err
    # The file, with one entry overridden inline, as a study's priors.
    reread = _study(
        tmp_path, priors='{ file = "priors.toml", k = { distribution = "Uniform", lower = 3.0e5, upper = 5.0e5 } }'
    )
    prepared = prepare(load_study(reread))
    assert prepared.structure_prior.blocks["structure.m"].mu == pytest.approx(data["structure"]["priors"]["m"]["mu"])
    assert type(prepared.structure_prior.blocks["structure.k"]).__name__ == "Uniform"
    assert prepared.structure_prior.sources["structure.m"] == data["structure"]["priors"]["m"]["source"]


@pytest.mark.parametrize(
    "structure, message",
    [
        ('model = "SDOF"\npriors = { file = "missing.toml" }', "priors file .* not found"),
        (
            'model = "SDOF"\npriors = "from_records"\n[structure.inventory]\nlumped_masses_kg = { blocks = -3.0 }',
            r"structure\.inventory\.lumped_masses_kg\.blocks .*expected a number > 0",
        ),
        (
            'model = "PolesZeros"\npriors = "from_records"\n[structure.inventory]\nlumped_masses_kg = { blocks = 3.0 }',
            "no mass parameter",
        ),
        (
            'model = "SDOF"\npriors = "table_3_1"\n[structure.inventory]\nlumped_masses_kg = { blocks = 3.0 }',
            "from_records",
        ),
    ],
)
def test_bad_prior_sources_are_one_line_with_the_key(tmp_path, structure, message):
    text = (
        f'[study]\nname = "x"\nseed = 1\n[data]\nvirtual_lab = {{ configuration = "A", seed = 1 }}\n[structure]\n{structure}\n'
        '[models.PI]\noccupant = "PI"\ncondition = "occupied"\npriors = "table_4_3"\n'
    )
    with pytest.raises(HsiloopError, match=message):
        parse_study(text, "s.toml", base=tmp_path)


def test_an_occupant_cannot_take_priors_from_records():
    text = (
        '[study]\nname = "x"\nseed = 1\n[data]\nvirtual_lab = { configuration = "A", seed = 1 }\n[structure]\n'
        'model = "SDOF"\npriors = "table_3_1"\n[models.PI]\noccupant = "PI"\ncondition = "occupied"\npriors = "from_records"\n'
    )
    with pytest.raises(HsiloopError, match="only the structure's priors"):
        parse_study(text, "s.toml")
