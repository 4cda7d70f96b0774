"""Study files: prior tables as printed or from the literature, derived priors replaced or removed, measured
masses, the virtual lab's realism and several hits per role, and the warnings a study raises."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop.errors import HsiloopError
from hsiloop.inference.distributions import Normal
from hsiloop.study import parse_study, prepare

BASE = """
[study]
name = "priors"
seed = 1

[data]
virtual_lab = {{ configuration = "A", seed = 3{lab} }}

[frf]
force_window_s = 0.2
[frf.overrides.empty]
exponential_tau_s = 1.0

[structure]
model = "SDOF"
priors = "table_3_1"

[models.body]
occupant = "{occupant}"
condition = "occupied"
priors = {priors}
{extra}
"""


def _study(*, occupant="SDOFBody", priors='"table_4_6"', extra="", lab=""):
    return parse_study(BASE.format(occupant=occupant, priors=priors, extra=extra, lab=lab), "<test>")


def test_the_thesis_gamma_prior_is_flagged_and_the_literature_set_is_not():
    prepared = prepare(_study())
    assert any("body: uses Tables 4.6/4.8's prior" in w and "0.91 Hz" in w for w in prepared.warnings)
    literature = prepare(_study(priors='"body_sdof_literature"'))
    assert not any("Gamma(8.143" in w for w in literature.warnings)
    spec = literature.models["body"].occupant_prior
    keys = {d.key: d for d in spec.derived}
    assert set(keys) == {"natural_frequency_hz", "damping_ratio"}
    # The literature prior's frequency is in Hz: a 74 kg body at 5.3 Hz sits at its median.
    m = 74.0
    k = (2 * np.pi * 5.3) ** 2 * m
    value = keys["natural_frequency_hz"].function({"occupant1.k": np.array([k]), "occupant1.m": np.array([m])})
    assert value[0] == pytest.approx(5.3)
    zeta = keys["damping_ratio"].function(
        {
            "occupant1.c": np.array([2 * 0.4 * np.sqrt(k * m)]),
            "occupant1.k": np.array([k]),
            "occupant1.m": np.array([m]),
        }
    )
    assert zeta[0] == pytest.approx(0.4)


def test_derived_priors_and_constraints_can_be_removed_or_replaced():
    removed = prepare(_study(priors='{ table = "table_4_6", derived = { natural_frequency = "none" } }'))
    assert removed.models["body"].occupant_prior.derived == []
    assert not any("Gamma(8.143" in w for w in removed.warnings)
    replaced = prepare(
        _study(
            priors='{ table = "table_4_6", derived = { natural_frequency = { quantity = "sqrt(k / m) / (2 pi)", '
            'distribution = "LogNormal", mu = 1.6, sigma = 0.3 } } }'
        )
    )
    (d,) = replaced.models["body"].occupant_prior.derived
    assert d.key == "natural_frequency" and "(2 pi)" in d.label
    two = prepare(
        _study(
            occupant="TwoDOFBody",
            priors='{ table = "table_4_8", constraints = { damping_ratios = "none" }, '
            'derived = { total_mass = "none" } }',
        )
    )
    spec = two.models["body"].occupant_prior
    assert spec.constraints == [] and [x.key for x in spec.derived] == ["natural_frequency"]
    with pytest.raises(
        HsiloopError, match=r"models.body.priors.derived.omega \(line \d+\): no such derived prior to remove"
    ):
        prepare(_study(priors='{ table = "table_4_6", derived = { omega = "none" } }'))
    with pytest.raises(HsiloopError, match=r"derived.f \(line \d+\): cannot read the quantity 'k \* m'"):
        _study(
            priors='{ table = "table_4_6", derived = { f = { quantity = "k * m", distribution = "Normal", mu = 1, sigma = 1 } } }'
        )
    with pytest.raises(HsiloopError, match=r"derived.f \(line \d+\): x is not a parameter of this model"):
        prepare(
            _study(
                priors='{ table = "table_4_6", derived = { f = { quantity = "sqrt(x / m)", distribution = "Normal", '
                "mu = 1, sigma = 1 } } }"
            )
        )


def test_a_measured_mass_sets_the_body_mass_prior():
    sdof = prepare(_study(extra="occupant_mass_kg = 67.0")).models["body"].occupant_prior
    assert isinstance(sdof.blocks["occupant1.m"], Normal) and sdof.blocks["occupant1.m"].mu == 67.0
    two = prepare(_study(occupant="TwoDOFBody", priors='"table_4_8"', extra="occupant_mass_kg = 73.0"))
    total = [d for d in two.models["body"].occupant_prior.derived if d.key == "total_mass"]
    assert len(total) == 1 and total[0].distribution.mu == 73.0
    with pytest.raises(HsiloopError, match=r"models.body.occupant_mass_kg .*applies to the body models"):
        _study(occupant="PI", priors='"table_4_3"', extra="occupant_mass_kg = 67.0")
    with pytest.raises(HsiloopError, match=r"occupant_mass_kg .*at most 300, received 6700"):
        _study(extra="occupant_mass_kg = 6700.0")


def test_virtual_lab_realism_and_several_hits_per_role():
    prepared = prepare(_study(lab=', realism = "measured-like", hits = { D2 = 3 }, test = { cutoff_s = 12.0 }'))
    cond = prepared.conditions["empty"]
    assert cond.roles == ("D1", "D2", "D2", "D2", "D3")
    d1, d2, d3 = cond.by_role()
    assert (len(d1), len(d2), len(d3)) == (1, 3, 1)
    gains = [r.metadata["gain"] for r in cond.records]
    assert np.std(gains) > 0.005  # 8 % scatter between hits
    assert any("exact zeros before the impact" in w for w in prepared.warnings)
    # The measured-like preset's 0.2 % frequency drift: named, with the setting that models it.
    assert any("peak frequencies spread" in w and 'between_hits = "gain_and_drift"' in w for w in prepared.warnings)
    with pytest.raises(HsiloopError, match=r"data.virtual_lab.realism .*'lab'"):
        _study(lab=', realism = "lab"')
    with pytest.raises(
        HsiloopError, match=r"data.virtual_lab.test.gain_scatter \(line \d+\): at most 0.3, received 0.9"
    ):
        prepare(_study(lab=", test = { gain_scatter = 0.9 }"))


def test_several_records_per_role_from_files(tmp_path):
    from hsiloop.cli import main

    text = BASE.format(occupant="SDOFBody", priors='"table_4_6"', extra="", lab=", hits = { D2 = 2 }")
    study = tmp_path / "s.toml"
    study.write_text(text)
    assert main(["simulate", str(study), "--out", str(tmp_path / "files")]) == 0
    written = (tmp_path / "files" / "study.toml").read_text()
    assert written.count('role = "D2"') == 2 * 2  # two conditions, two D2 hits each
    prepared = prepare(parse_study(written, str(tmp_path / "files" / "study.toml"), base=tmp_path / "files"))
    assert prepared.conditions["occupied"].roles == ("D1", "D2", "D2", "D3")


def test_a_record_still_ringing_without_an_exponential_window_is_flagged():
    text = BASE.format(occupant="SDOFBody", priors='"body_sdof_literature"', extra="", lab="")
    ringing = prepare(parse_study(text.replace("[frf.overrides.empty]\nexponential_tau_s = 1.0\n", ""), "<test>"))
    # The empty slab (0.12 % damping) decays with a 25 s time constant: a 20 s record ends ringing.
    assert any(w.startswith("records empty D1, empty D2, empty D3: the response still rings") for w in ringing.warnings)
    windowed = prepare(parse_study(text, "<test>"))
    assert not any("still rings" in w and "empty" in w for w in windowed.warnings)
