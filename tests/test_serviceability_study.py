"""The study's [[serviceability]] load cases: validation, the stage, the summary, the report and the CLI (issue 15)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hsiloop import HsiloopError

from .test_reliability import _study

WALKING = """
[[serviceability]]
name = "walking"
models = ["PI", "PD"]
weight_n = 700.0
factors = [0.4, 0.1, 0.1]
pacing_hz = [1.6, 2.6]
n_pacing = 21
measure = "weighted_rms"
weighting = "Wb"
limit_m_s2 = {limit}
mass_kg = 72.0
n_draws = 300
source = "test factors; test limit"
"""

HEEL_DROP = """
[[serviceability]]
name = "heel drop"
models = ["PI"]
load = "transient"
force_file = "heel.csv"
measure = "mtvv"
weighting = "Wb"
limit_m_s2 = 0.05
mass_kg = 72.0
n_draws = 100
"""


RESPONSE_FACTOR = """
[[serviceability]]
name = "walking R"
models = ["PI"]
weight_n = 700.0
factors = [0.4, 0.1, 0.1]
pacing_hz = [1.6, 2.6]
n_pacing = 21
measure = "response_factor"
floor_use = "office"
mass_kg = 72.0
n_draws = 300
"""


JUMPING = """
[[serviceability]]
name = "jumping"
models = ["PI"]
weight_n = 700.0
contact_ratio = 0.5
n_harmonics = 3
pacing_hz = [1.5, 2.8]
measure = "weighted_rms"
limit_m_s2 = 0.5
n_draws = 200
source = "contact ratio of high-impact jumping (test)"
"""


def _heel_drop(folder, rate_hz=1000.0):
    """A 50 ms, 1.5 kN half-sine (a heel drop), as two columns: time, force."""
    t = np.arange(0, 0.3, 1 / rate_hz)
    force = np.where(t < 0.05, 1500.0 * np.sin(np.pi * t / 0.05), 0.0)
    (folder / "heel.csv").write_text("time_s,force_n\n" + "\n".join(f"{a:.6f},{b:.6f}" for a, b in zip(t, force)))


def test_load_cases_run_from_the_command_line_checkpoint_and_resume(tmp_path):
    from hsiloop.cli import main
    from hsiloop.study import validate_summary

    study = _study(tmp_path)
    _heel_drop(tmp_path)
    study.write_text(study.read_text() + WALKING.format(limit=0.5) + HEEL_DROP + RESPONSE_FACTOR + JUMPING)
    out = tmp_path / "out"
    assert main(["serviceability", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    validate_summary(summary)
    cases = summary["studies"]["tiny"]["serviceability"]
    walking = cases["walking"]
    assert walking["limit"] == 0.5 and walking["measure"] == "weighted_rms" and walking["weighting"] == "Wb"
    assert set(walking["models"]) == {"PI"} and "PD" in walking["failures"]  # PD's calibration fails in `tiny`
    pi = walking["models"]["PI"]
    lo, hi = pi["occupied"]["interval_95"]
    assert 0 < lo <= pi["occupied"]["median"] <= hi
    # A PI person adds far more damping than a 72 kg mass would: the occupied response is the smaller.
    assert pi["occupied"]["median"] < 0.5 * pi["mass_only"]["median"]
    assert pi["occupied"]["verdict"] in ("meets", "exceeds", "cannot tell") and "walking" in pi["text"]
    # The response factor is the Wb-weighted r.m.s. over 0.005 m/s^2, against the office's 4 (cited). Each case
    # draws its own 300 posterior draws: the medians agree to their Monte Carlo error (95 % band ~5 % wide).
    factor = cases["walking R"]
    assert factor["limit"] == 4.0 and factor["measure"] == "response_factor" and "SCI P354" in factor["source"]
    r = factor["models"]["PI"]["occupied"]
    assert r["median"] == pytest.approx(pi["occupied"]["median"] / 0.005, rel=0.01)
    assert r["interval_95"][0] > 4.0 and r["verdict"] == "exceeds"
    # Jumping at contact ratio 0.5: harmonic 1's factor pi / 2 against walking's 0.4, the response the larger.
    jumping = cases["jumping"]
    assert "half-sine pulses, contact ratio 0.5" in jumping["source"] and "(test)" in jumping["source"]
    assert jumping["models"]["PI"]["occupied"]["median"] > pi["occupied"]["median"]
    heel = cases["heel drop"]["models"]["PI"]
    assert heel["occupied"]["median"] > 0 and heel["mass_only"]["median"] > heel["occupied"]["median"]
    history = heel["history"]  # the acceleration band over time, a transient case's only
    assert len(history["time_s"]) == len(history["occupied"]["median"]) == len(history["mass_only"]["upper"])
    assert all(lo <= mid <= hi for lo, mid, hi in zip(*(history["occupied"][k] for k in ("lower", "median", "upper"))))
    assert "history" not in pi
    files = summary["studies"]["tiny"]["files"]["figures"]
    assert {"serviceability_walking", "serviceability_heel drop", "serviceability_history_heel drop"} <= set(files)
    assert "serviceability_history_walking" not in files
    report = (out / "report.html").read_text()
    assert "<h3>Serviceability</h3>" in report and "walking: Wb weighted_rms [m/s^2]" in report
    assert "walking R: Wb response_factor against 4" in report
    checkpoints = out / ".hsiloop" / "checkpoints" / "tiny"
    assert (checkpoints / "serviceability_walking.npz").exists() and (
        checkpoints / "serviceability_heel_drop.npz"
    ).exists()
    # Resumed: the load cases come from their checkpoints, the same numbers.
    assert main(["serviceability", str(study), "--out", str(out), "--quiet", "--workers", "1", "--resume"]) == 0
    assert json.loads((out / "summary.json").read_text())["studies"]["tiny"]["serviceability"] == cases


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("weight_n = 700.0\n", "", r"serviceability\[0\]\.weight_n.*is needed by a harmonic load"),
        ('measure = "weighted_rms"', 'measure = "vdv"', r"measure.*expected one of 'peak', 'rms', 'weighted_rms'"),
        ('models = ["PI", "PD"]', 'models = ["PJ"]', r"models\[0\].*expected one of 'PI', 'PD'"),
        ("pacing_hz = [1.6, 2.6]", "pacing_hz = [2.6, 1.6]", r"pacing_hz.*low < high"),
        ("limit_m_s2 = {limit}", "limit_m_s2 = -1.0", r"limit_m_s2.*expected a number > 0"),
        ("n_pacing = 21", 'n_pacing = "21"', r"n_pacing.*expected an integer"),
        ('weighting = "Wb"', 'weighting = "Wx"', r"weighting.*expected one of 'Wb', 'Wk', 'Wd'"),
    ],
)
def test_bad_load_cases_are_one_line_naming_the_key(tmp_path, old, new, message):
    _bad_case(tmp_path, WALKING.replace(old, new).format(limit=0.5), message)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('floor_use = "office"', "limit_m_s2 = 0.02", r"limit_m_s2.*is an acceleration"),
        ('floor_use = "office"', 'floor_use = "office"\nlimit_response_factor = 8.0', r"floor_use.*expected one of"),
        ('floor_use = "office"', 'floor_use = "hotel"', r"floor_use.*expected one of 'hospital', 'residential'"),
        ('floor_use = "office"', 'floor_use = "office"\nweighting = "Wd"', r"weighting.*vertical weighting"),
        ('measure = "response_factor"', 'measure = "weighted_rms"', r"floor_use.*is a response factor's limit"),
        ('floor_use = "office"\n', "", r"floor_use.*expected one of floor_use or limit_response_factor"),
    ],
)
def test_bad_response_factor_cases_are_one_line_naming_the_key(tmp_path, old, new, message):
    _bad_case(tmp_path, RESPONSE_FACTOR.replace(old, new), message)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("n_harmonics = 3", "n_harmonics = 3\nfactors = [0.4]", r"contact_ratio.*factors or contact_ratio, not both"),
        ("n_harmonics = 3", "n_harmonics = 3\nphases_rad = [0.1, 0.2, 0.3]", r"phases_rad.*follow from contact_ratio"),
        ("contact_ratio = 0.5", "contact_ratio = 1.5", r"contact_ratio.*1"),
        ("contact_ratio = 0.5\n", "", r"factors.*is needed by a harmonic load"),
    ],
)
def test_bad_jumping_cases_are_one_line_naming_the_key(tmp_path, old, new, message):
    _bad_case(tmp_path, JUMPING.replace(old, new), message)


def _bad_case(tmp_path, case, message):
    from hsiloop.study import load_study

    study = _study(tmp_path)
    study.write_text(study.read_text() + case)
    with pytest.raises(HsiloopError, match=message):
        load_study(study)


def test_a_response_factor_limit_of_another_guide_is_the_studys():
    from hsiloop.serviceability import RESPONSE_FACTOR_LIMITS
    from hsiloop.study.config import ServiceabilitySpec

    spec = ServiceabilitySpec(
        name="w",
        models=("PI",),
        weight_n=700.0,
        factors=(0.4,),
        pacing_hz=(2.0,),
        measure="response_factor",
        limit_response_factor=8.0,
        source="CCIP-016, general office",
    )
    assert spec.limit == 8.0 and spec.cited_source == "CCIP-016, general office"
    used = ServiceabilitySpec(**{**spec.__dict__, "limit_response_factor": None, "floor_use": "residential"})
    assert used.limit == 2.0 and "CCIP-016" in used.cited_source and "SCI P354" in used.cited_source
    # The study file's choices are the shipped table's uses.
    from typing import get_args, get_type_hints

    literal = get_args(get_type_hints(ServiceabilitySpec, include_extras=True)["floor_use"])[0]
    assert set(get_args(literal)) == set(RESPONSE_FACTOR_LIMITS)


@pytest.mark.parametrize(
    "content, message",
    [
        ("time_s,force_n\n0,1\n0.001,2\n0.003,1\n0.004,0\n", "evenly spaced"),
        ("a,b\n1,x\n", "expected numbers"),
        ("1\n2\n3\n4\n5\n", r"sampling_rate_hz.*is needed by a one-column force file"),
    ],
)
def test_bad_force_files_are_one_line(tmp_path, content, message):
    from hsiloop.study import load_study

    study = _study(tmp_path)
    (tmp_path / "heel.csv").write_text(content)
    study.write_text(study.read_text() + HEEL_DROP)
    with pytest.raises(HsiloopError, match=message):
        load_study(study)


def test_two_load_cases_may_not_share_a_name_and_the_command_needs_one(tmp_path, capsys):
    from hsiloop.cli import main
    from hsiloop.study import load_study

    study = _study(tmp_path)
    assert main(["serviceability", str(study), "--out", str(tmp_path / "o")]) == 2
    assert "no [[serviceability]] load case" in capsys.readouterr().err and not (tmp_path / "o").exists()
    study.write_text(study.read_text() + WALKING.format(limit=0.5) + WALKING.format(limit=0.2))
    with pytest.raises(HsiloopError, match="load case"):
        load_study(study)
