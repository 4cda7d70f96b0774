"""The study workflow: study files, the pipeline, its outputs, the report, resume, and the CLI on bad input."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hsiloop.cli import main
from hsiloop.errors import HsiloopError
from hsiloop.study import load_study, parse_study, prepare
from hsiloop.study import pipeline as pipeline_module
from hsiloop.study.config import POSTERIOR_FILE_DRAWS
from hsiloop.study.summary_types import RunSummary, StudySummary

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# Small sampler and evidence settings: the same pipeline, a tenth of the work.
FAST = """
[sampler]
n_tmcmc = 500
n_chains = 16
n_iterations = 1500
burn_in = 750
n_predictive = 1000

[evidence]
neval = 2000
n_repeats = 6
tmcmc_runs = 2
tmcmc_samples = 500
prior_sensitivity = [10.0, 0.5]
"""

STUDY_A = (
    """
[study]
name = "small A"
seed = 11

[data]
virtual_lab = { configuration = "A", seed = 3 }

[frf]
force_window_s = 0.2
selection = { method = "peak", n_points = 25 }

[frf.overrides.empty]
exponential_tau_s = 1.0

[structure]
model = "SDOF"
priors = "table_3_1"

[models.PI]
occupant = "PI"
condition = "occupied"
priors = "table_4_3"

[models."SDOF body"]
occupant = "SDOFBody"
condition = "occupied"
priors = "table_4_6"
"""
    + FAST
)

STUDY_B = (
    """
[study]
name = "small B"
seed = 12

[data]
virtual_lab = { configuration = "B", seed = 4 }

[frf]
exponential_tau_s = 4.0
force_window_s = 0.2
selection = { method = "band", omega_min_rad_s = 18.0, omega_max_rad_s = 28.0 }

[structure]
model = "PolesZeros"
priors = "from_records"                 # no prior table: peak picking, free decay, the FRF's gain (issue 16)

[models.P1]
occupant = "PI"
occupant_name = "P1"
condition = "P1"
priors = "table_4_3"

[models.P2]
occupant = "PI"
occupant_name = "P2"
condition = "P2"
priors = "table_4_3"

[groups."P1+P2"]
condition = "P1+P2"
members = ["P1", "P2"]
"""
    + FAST
)


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """Both small studies run once through the CLI; the folder and its summary."""
    folder = tmp_path_factory.mktemp("small")
    a, b = _write(folder, "a.toml", STUDY_A), _write(folder, "b.toml", STUDY_B)
    out_a, out_b = folder / "out-a", folder / "out-b"
    assert main(["run", str(a), "--out", str(out_a), "--quiet"]) == 0
    assert main(["run", str(b), "--out", str(out_b), "--quiet"]) == 0
    return folder, json.loads((out_a / "summary.json").read_text()), json.loads((out_b / "summary.json").read_text())


def test_examples_load_and_prepare():
    for name, n_models in (("configuration_a.toml", 5), ("configuration_b.toml", 3)):
        study = load_study(EXAMPLES / name)
        assert len(study.models) == n_models
        prepared = prepare(study)
        assert set(prepared.conditions) == set(study.conditions())
        for cond in prepared.conditions.values():
            assert len(cond.observations) == 3 and all(o.values.size >= 25 for o in cond.observations)
    b = load_study(EXAMPLES / "configuration_b.toml")
    assert [g.name for g in b.groups] == ["P1+P2", "P1+P3", "P2+P3"]


def test_unknown_key_names_file_key_line_and_suggestion(tmp_path):
    text = STUDY_A.replace('occupant = "PI"\ncondition', 'ocupant = "PI"\ncondition')
    path = _write(tmp_path, "typo.toml", text)
    with pytest.raises(HsiloopError) as info:
        load_study(path)
    message = str(info.value)
    line = next(i for i, s in enumerate(path.read_text().splitlines(), 1) if s.startswith("ocupant"))
    assert str(path) in message and "models.PI.ocupant" in message and f"line {line}" in message
    assert "did you mean 'occupant'" in message


def test_summary_has_the_documented_shape(small_run):
    _, a, b = small_run
    assert a["schema_version"] == 11 and set(a["software"]) >= {"python", "hsiloop", "numpy"}
    from hsiloop.study import validate_summary

    validate_summary(a)  # the shipped JSON Schema
    validate_summary(b)
    broken = json.loads(json.dumps(a))
    broken["studies"]["small A"]["models"]["PI"]["ppc_coverage"] = 1.5
    with pytest.raises(
        HsiloopError, match=r"studies/small A/models/PI/ppc_coverage: 1.5 is greater than the maximum of 1"
    ):
        validate_summary(broken)
    study = a["studies"]["small A"]
    for name, p in study["structure"]["parameters"].items():
        assert p["hdi_95"][0] <= p["mean"] <= p["hdi_95"][1] and p["sd"] > 0, name
    for name in ("PI", "SDOF body"):
        m = study["models"][name]
        assert m["status"] == "ok"
        assert set(m["diagnostics"]) >= {"max_abs_geweke_z", "min_ess", "max_rhat", "converged"}
        assert 0 <= m["ppc_coverage"] <= 1
        assert set(m["log_evidence"]) == {"vegas", "tmcmc"}
        assert all(np.isfinite(e["value"]) and e["error"] > 0 for e in m["log_evidence"].values())
        mode = m["occupied_modes"][0]
        assert mode["frequency_hz"]["hdi_95"][0] <= mode["frequency_hz"]["mean"] <= mode["frequency_hz"]["hdi_95"][1]
        # Schema 2: predictive scores beside the evidence, both readings and the prior mass's parts.
        heldout, loo = m["predictive_scores"]["heldout_d3"], m["predictive_scores"]["loo"]
        assert np.isfinite(heldout["elpd"]) and heldout["se"] > 0 and heldout["n_points"] > 0
        assert np.isfinite(loo["elpd"]) and loo["se"] > 0 and loo["max_pareto_k"] is not None
        e = m["log_evidence"]["vegas"]
        assert e["normalisation"] == "thesis" and e["value"] == e["value_thesis_normalisation"]
        assert e["value_renormalised"] == pytest.approx(e["value"] - e["log_prior_mass"])
        assert set(e["log_prior_mass_parts"]) >= {"stability", "total"}
    k = study["bayes_factors_2lnK"]
    assert k["PI"]["SDOF body"] == pytest.approx(-k["SDOF body"]["PI"])
    ln_z = {n: study["models"][n]["log_evidence"]["vegas"]["value"] for n in ("PI", "SDOF body")}
    assert k["PI"]["SDOF body"] == pytest.approx(2 * (ln_z["PI"] - ln_z["SDOF body"]))
    # The data were generated by a PI occupant (Table 4.5 means): PI wins, and the
    # occupied structure has the PI's frequency and damping (5.02 Hz, 4.0 %, demo table).
    assert study["model_selection"]["occupied"]["best"] == "PI"
    selection = study["model_selection"]["occupied"]
    assert set(selection["prediction"]["heldout_d3"]["order"]) == {"PI", "SDOF body"}
    # Schema 8: every row holds its paired difference from every other candidate, antisymmetric.
    for ranking in selection["prediction"].values():
        rows = ranking["models"]
        pi_over_body = rows["PI"]["differences"]["SDOF body"]
        assert pi_over_body["difference"] == pytest.approx(-rows["SDOF body"]["differences"]["PI"]["difference"])
        assert pi_over_body["difference"] == pytest.approx(rows["PI"]["elpd"] - rows["SDOF body"]["elpd"])
        assert pi_over_body["se"] == rows["SDOF body"]["differences"]["PI"]["se"] > 0
    pairless = json.loads(json.dumps(a))
    loo_rows = pairless["studies"]["small A"]["model_selection"]["occupied"]["prediction"]["loo"]["models"]
    del loo_rows["PI"]["differences"]
    with pytest.raises(HsiloopError, match="differences"):
        validate_summary(pairless)
    assert selection["other_normalisation"]["normalisation"] == "renormalised"
    assert selection["verdict"]["evidence_best"] == "PI"
    assert "By evidence (the thesis' normalisation) the best model is PI" in selection["verdict"]["text"]
    assert "By prediction (log score of the held-out hits D3)" in selection["verdict"]["text"]
    pi_mode = study["models"]["PI"]["occupied_modes"][0]
    assert pi_mode["frequency_hz"]["hdi_95"][0] - 0.005 <= 5.023 <= pi_mode["frequency_hz"]["hdi_95"][1] + 0.005
    assert abs(pi_mode["damping_ratio"]["mean"] - 0.0398) < 0.003
    assert study["structure"]["modes"][0]["frequency_hz"]["mean"] == pytest.approx(5.259, abs=0.005)
    # Every occupant prior scaled (issue 11, section 5). PI's two boxes, which hold its draws, change its ln Z by
    # exactly -2 ln(factor) (the importance ratio over the same draws is exact for boxes). The SDOF body's draws
    # cannot tell either factor: its stiffness leans on its box's lower bound (the summary's warning), so a box
    # ten times wider reaches below it where the draws cannot see; and its sqrt(k/m) sits in the lower tail of
    # Table 4.6's Gamma, so a Gamma half as wide moves its posterior off the draws (the importance weights'
    # Pareto k above 0.5). New draws (transitional MCMC) tell both, with an error.
    sensitivity = study["model_selection"]["occupied"]["prior_sensitivity"]
    assert sensitivity["10"]["scope"] == "occupants"
    assert set(sensitivity["10"]["scaled_parameters"]["SDOF body"]) == {
        "occupant1.m",
        "occupant1.k",
        "occupant1.c",
        "sqrt(occupant1.k / occupant1.m)",
    }
    for factor in ("10", "0.5"):
        entry = sensitivity[factor]
        assert entry["change_log_z"]["PI"] == pytest.approx(-2 * np.log(float(factor)), abs=1e-9)
        assert entry["method"]["PI"] == "importance" and entry["change_log_z_error"]["PI"] == 0.0
        assert entry["posterior_cut"] == [] and entry["cut_reasons"] == {}
        assert entry["method"]["SDOF body"] == "tempered" and 0 < entry["change_log_z_error"]["SDOF body"] < 0.5
        body = entry["change_log_z"]["SDOF body"]
        assert entry["change_2lnK"]["PI"]["SDOF body"] == pytest.approx(2 * (entry["change_log_z"]["PI"] - body))
    assert sensitivity["10"]["pareto_k"]["SDOF body"] is None  # the edge: no weights computed
    assert sensitivity["0.5"]["pareto_k"]["SDOF body"] > 0.5
    group = b["studies"]["small B"]["groups"]["P1+P2"]
    assert group["members"] == ["P1", "P2"] and group["ppc_coverage"] >= 0.8
    # B's structure took its priors from its records: each entry says where it came from, and the posterior
    # found configuration B's K = 1/600 per kg.
    structure_b = b["studies"]["small B"]["structure"]
    assert "least-squares gain" in structure_b["priors"]["K"]["source"]
    assert "peak picking" in structure_b["priors"]["omega1"]["source"]
    assert len(structure_b["priors_from_records"]["modes"]) == 3
    k_b = structure_b["parameters"]["structure.K"]
    assert k_b["hdi_95"][0] * 0.97 <= 1 / 600 <= k_b["hdi_95"][1] * 1.03
    assert study["structure"]["priors"]["m"]["source"].startswith("table_3_1")


def test_the_report_names_the_winner_under_the_renormalised_reading_too(small_run, tmp_path, monkeypatch):
    # issue 13: the report under both normalisations. The small run read the evidence the thesis' way; the same
    # study with the prior renormalised resumes from its checkpoints and reruns only the evidence stages.
    folder, _, _ = small_run
    out = tmp_path / "renormalised"
    shutil.copytree(folder / "out-a", out)
    study = folder / "a-renormalised.toml"
    study.write_text(
        (folder / "a.toml").read_text().replace("[evidence]\n", '[evidence]\nnormalisation = "renormalised"\n')
    )
    ran = []
    original = pipeline_module._run_stage
    monkeypatch.setattr(
        pipeline_module, "_run_stage", lambda p, stage, inputs: ran.append(stage) or original(p, stage, inputs)
    )
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume", "--workers", "1"]) == 0
    assert ran and all(stage.startswith(("evidence/", "sensitivity/")) for stage in ran), ran
    summary = RunSummary.from_json(json.loads((out / "summary.json").read_text()))
    selection = summary.studies["small A"].model_selection["occupied"]
    assert summary.studies["small A"].evidence_normalisation == "renormalised"
    assert selection.other_normalisation is not None and selection.other_normalisation.normalisation == "thesis"
    best = selection.order[0]
    verdict = (out / "report.html").read_text().split('<p class="verdict">')[1].split("</p>")[0]
    assert f"By evidence (prior renormalised over the stable region) the best model is {best}: 2 ln K = " in verdict
    assert "Under the thesis&#x27; reading" in verdict or "Under the thesis' reading" in verdict


def test_the_typed_summary_reads_back_what_it_wrote(small_run):
    # summary.json is RunSummary.to_json(); reading it back gives the same objects, and the same file.
    _, a, b = small_run
    for document in (a, b):
        summary = RunSummary.from_json(document)
        assert summary.to_json() == document
        assert isinstance(summary.studies[next(iter(summary.studies))], StudySummary)
    study = RunSummary.from_json(a).studies["small A"]
    assert set(study.calibrated()) == {"PI", "SDOF body"}
    assert study.model_selection["occupied"].verdict.evidence_best == "PI"
    assert (
        study.structure.modes[0].frequency_hz.mean
        == a["studies"]["small A"]["structure"]["modes"][0]["frequency_hz"]["mean"]
    )
    broken = json.loads(json.dumps(a))
    broken["studies"]["small A"]["models"]["PI"]["n_draws"] = "many"
    with pytest.raises(HsiloopError, match=r"summary.json: studies.small A.models.PI.n_draws: .*received 'many'"):
        RunSummary.from_json(broken)
    with pytest.raises(HsiloopError, match=r"schema_version: expected \d+, received 1"):
        RunSummary.from_json({**a, "schema_version": 1})


def test_outputs_tables_figures_posteriors(small_run):
    import arviz as az

    folder, a, _ = small_run
    out = folder / "out-a"
    files = a["studies"]["small A"]["files"]
    for rel in (*files["figures"].values(), *files["posteriors"].values(), *files["tables"]):
        assert (out / rel).stat().st_size > 0, rel
    for rel in files["figures"].values():
        assert (out / rel).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    idata = az.from_netcdf(out / files["posteriors"]["PI"])
    assert "occupant1.kp" in idata.posterior and idata.posterior.attrs["seed"] >= 0
    # Lean files: evenly thinned to at most POSTERIOR_FILE_DRAWS ([outputs] posterior_draws), the thinning
    # recorded, the pointwise log-likelihood in single precision.
    stride = idata.posterior.attrs["output_stride"]
    assert idata.posterior.sizes["chain"] * idata.posterior.sizes["draw"] <= POSTERIOR_FILE_DRAWS and stride >= 1
    assert idata.log_likelihood["frf"].shape[:2] == (idata.posterior.sizes["chain"], idata.posterior.sizes["draw"])
    assert idata.log_likelihood["frf"].dtype == np.float32 and idata.posterior["sigma"].dtype == np.float64
    md = (out / "small_A" / "tables" / "bayes_factors_occupied.md").read_text()
    assert "PI" in md and "SDOF body" in md
    assert (out / "small_A" / "tables" / "predictive_scores.csv").stat().st_size > 0
    # The report's first paragraph under the thesis' normalisation names the winner and its 2 ln K (issue 13's bug).
    html = (out / "report.html").read_text()
    verdict = html.split('<p class="verdict">')[1].split("</p>")[0]
    assert "By evidence (the thesis&#x27; normalisation) the best model is PI: 2 ln K = " in verdict
    assert "By prediction (log score of the held-out hits D3)" in verdict and "Predictive scores" in html
    assert not list(out.rglob("*.tmp"))


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_report_renders_in_headless_chromium_with_every_figure(small_run, tmp_path):
    browser = _chromium()
    if browser is None:
        if os.environ.get("HSILOOP_REQUIRE_CHROMIUM"):
            pytest.fail("chromium is required here (.ci/run installs Debian's package) to test the report")
        pytest.skip("chromium is not installed")
    folder, a, b = small_run
    for out, summary in ((folder / "out-a", a), (folder / "out-b", b)):
        html = (out / "report.html").read_text()
        # The figures are the run's files, linked relative to the report (never fetched from anywhere else).
        assert '<img alt="' in html and "data:image" not in html
        assert "http" not in html.split("<body>")[1].split("</body>")[0].replace("http-equiv", "")
        n_figures = sum(len(s["files"]["figures"]) for s in summary["studies"].values())
        # Ask the browser itself: after loading, write how many images decoded to the title. The probe sits
        # beside the report so that the figures' relative links resolve as the report's do.
        probe = out / "probe.html"
        probe.write_text(
            html.replace(
                "</body>",
                "<script>window.addEventListener('load',()=>{const i=[...document.images];"
                "document.title='loaded '+i.filter(x=>x.complete&&x.naturalWidth>0).length+' of '+i.length;"
                "});</script></body>",
            )
        )
        proc = subprocess.run(
            [
                browser,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                f"--user-data-dir={tmp_path / ('profile-' + out.name)}",
                "--virtual-time-budget=10000",
                "--dump-dom",
                probe.as_uri(),
            ],
            check=False,
            capture_output=True,
            text=True,
            timeout=120,
        )
        probe.unlink()
        title = re.search(r"<title>(.*?)</title>", proc.stdout)
        assert title is not None, proc.stderr[-500:]
        assert title.group(1) == f"loaded {n_figures} of {n_figures}"


def _strip_times(summary: dict) -> dict:
    summary = json.loads(json.dumps(summary))
    for key in ("total_run_time_s", "phase_times_s", "workers"):
        summary.pop(key)
    for s in summary["studies"].values():
        s.pop("run_times_s")
    return summary


def test_resume_after_an_interruption_gives_the_same_summary(small_run, tmp_path, monkeypatch):
    folder, a, _ = small_run
    study = folder / "a.toml"
    out = tmp_path / "interrupted"
    original = pipeline_module._evidence

    def interrupted(prepared, name, result):
        if name == "SDOF body":
            raise KeyboardInterrupt
        return original(prepared, name, result)

    monkeypatch.setattr(pipeline_module, "_evidence", interrupted)
    # In this process (--workers 1) so that the patched stage runs; the fixture's
    # run used worker processes: the numbers must not depend on the schedule.
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 130
    assert not (out / "summary.json").exists()
    done = sorted(p.name for p in (out / ".hsiloop" / "checkpoints" / "small_A").iterdir())
    # Calibrations first, then the evidences (longest stages first); the sensitivity needs both evidences.
    assert done == [
        "evidence_PI.npz",
        "model_PI.npz",
        "model_SDOF_body.npz",
        "structure.npz",
    ]
    monkeypatch.setattr(pipeline_module, "_evidence", original)
    calls = []
    monkeypatch.setattr(pipeline_module, "_calibrate_structure", lambda p: calls.append(p) or pytest.fail("re-ran"))
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume", "--workers", "1"]) == 0
    resumed = json.loads((out / "summary.json").read_text())
    assert _strip_times(resumed) | {"studies": None} == _strip_times(a) | {"studies": None}
    strip = _strip_times(resumed)["studies"]["small A"], _strip_times(a)["studies"]["small A"]
    strip[0].pop("source"), strip[1].pop("source")
    assert _differences(strip[0], strip[1]) == []


def _differences(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}: only on one side" for k in set(a) ^ set(b)]
        for k in set(a) & set(b):
            out += _differences(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def test_simulate_then_run_from_files_reads_the_same_records(small_run, tmp_path):
    folder, _, _ = small_run
    records = tmp_path / "records"
    assert main(["simulate", str(folder / "a.toml"), "--out", str(records)]) == 0
    assert sorted(p.name for p in records.glob("*.csv")) == sorted(
        f"{c}_{r}.csv" for c in ("empty", "occupied") for r in ("D1", "D2", "D3")
    )
    from_files = prepare(load_study(records / "study.toml"))
    simulated = prepare(load_study(folder / "a.toml"))
    for c in ("empty", "occupied"):
        for o1, o2 in zip(from_files.conditions[c].observations, simulated.conditions[c].observations):
            np.testing.assert_allclose(o1.values, o2.values, rtol=1e-9)
    frfs = tmp_path / "frfs"
    assert main(["frf", str(records / "study.toml"), "--out", str(frfs)]) == 0
    table = np.loadtxt(frfs / "frf_occupied_D2.csv", delimiter=",", skiprows=2)
    assert table.shape[1] == 7 and np.all(np.isfinite(table))


# ---- bad input: exit 2, one line naming the problem, nothing written ------------------------------


def _bad_cases(tmp: Path) -> list[tuple[list[str], str]]:
    good = textwrap.dedent(STUDY_A)
    cases: list[tuple[str, str]] = [
        ("[study\nname = 'x'", "not valid TOML"),
        (good.replace('name = "small A"', 'nme = "small A"'), "did you mean 'name'"),
        (good.replace("seed = 11", "seed = -1"), "study.seed"),
        (good.replace("seed = 11", 'seed = "eleven"'), "expected an integer"),
        (good.replace('[models.PI]\noccupant = "PI"', '[models.PI]\noccupant = "PIX"'), "did you mean 'PI'"),
        (good.replace('priors = "table_4_3"', 'priors = "table_9_9"'), "table_9_9"),
        (good.replace('model = "SDOF"', 'model = "Beam"'), "structure.model"),
        (
            good.replace(
                'virtual_lab = { configuration = "A", seed = 3 }', 'virtual_lab = { configuration = "C", seed = 3 }'
            ),
            "configuration",
        ),
        (good.replace("n_points = 25", "n_points = 0"), "n_points"),
        (
            good.replace(
                'selection = { method = "peak", n_points = 25 }',
                'selection = { method = "band", omega_min_rad_s = 100.0, omega_max_rad_s = 100.2 }',
            ),
            "band",
        ),
        (
            good.replace(
                'selection = { method = "peak", n_points = 25 }',
                'selection = { method = "band", omega_min_rad_s = 38.0, omega_max_rad_s = 28.0 }',
            ),
            "omega_min_rad_s",
        ),
        (
            good.replace(
                'priors = "table_4_3"',
                'priors = { table = "table_4_3", kp = { distribution = "Uniform", lower = 5.0, upper = 1.0 } }',
            ),
            "lower must be < upper",
        ),
        (
            good.replace(
                'priors = "table_4_3"', 'priors = { table = "table_4_3", kp = { distribution = "Normal", mu = 1.0 } }'
            ),
            "Normal needs sigma",
        ),
        (
            good.replace(
                'priors = "table_4_3"',
                'priors = { table = "table_4_3", xx = { distribution = "Normal", mu = 1.0, sigma = 1.0 } }',
            ),
            "not a parameter",
        ),
        (good.replace('priors = "table_4_3"', 'priors = "table_4_3"\nstart = { kp = -1000.0, ti = 0.01 }'), "unstable"),
        (
            good.replace('priors = "table_4_6"', 'priors = "table_4_8"')
            .replace('occupant = "SDOFBody"', 'occupant = "TwoDOFBody"')
            .replace(
                'priors = "table_4_8"',
                'priors = { table = "table_4_8", c1 = { distribution = "Uniform", lower = 1.0e5, upper = 1.1e5 } }',
            ),
            "contradict each other",
        ),
        (good.replace("burn_in = 750", "burn_in = 1500"), "burn_in"),
        (good.replace("n_chains = 16", "n_chains = 1"), "n_chains"),
        (good.replace("[evidence]", '[evidence]\nmethods = ["nested"]'), "evidence.methods"),
        (
            good.replace('condition = "occupied"\npriors = "table_4_3"', 'condition = "seated"\npriors = "table_4_3"'),
            "seated",
        ),
        (good.replace("[frf.overrides.empty]", "[frf.overrides.emtpy]"), "emtpy"),
        (
            good.replace(
                'virtual_lab = { configuration = "A", seed = 3 }',
                '[[data.records]]\ncondition = "empty"\nrole = "D1"\npath = "missing.csv"\nforce_column = 1\n'
                "response_columns = [2]\ntime_column = 0",
            ),
            "no records for condition",
        ),
    ]
    # Record files: missing, wrong columns, NaN samples.
    header = "time_s,force_N,acceleration_m/s^2\n"
    t = np.arange(0, 2.0, 1 / 150)
    (tmp / "nan.csv").write_text(header + "\n".join(f"{x},{'nan' if i == 5 else 0.0},{0.0}" for i, x in enumerate(t)))
    (tmp / "ok.csv").write_text(header + "\n".join(f"{x},0.0,0.0" for x in t))

    def records(path: str, columns: str = "force_column = 1\nresponse_columns = [2]\ntime_column = 0") -> str:
        entries = "".join(
            f'[[data.records]]\ncondition = "{c}"\nrole = "{r}"\npath = "{path}"\n{columns}\n\n'
            for c in ("empty", "occupied")
            for r in ("D1", "D2", "D3")
        )
        return good.replace(
            '[data]\nvirtual_lab = { configuration = "A", seed = 3 }', "[data]\n" + entries.replace("[data]\n", "")
        )

    cases += [
        (records("missing.csv"), "file not found"),
        (records("ok.csv", "force_column = 1\nresponse_columns = [7]\ntime_column = 0"), "column"),
        (records("nan.csv"), "must hold finite samples"),
        (
            records("ok.csv", "force_column = 1\nresponse_columns = [2]"),
            "exactly one of 'time_column' and 'sampling_rate_hz'",
        ),
    ]
    out = []
    for i, (text, expect) in enumerate(cases):
        path = tmp / f"bad{i}.toml"
        path.write_text(text)
        out.append((["run", str(path), "--out", str(tmp / f"out{i}"), "--quiet"], expect))
    out += [
        (["run", str(tmp / "nowhere.toml"), "--out", str(tmp / "outx")], "study file not found"),
        (["run", str(tmp / "bad0.toml"), "--out", str(tmp / "outy"), "--resum"], "--resum"),
        (["simulate", str(EXAMPLES / "configuration_a.toml"), "--out", str(tmp / "outz"), "--format", "xlsx"], "xlsx"),
    ]
    return out


def test_malformed_inputs_exit_2_with_one_line_and_no_output(tmp_path, capsys):
    cases = _bad_cases(tmp_path)
    assert len(cases) >= 20
    for argv, expect in cases:
        code = main(argv)
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert code == 2, (argv, err)
        assert len(lines) == 1 and lines[0].startswith("hsiloop: error:"), (argv, err)
        assert expect in lines[0], (expect, lines[0])
        out = Path(argv[argv.index("--out") + 1])
        assert not out.exists() or not any(out.iterdir()), (argv, list(out.iterdir()))


def test_a_folder_that_is_not_an_hsiloop_run_is_refused(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.docx").write_text("keep me")
    assert main(["run", str(EXAMPLES / "configuration_a.toml"), "--out", str(out), "--quiet"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["thesis.docx"]


def test_parse_study_reports_toml_position():
    with pytest.raises(HsiloopError, match=r"inline.toml: not valid TOML: .*line 2"):
        parse_study("[study]\nname = \n", "inline.toml")


@pytest.mark.slow
def test_a_run_killed_by_sigterm_resumes_to_the_same_summary(small_run, tmp_path):
    """The parallel path, killed for real: a subprocess, SIGTERM once a model is checkpointed, then --resume."""
    import signal
    import sys
    import time

    folder, a, _ = small_run
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "hsiloop.cli",
        "run",
        str(folder / "a.toml"),
        "--out",
        str(out),
        "--quiet",
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    checkpoints = out / ".hsiloop" / "checkpoints" / "small_A"
    deadline = time.monotonic() + 300
    while not list(checkpoints.glob("model_*.npz")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be killed"
    workers = [p for p in _children_of(proc.pid) if "spawn_main" in _command_line(p)]
    assert len(workers) == 2
    done = {p.name for p in checkpoints.iterdir()}
    proc.send_signal(signal.SIGTERM)
    signalled = time.monotonic()
    _, err = proc.communicate(timeout=60)
    # Issue 12: the running stages are stopped, not waited for, and every completed one is kept; one line.
    assert time.monotonic() - signalled < 2.0
    assert done <= {p.name for p in checkpoints.iterdir()}
    assert proc.returncode == 130 and len(err.strip().splitlines()) == 1 and "--resume" in err
    assert not (out / "summary.json").exists()
    time.sleep(1.5)  # the workers watch their parent every 0.5 s
    assert [w for w in workers if "spawn_main" in _command_line(w)] == []
    assert subprocess.run([*command, "--resume"], check=False, capture_output=True, text=True).returncode == 0
    resumed = json.loads((out / "summary.json").read_text())
    x, y = _strip_times(resumed)["studies"]["small A"], _strip_times(a)["studies"]["small A"]
    x.pop("source"), y.pop("source")
    assert _differences(x, y) == []


def _command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _children_of(pid: int) -> set[int]:
    """Processes whose parent is ``pid``."""
    out = set()
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            text = status.read_text()
        except OSError:
            continue
        ppid = re.search(r"^PPid:\s+(\d+)", text, re.MULTILINE)
        if ppid and int(ppid.group(1)) == pid:
            out.add(int(status.parent.name))
    return out


def test_the_readme_study_snippet_is_a_valid_study():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = text.split("## The study file and the command line")[1].split("```toml")[1].split("```")[0]
    study = parse_study(block, "README.md snippet")
    assert study.name == "configuration A" and [m.name for m in study.models] == ["PI"]
    assert study.frf.for_condition("empty").exponential_tau_s == 1.0
