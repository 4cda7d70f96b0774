"""Model selection recovered on measured-like records: confusion matrices by evidence (both readings) and by prediction.

Generating occupants on configuration A's structure, each physically distinct: PI with the thesis'
means (kp 33.7 kg, ti 0.036 s); a PID whose derivative action matters (kp 250 kg, td 0.07 s, ti 0.02
s: the best PI fit, structure within 1 % of its values, misses its FRF by 6.1 noise standard deviations
rms over the band, where the thesis' kp and ti with any stable td miss by less than one); an SDOF body at 5 Hz, damping ratio 0.4, 75 kg; a 2DOF body whose second stage matters (m1 62 kg, c1 2.3 kN s/m,
k1 110 kN/m, m2 19 kg, c2 145 N s/m, k2 14.3 kN/m: an upper body at 4.4 Hz, damping ratio 0.14 on its
own; the best SDOF-body fit, structure within 1 % of its values, misses its exact FRF by 8.0 times the
within-hit noise (0.6 % of the FRF on measured-like records) rms over the band, where the earlier choice, m1 55, c1 1500, k1 55e3, m2 20, c2 400, k2 60e3
with its second mode at 10.4 Hz, is matched to within 0.1 by an SDOF body); a 75 kg mass. Per replicate:
measured-like records (8 % gain scatter, frequency and damping drift, 3 ms delay, 0.5 N force noise,
cleaned zeros; D1 one hit, D2 three, D3 one, exponential window of 1 s), the empty structure
calibrated once (Table 3.1), then every candidate (PD, PI, PID: Table 4.3's boxes; SDOF and 2DOF
body: the literature priors; mass: a lognormal adult mass) with the structure's posterior as prior,
its evidence by Vegas (the renormalised value and the thesis' reading from the same run; by transitional
MCMC where Vegas' map is centred outside the prior's support, since 2026-12-21), its held-out log score of
D3 and PSIS-LOO on D1 + D2.

Each criterion selects the candidate with the highest value; a replicate counts as recovered when
the generating model is selected, or when the selected model is a simpler one nested in it and tied
with it (|2 ln K| < 2 for the evidence; an elpd difference within two standard errors for the
scores). Each predictive score is also read with the parsimony of Breiman's one-standard-error rule: the
candidate with the fewest parameters among those whose score the best one does not beat by two paired
standard errors (a 2DOF body whose PSIS-LOO ties the SDOF body's gives the tie to the SDOF body). A last
criterion reads evidence and prediction together, as the study's verdict does: the evidence winner
when neither the held-out score nor PSIS-LOO rejects it, "cannot tell" when one does (a verdict that
declines is counted apart from a wrong one; until 2026-12-21 the held-out score alone). A failed fit counts as a rejection of that candidate. Results are cached per dataset (JSON)
in ``--out``, and each finished candidate of a dataset under way in ``--out/partial``, so a run can be stopped and
continued; the matrices are printed from whatever is there.

    python benchmarks/model_selection.py [--replicates 20] [--generators PI PID body body2 mass] [--jobs 2]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one process per core: BLAS threads would only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import arviz as az
import numpy as np

import hsiloop
from hsiloop import PD, PI, PID, SDOF, ClosedLoop, Mass, SDOFBody, TwoDOFBody
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.errors import HsiloopError
from hsiloop.evidence import model_evidence, width_changes
from hsiloop.inference import UpdateSettings, calibrate, structure_prior_from, thesis_priors
from hsiloop.inference.distributions import LogNormal
from hsiloop.inference.scores import PredictiveScore, compare_scores, score_difference
from hsiloop.inference.tables import PriorSpec
from hsiloop.measurements import estimate_frf, measured_like, simulate_hits
from hsiloop.models import track_modes
from hsiloop.study.summary import software_versions
from hsiloop.study.summary_types import ScoreRanking
from hsiloop.study.verdict import TIE_N_SE, TIE_TWO_LN_K, prediction_rejection, width_overturn

GENERATORS = {
    "PI": PI(kp=33.7, ti=0.036),
    "PID": PID(kp=250.0, td=0.07, ti=0.02),
    "body": SDOFBody.from_modal(75.0, 5.0, 0.4),
    "body2": TwoDOFBody(m1=62.0, c1=2300.0, k1=1.1e5, m2=19.0, c2=145.0, k2=1.43e4),
    "mass": Mass(m=75.0),
}
CANDIDATES = {
    "PD": (PD, lambda: thesis_priors("table_4_3", "occupant1", ["kp", "td"])),
    "PI": (PI, lambda: thesis_priors("table_4_3", "occupant1", ["kp", "ti"])),
    "PID": (PID, lambda: thesis_priors("table_4_3", "occupant1")),
    "body": (SDOFBody, lambda: thesis_priors("body_sdof_literature", "occupant1")),
    "body2": (TwoDOFBody, lambda: thesis_priors("body_2dof_literature", "occupant1")),
    "mass": (Mass, lambda: PriorSpec({"occupant1.m": LogNormal(4.28, 0.21)}, description="adult mass")),
}
#: Simpler models nested in a generating one (PI and PD: a PID with td = 0 or 1/ti = 0; a mass: a rigid body).
NESTED = {"PID": ("PI", "PD"), "body2": ("body", "mass"), "body": ("mass",)}
# noise_floor: the records are cut while ringing (measured-like), see UpdateSettings and FRFLikelihood.
SETTINGS = UpdateSettings(
    n_tmcmc=1000, n_chains=16, n_iterations=3000, burn_in=1500, max_iterations=12_000, noise_floor=1e-3
)
#: Vegas' evaluations per iteration. 10,000 until 2026-12-20 (PI seed 100: errors 0.0006-0.019 nats, Vegas about a
#: third of a candidate's time); a quarter of that doubles the errors, still far below the 1-nat ties that decide.
VEGAS_NEVAL = 2_500
#: The occupant's parameters (from the models): a predictive criterion's tie goes to the simplest (``SIMPLEST``).
N_PARAMETERS = {name: kind().n_params for name, (kind, _) in CANDIDATES.items()}
SIMPLEST = ", simplest within 2 se"
#: The joint reading also declining where scaling every occupant prior's width changes the evidence winner.
WITH_WIDTHS = "evidence, prediction and prior widths together"
CRITERIA = (
    "evidence (renormalised)",
    "evidence (thesis)",
    "held-out D3 log score",
    "held-out D3 log score" + SIMPLEST,
    "PSIS-LOO",
    "PSIS-LOO" + SIMPLEST,
    "evidence and prediction together",
    WITH_WIDTHS,
)
#: What the combined criterion selects when evidence and prediction name different models.
CANNOT_TELL = "cannot tell"
#: The prior-width factors of the study's verdict (configuration A's study file): each candidate's ln Z change
#: with every occupant prior scaled, stored per dataset since 2026-12-21 (seed 106 on; earlier entries have none).
WIDTH_FACTORS = (0.1, 10.0)


def width_sensitivity(result, seed: int) -> dict[str, float | None]:
    """ln Z's change (the thesis' reading) with every occupant prior's width scaled by each of :data:`WIDTH_FACTORS`.

    :func:`hsiloop.evidence.width_changes`, as the study's sensitivity stage computes it (the importance ratio
    over 4000 of the model's draws), per candidate; None where the draws cannot tell.
    """
    changes = width_changes(result, seed, factors=WIDTH_FACTORS)
    return {f"{c.factor:g}": c.log_z_change for c in changes}


#: Overrides of the measured-like test (``--test frequency_drift=0``).
TEST_OVERRIDES: dict[str, float] = {}
#: Where the datasets are kept in the repository (``--out``'s default, run from the checkout's root).
RESULTS = Path(__file__).resolve().parent / "results" / "model_selection"


def stored(generator: str, seed: int, results: Path = RESULTS) -> dict | None:
    """Replicate ``seed`` of ``generator`` as stored in ``results`` (None if it has not been run)."""
    path = results / f"{generator}_{seed}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _observations(model, seed: int):
    hits = simulate_hits(model, rng=seed, n_hits=5, test=measured_like(**TEST_OVERRIDES))
    obs = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    return obs[0], obs[1:4], obs[4:]


def mode_intervals(result, occupant, seed: int) -> dict:
    """The 95 % HPD intervals of the occupied mode's frequency and damping ratio, the truth, and whether they hold it.

    Issue 10, section 5: the generating occupant's own fit, tracked from the empty mode on 2000 of its draws.
    """
    truth = track_modes(ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [occupant]))
    samples = result.model_samples()
    draws = samples[np.random.default_rng(seed).choice(samples.shape[0], min(2000, samples.shape[0]), replace=False)]
    tracked = track_modes(result.model, draws, check=False)
    out: dict = {}
    for name, values, true in (
        ("frequency", tracked.occupied.natural_frequency_hz[:, 0], truth.occupied.natural_frequency_hz[0]),
        ("damping", tracked.occupied.damping_ratio[:, 0], truth.occupied.damping_ratio[0]),
    ):
        lo, hi = az.hdi(values[np.isfinite(values)], hdi_prob=0.95)
        out |= {name: bool(lo <= float(true) <= hi), f"{name}_true": float(true), f"{name}_hdi": [float(lo), float(hi)]}
    return out


#: Candidates whose calibration changed since their cached entries were made; an entry of a lower revision
#: (none recorded is 1) is fitted again when the benchmark runs. 2: the two-DOF body's own starts
#: (hsiloop.inference.body_starts, 2026-12-20), after its preliminary fit missed its basin on every replicate.
REVISIONS = {"body2": 2}


def _current(name: str, entry: dict) -> bool:
    """Whether a cached candidate's entry was made by the current calibration (see :data:`REVISIONS`)."""
    return entry.get("revision", 1) >= REVISIONS.get(name, 1)


def calibrate_candidate(name: str, empty, records, seed: int, settings: UpdateSettings):
    """One candidate calibrated to one dataset's records, the empty structure's posterior as its prior."""
    kind, prior = CANDIDATES[name]
    return calibrate(
        ClosedLoop(SDOF(), [kind()]),
        structure_prior_from(empty).merged(prior()),
        *records,
        rng=seed,
        settings=settings,
        label=name,
    )


@functools.lru_cache(maxsize=1)
def code_version() -> dict:
    """The commit of the hsiloop being run, whether its source or this script differ from it, and the versions.

    The versions are the study summary's (:func:`hsiloop.study.summary.software_versions`).

    Stored with every candidate's entry since 2026-12-21: the 2DOF body's entry of body2 seed 100 (R-hat 1.0188,
    ESS 695) is reproduced by none of the commits around its run (ffacd74, aced110 and ad7400d all give R-hat 1.0436,
    ESS 99, bit-identical), so it came from a working tree between commits. None outside a git checkout.
    """
    root = Path(hsiloop.__file__).resolve().parents[2]  # src/hsiloop/__init__.py -> the checkout
    try:
        git = functools.partial(subprocess.run, cwd=root, capture_output=True, text=True, check=True, timeout=30)
        commit = git(["git", "rev-parse", "HEAD"]).stdout.strip()
        changed = git(["git", "status", "--porcelain", "--", "src", "benchmarks/model_selection.py"]).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None, "versions": software_versions()}
    return {"commit": commit, "dirty": bool(changed.strip()), "versions": software_versions()}


def case_parser(description: str, default_cases: list[str]) -> argparse.ArgumentParser:
    """The command line of a script that runs some of this benchmark's cases, ``GENERATOR:SEED:CANDIDATE`` each."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--cases", nargs="+", default=default_cases, metavar="GENERATOR:SEED:CANDIDATE")
    return parser


def cases(args: argparse.Namespace) -> list[tuple[str, int, str]]:
    """The parsed ``--cases``, and the machine they run on printed first (times compare only on one machine)."""
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    return [(g, int(seed), c) for g, seed, c in (case.split(":") for case in args.cases)]


def _partial_path(partial: Path, generator: str, seed: int, candidate: str) -> Path:
    """Where one finished candidate of a dataset under way is kept."""
    return partial / f"{generator}_{seed}_{candidate}.json"


@functools.lru_cache(maxsize=2)
def _empty_structure(seed: int, settings: UpdateSettings):
    """The empty structure calibrated on replicate ``seed``'s records: every generator of a replicate shares it.

    Deterministic (the same seed, the same posterior), so a worker that meets the replicate again reuses it.
    """
    return calibrate(
        ClosedLoop(SDOF()),
        thesis_priors("table_3_1", "structure"),
        *_observations(ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE)), seed),
        rng=seed,
        settings=settings,
        label="structure",
    )


def occupied_records(generator: str, seed: int):
    """Replicate ``seed``'s records (D1, D2, D3) of configuration A's structure with ``generator`` standing on it."""
    return _observations(ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [GENERATORS[generator]]), seed + 10_000)


def dataset(
    generator: str,
    seed: int,
    settings: UpdateSettings = SETTINGS,
    *,
    partial: Path | None = None,
    candidates: tuple[str, ...] = tuple(CANDIDATES),
    cached: dict | None = None,
) -> dict:
    """The candidates (all by default) fitted to one replicate of one generating occupant: scores, evidence, status.

    With ``partial`` (a folder), each candidate's entry is kept there as it finishes and read back by a later
    call, so that a dataset stopped half-way (18-30 minutes of one core on 2026-12-20) loses one candidate at
    most; a new process recalibrates the empty structure (the same seed, the same posterior). ``candidates`` names a
    subset, for the slow test's reduced version (``tests/test_selection_recovery.py``). ``cached`` (an earlier
    result of this dataset) gives the entries to keep where they are current (:data:`REVISIONS`).
    """
    empty = _empty_structure(seed, settings)
    records = occupied_records(generator, seed)
    out: dict = {"generator": generator, "seed": seed, "candidates": {}}
    for name in candidates:
        kept = None if partial is None else _partial_path(partial, generator, seed, name)
        earlier = (cached or {}).get("candidates", {}).get(name)
        if kept is not None and kept.exists():
            earlier = json.loads(kept.read_text())
        if earlier is not None and _current(name, earlier):
            out["candidates"][name] = earlier
            continue
        start = time.perf_counter()
        try:
            r = calibrate_candidate(name, empty, records, seed, settings)
            z = model_evidence(r, seed, normalisation="thesis", methods=("vegas",), neval=VEGAS_NEVAL, n_repeats=10)
            z = z["vegas"]
            if not z.details.get("centre_in_support", True):
                # Vegas' map off-centre (a posterior in several modes) converges slowly and its error does not
                # hold the miss (PID on mass seed 110: 2,500 evaluations 2-5 nats off TMCMC): TMCMC instead.
                z = model_evidence(r, seed, normalisation="thesis", methods=("tmcmc",))["tmcmc"]
            mode = mode_intervals(r, GENERATORS[generator], seed) if name == generator else None
            covered = None if mode is None else [mode["frequency"], mode["damping"]]
            out["candidates"][name] = {
                "status": "ok",
                "converged": bool(r.convergence.converged),
                "max_rhat": float(r.convergence.max_rhat),
                "min_ess": float(r.convergence.min_ess),
                "coverage": float(r.predictive.coverage),
                # The thesis' reading as computed; renormalised = thesis - log(prior mass in the stable region).
                "log_z_thesis": z.log_evidence,
                "log_z_renormalised": z.log_evidence - z.log_prior_mass,
                "log_prior_mass": z.log_prior_mass,
                "log_z_error": z.error,
                "evidence_method": z.method,
                # E_post[ln L] - ln Z is KL(posterior || prior): the Occam factor the evidence charges.
                "mean_log_likelihood": float(np.mean(r.mcmc.log_likelihood)),
                "heldout": r.heldout.pointwise.tolist(),
                "loo": r.loo.pointwise.tolist(),
                "loo_max_k": r.loo.max_pareto_k,
                "width_sensitivity": width_sensitivity(r, seed),
                "mode_covered": covered,
                "seconds": time.perf_counter() - start,
                "revision": REVISIONS.get(name, 1),
                "code": code_version(),
            }
        except HsiloopError as exc:
            out["candidates"][name] = {
                "status": "failed",
                "reason": str(exc),
                "seconds": time.perf_counter() - start,
                "revision": REVISIONS.get(name, 1),
                "code": code_version(),
            }
        if kept is not None:
            kept.parent.mkdir(parents=True, exist_ok=True)
            kept.write_text(json.dumps(out["candidates"][name]))
    return out


def _score(entry: dict, kind: str) -> PredictiveScore:
    values = np.asarray(entry[kind])
    return PredictiveScore(kind if kind == "loo" else "heldout", float(values.sum()), 0.0, values, 1)


def selected(data: dict, criterion: str) -> tuple[str, bool]:
    """The candidate a criterion selects, and whether that recovers the generator (or a tied nested model).

    ``"evidence and prediction together"`` is the reading of the study's verdict, by its own rule
    (:func:`hsiloop.study.verdict.prediction_rejection`): the evidence winner (the thesis' normalisation)
    unless some candidate's held-out D3 score, or its PSIS-LOO, beats it by two paired standard errors, then
    :data:`CANNOT_TELL` (evidence and prediction disagree), which is never a recovery.
    """
    ok = {n: c for n, c in data["candidates"].items() if c["status"] == "ok"}
    truth = data["generator"]
    if criterion == WITH_WIDTHS:  # the verdict's provisional rule too: a width that changes the evidence winner
        best, recovered = selected(data, "evidence and prediction together")
        if best == CANNOT_TELL:
            return best, recovered
        two_ln_k = {n: 2.0 * (ok[best]["log_z_thesis"] - c["log_z_thesis"]) for n, c in ok.items()}
        for factor in (f"{f:g}" for f in WIDTH_FACTORS):
            mine = ok[best]["width_sensitivity"][factor]  # None: the draws cannot tell, not checked (as in the study)
            change = {
                n: None
                if mine is None or c["width_sensitivity"][factor] is None
                else 2.0 * (mine - c["width_sensitivity"][factor])
                for n, c in ok.items()
            }
            if width_overturn(two_ln_k, change, best) is not None:
                return CANNOT_TELL, False
        return best, recovered
    if criterion == "evidence and prediction together":
        best, recovered = selected(data, "evidence (thesis)")
        for kind in ("heldout", "loo"):
            table = compare_scores({n: _score(c, kind) for n, c in ok.items()})
            if prediction_rejection(ScoreRanking.model_validate(table.as_dict()), best) is not None:
                return CANNOT_TELL, False
        return best, recovered
    if criterion.startswith("evidence"):
        key = "log_z_renormalised" if "renormalised" in criterion else "log_z_thesis"
        best = max(ok, key=lambda n: ok[n][key])
        tied = truth in ok and 2.0 * (ok[best][key] - ok[truth][key]) < TIE_TWO_LN_K
    else:
        kind = "heldout" if "D3" in criterion else "loo"
        best = max(ok, key=lambda n: sum(ok[n][kind]))
        if criterion.endswith(SIMPLEST):  # the fewest parameters among the scores the best does not reject

            def rejected(name: str) -> bool:
                diff, se = score_difference(_score(ok[best], kind), _score(ok[name], kind))
                return diff >= TIE_N_SE * se

            kept = [n for n in ok if n == best or not rejected(n)]
            best = min(kept, key=lambda n: (N_PARAMETERS[n], -sum(ok[n][kind])))  # equally simple: the better
        tied = False
        if truth in ok and best != truth:
            diff, se = score_difference(_score(ok[best], kind), _score(ok[truth], kind))
            tied = abs(diff) < TIE_N_SE * se
    return best, best == truth or (best in NESTED.get(truth, ()) and tied)


def _evidence_margin(data: dict) -> float:
    """The smallest margin, in combined Vegas errors, between an evidence winner and its runner-up (both readings)."""
    ok = [c for c in data["candidates"].values() if c["status"] == "ok"]
    if len(ok) < 2:
        return float("inf")
    margins = []
    for key in ("log_z_renormalised", "log_z_thesis"):
        first, second = sorted(ok, key=lambda c: c[key], reverse=True)[:2]
        error = float(np.hypot(first["log_z_error"], second["log_z_error"]))
        margins.append((first[key] - second[key]) / error if error > 0 else np.inf)
    return float(min(margins))


def _leaders(ok: dict, key: str) -> str:
    """The two best candidates by one quantity: 'A (value; B value)'."""
    if key in ("heldout", "loo"):
        values = {n: float(np.sum(c[key])) for n, c in ok.items()}
    else:
        values = {n: float(c[key]) for n, c in ok.items()}
    order = sorted(values, key=values.get, reverse=True)
    text = f"{order[0]} ({values[order[0]]:.1f}"
    if len(order) > 1:
        text += f"; {order[1]} {values[order[1]]:.1f}"
        if key in ("heldout", "loo"):
            diff, se = score_difference(_score(ok[order[0]], key), _score(ok[order[1]], key))
            text += f", difference {diff:.1f} +- {se:.1f}"
    return text + ")"


def per_dataset(results: list[dict]) -> None:
    """Print one line per dataset: the leaders of each criterion, the combined verdict, coverage and convergence."""
    print(
        "\n| dataset | evidence (thesis) | evidence (renormalised) | held-out D3 | PSIS-LOO | together "
        "| mode covered | not converged |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        ok = {n: c for n, c in r["candidates"].items() if c["status"] == "ok"}
        mode = ok.get(r["generator"], {}).get("mode_covered")
        covered = ", ".join("yes" if m else "no" for m in mode) if mode else "-"
        slow = [
            f"{n} ({c['seconds']:.0f} s" + (f", R-hat {c['max_rhat']:.3f})" if "max_rhat" in c else ")")
            for n, c in ok.items()
            if not c["converged"]
        ]
        failed = [f"{n} failed" for n, c in r["candidates"].items() if c["status"] != "ok"]
        print(
            f"| {r['generator']} {r['seed']} | {_leaders(ok, 'log_z_thesis')} | {_leaders(ok, 'log_z_renormalised')} "
            f"| {_leaders(ok, 'heldout')} | {_leaders(ok, 'loo')} | {selected(r, 'evidence and prediction together')[0]} "
            f"| {covered} | {', '.join(slow + failed) or '-'} |"
        )


def _rows(results: list[dict], generator: str, criterion: str) -> list[dict]:
    """One generator's datasets that a criterion can read (the width criterion: those fitted since it was stored)."""
    rows = [r for r in results if r["generator"] == generator]
    if criterion == WITH_WIDTHS:
        rows = [
            r for r in rows if all("width_sensitivity" in c for c in r["candidates"].values() if c["status"] == "ok")
        ]
    return rows


def report(results: list[dict]) -> None:
    """Print the confusion matrix and recovery rate of every criterion, and the failures."""
    generators = [g for g in GENERATORS if any(r["generator"] == g for r in results)]
    for criterion in CRITERIA:
        names = list(CANDIDATES) + (
            [CANNOT_TELL] if criterion in ("evidence and prediction together", WITH_WIDTHS) else []
        )
        print(f"\n{criterion}: rows generating, columns selected (recovered: selected, or a tied nested model)\n")
        print("| generating | " + " | ".join(names) + " | recovered |")
        print("|---|" + "---|" * (len(names) + 1))
        for g in generators:
            rows = _rows(results, g, criterion)
            picks = [selected(r, criterion) for r in rows]
            counts = [sum(1 for p, _ in picks if p == n) for n in names]
            print(f"| {g} | " + " | ".join(map(str, counts)) + f" | {sum(ok for _, ok in picks)}/{len(rows)} |")
    print("\noccupied mode of the generating model's own fit: 95 % HPD holds the truth (frequency, damping ratio)\n")
    print("| generating | frequency covered | damping covered |")
    print("|---|---|---|")
    for g in generators:
        marks = [r["candidates"][g].get("mode_covered") for r in results if r["generator"] == g]
        marks = [m for m in marks if m]
        if marks:
            print(f"| {g} | {sum(m[0] for m in marks)}/{len(marks)} | {sum(m[1] for m in marks)}/{len(marks)} |")
    print("\nrecovered per criterion (generating model selected, or a tied nested model)\n")
    print("| criterion | " + " | ".join(generators) + " |")
    print("|---|" + "---|" * len(generators))
    for criterion in CRITERIA:
        cells = []
        for g in generators:
            rows = _rows(results, g, criterion)
            cells.append(f"{sum(selected(r, criterion)[1] for r in rows)}/{len(rows)}")
        print(f"| {criterion} | " + " | ".join(cells) + " |")
    close = [r for r in results if _evidence_margin(r) < 3.0]
    print(
        f"\nevidence decisions within 3 combined Vegas errors of the runner-up: {len(close)} of {len(results)}"
        + "".join(f"; {r['generator']} seed {r['seed']}" for r in close)
    )
    print("\nfailed fits and unconverged chains per candidate (all replicates)\n")
    print("| candidate | failed | not converged |")
    print("|---|---|---|")
    for n in CANDIDATES:
        entries = [r["candidates"][n] for r in results if n in r["candidates"]]
        print(
            f"| {n} | {sum(e['status'] == 'failed' for e in entries)} | "
            f"{sum(e['status'] == 'ok' and not e['converged'] for e in entries)} |"
        )


def _all_current(data: dict) -> bool:
    return all(_current(name, entry) for name, entry in data["candidates"].items())


def _to_fit(data: dict) -> bool:
    """Whether a stored dataset has a candidate to fit: one of an earlier calibration, or one missing (removed)."""
    return not _all_current(data) or not set(CANDIDATES) <= set(data["candidates"])


def _run(job: tuple[str, int, str, dict]) -> str:
    generator, seed, path, overrides = job
    TEST_OVERRIDES.update(overrides["test"])  # worker processes do not inherit main()'s assignments under spawn
    start = time.perf_counter()
    partial = Path(path).parent / "partial"
    cached = json.loads(Path(path).read_text()) if Path(path).exists() else None
    data = dataset(
        generator, seed, replace(SETTINGS, between_hits=overrides["between_hits"]), partial=partial, cached=cached
    )
    data["seconds"] = time.perf_counter() - start  # of this call: a resumed dataset's cached candidates cost none
    Path(path).write_text(json.dumps(data))
    for name in CANDIDATES:  # the whole dataset is kept now
        _partial_path(partial, generator, seed, name).unlink(missing_ok=True)
    return f"{generator} seed {seed}: {data['seconds']:.0f} s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=20)
    parser.add_argument("--generators", nargs="+", default=list(GENERATORS), choices=list(GENERATORS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/model_selection")
    parser.add_argument("--report-only", action="store_true", help="print the matrices of the cached results")
    parser.add_argument("--per-dataset", action="store_true", help="also print one line per dataset")
    parser.add_argument(
        "--between-hits",
        default=SETTINGS.between_hits,
        choices=["gain", "gain_and_drift", "none"],
        help="the calibrations' model of the variability between hits (use a separate --out)",
    )
    parser.add_argument(
        "--test",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override a measured-like setting, e.g. frequency_drift=0 (use a separate --out)",
    )
    args = parser.parse_args()
    TEST_OVERRIDES.update({k: float(v) for k, v in (item.split("=", 1) for item in args.test)})
    overrides = {"test": dict(TEST_OVERRIDES), "between_hits": args.between_hits}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # Replicates outermost: a stopped run has the same number of replicates of every generator.
    jobs = [
        (g, 100 + r, str(out / f"{g}_{100 + r}.json"), overrides)
        for r in range(args.replicates)
        for g in args.generators
    ]
    # Missing datasets, and cached ones with a candidate to fit (again: REVISIONS), in the same order.
    todo = [j for j in jobs if not Path(j[2]).exists() or _to_fit(json.loads(Path(j[2]).read_text()))]
    if todo and not args.report_only:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for line in pool.map(_run, todo):
                print(line, flush=True)
    results = [json.loads(Path(j[2]).read_text()) for j in jobs if Path(j[2]).exists()]
    stale = [f"{d['generator']} {d['seed']}" for d in results if not _all_current(d)]
    if stale:  # counted below as they are: say which, until they are fitted again
        print(f"Datasets holding a candidate of an earlier calibration (REVISIONS): {', '.join(stale)}\n")
    report(results)
    if args.per_dataset:
        per_dataset(results)


if __name__ == "__main__":
    main()
