"""Model selection on measured-like records: a reduced version of ``benchmarks/model_selection.py`` (issue 11).

The benchmark fits six candidates to 20 replicates of five generating occupants and prints the confusion
matrices; these slow tests fit three candidates to one replicate (seed 100, the benchmark's first) of two
generating occupants, with the benchmark's own records, settings and reading of each criterion (its
module is loaded from its file, so the two cannot drift apart). They assert what the issue asks of every
replicate: the generating model is selected by the evidence (the thesis' reading, the default) and by
evidence and prediction together, and PD, the model the default once picked for a PI person's records, is
rejected. A run takes about 30 minutes on two cores. One refits a stored entry of the benchmark, so that
entries made at different commits stay comparable. A last test pins a known defect (strict xfail): the
2DOF body's preliminary fit misses its basin on the benchmark's records.
"""

from __future__ import annotations

import importlib.util
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hsiloop import SDOF, ClosedLoop
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.inference import calibrate, structure_prior_from, update

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "model_selection.py"


def _benchmark():
    spec = importlib.util.spec_from_file_location("model_selection_benchmark", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_benchmark_fits_again_only_candidates_whose_calibration_changed():
    bench = _benchmark()
    assert bench.REVISIONS["body2"] >= 2  # the 2DOF body's own starts
    old, new = {"status": "ok"}, {"status": "ok", "revision": bench.REVISIONS["body2"]}
    assert not bench._current("body2", old) and bench._current("body2", new)
    assert bench._current("PI", old) and bench._current("PI", {"revision": 1})  # unchanged since the first run
    assert not bench._all_current({"candidates": {"PI": old, "body2": old}})
    assert bench._all_current({"candidates": {"PI": old, "body2": new}})
    # A candidate removed from a stored dataset (to be fitted again) makes the dataset one to run.
    every = {name: new if name == "body2" else old for name in bench.CANDIDATES}
    assert not bench._to_fit({"candidates": every})
    assert bench._to_fit({"candidates": {k: v for k, v in every.items() if k != "PID"}})
    assert bench._to_fit({"candidates": {**every, "body2": old}})


def test_each_entry_names_the_code_that_made_it(monkeypatch, tmp_path):
    bench = _benchmark()
    bench.code_version.cache_clear()
    made = bench.code_version()
    checkout = Path(bench.hsiloop.__file__).resolve().parents[2]
    head = subprocess.run(["git", "rev-parse", "HEAD"], check=False, cwd=checkout, capture_output=True, text=True)
    if head.returncode == 0:  # a git checkout (CI clones one): the commit is HEAD's, dirty a bool
        assert made["commit"] == head.stdout.strip() and isinstance(made["dirty"], bool)
    # Outside a checkout (an installed wheel), no commit is claimed.
    fake = tmp_path / "site" / "hsiloop" / "__init__.py"
    fake.parent.mkdir(parents=True)
    monkeypatch.setattr(bench.hsiloop, "__file__", str(fake))
    bench.code_version.cache_clear()
    assert bench.code_version() == {"commit": None, "dirty": None, "versions": bench.software_versions()}
    assert bench.code_version()["versions"]["hsiloop"] == bench.hsiloop.__version__
    bench.code_version.cache_clear()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("generator", "candidates"),
    [("PI", ("PD", "PI", "body")), ("body", ("PD", "PI", "body"))],
)
def test_the_generating_model_is_selected_on_measured_like_records(generator, candidates):
    bench = _benchmark()
    settings = replace(bench.SETTINGS, between_hits="gain_and_drift")
    data = bench.dataset(generator, 100, settings, candidates=candidates)
    fitted = data["candidates"]
    assert fitted[generator]["status"] == "ok", fitted[generator]
    assert fitted[generator]["converged"], f"{generator}'s own fit did not converge"
    # The renormalised reading is not asserted: on PI's records it gives PID the 19 nats of PID's small stable
    # region and picks it (benchmarks/README.md); it is the other reading, not the default.
    for criterion in ("evidence (thesis)", "evidence and prediction together"):
        best, recovered = bench.selected(data, criterion)
        assert recovered, f"{criterion} selected {best} on {generator}'s records"
    pd = fitted["PD"]
    if pd["status"] == "ok":  # a PD that cannot follow the records is a failed fit, which rejects it too
        two_ln_k = 2.0 * (fitted[generator]["log_z_thesis"] - pd["log_z_thesis"])
        assert two_ln_k > 10.0, f"PD not rejected: 2 ln K = {two_ln_k:.1f}"


@pytest.mark.slow
def test_a_stored_entry_is_what_todays_code_computes():
    """PD on PI seed 116, stored at e5cba2a, fitted again: the benchmark's datasets add up only if it agrees.

    A stored entry made by a working tree between commits, or a calibration changed without a revision
    (:data:`REVISIONS`), makes entries of different commits incomparable: one in six of the entries drawn at
    random from those without a commit was 1.41 nats off (benchmarks/README.md). On this machine the refit is
    bit for bit the entry; the tolerances allow another BLAS whose last bits change the chains' path, so
    that the draws differ as two runs of the sampler do: ln Z by a few of its errors, the held-out and LOO
    sums by a few hundredths of a nat.
    """
    bench = _benchmark()
    stored = bench.stored("PI", 116)["candidates"]["PD"]
    assert stored["code"]["commit"].startswith("e5cba2a") and stored["status"] == "ok"
    settings = replace(bench.SETTINGS, between_hits="gain_and_drift")
    fitted = bench.dataset("PI", 116, settings, candidates=("PD",))["candidates"]["PD"]
    assert fitted["status"] == "ok", fitted
    tolerance = max(5.0 * np.hypot(stored["log_z_error"], fitted["log_z_error"]), 0.05)
    assert fitted["log_z_thesis"] == pytest.approx(stored["log_z_thesis"], abs=tolerance)
    assert fitted["log_prior_mass"] == pytest.approx(stored["log_prior_mass"], abs=tolerance)
    for kind in ("heldout", "loo"):
        assert len(fitted[kind]) == len(stored[kind])
        assert sum(fitted[kind]) == pytest.approx(sum(stored[kind]), abs=0.05), kind
    assert fitted["mean_log_likelihood"] == pytest.approx(stored["mean_log_likelihood"], abs=0.1)
    assert fitted["max_rhat"] == pytest.approx(stored["max_rhat"], abs=0.005)
    assert fitted["width_sensitivity"].keys() == stored["width_sensitivity"].keys()
    for factor, change in stored["width_sensitivity"].items():
        assert fitted["width_sensitivity"][factor] == pytest.approx(change, abs=tolerance), factor


class _Stop(Exception):
    """Stops a calibration after its preliminary fit."""


@pytest.mark.slow
# 101: the replicate where the chains, started near the old fit, never left the SDOF body's basin; 112: one
# outside the ten (100-109) on which hsiloop.inference.body_starts was measured.
@pytest.mark.parametrize("seed", [101, 112])
def test_a_2dof_body_preliminary_fit_reaches_the_generators_basin(monkeypatch, seed):
    bench = _benchmark()
    settings = replace(bench.SETTINGS, between_hits="gain_and_drift")
    prior = structure_prior_from(bench._empty_structure(seed, settings)).merged(bench.CANDIDATES["body2"][1]())
    generator = bench.GENERATORS["body2"]
    records = bench._observations(ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [generator]), seed + 10_000)
    objectives = []
    real = update._preliminary

    def spy(model, prior, base, l1, *args):
        fit = real(model, prior, base, l1, *args)
        objectives.append(float(0.5 * l1.n_points * np.log(fit.mse) - base.log_density(fit.theta[None, :])[0]))
        raise _Stop

    monkeypatch.setattr(update, "_preliminary", spy)
    truth = np.array([*CONFIGURATION_A_STRUCTURE.values(), *generator.values])
    for start in (None, truth):
        with pytest.raises(_Stop):
            calibrate(
                ClosedLoop(SDOF(), [type(generator)()]), prior, *records, rng=seed, settings=settings, start=start
            )
    default, from_truth = objectives
    # 10 nats: a fit in the generator's basin but not at its optimum; distinct basins differ by ~100.
    assert default <= from_truth + 10.0, f"preliminary fit {default:.1f} against {from_truth:.1f} from the truth"
