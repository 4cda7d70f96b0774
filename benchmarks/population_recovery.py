"""A population recovered from calibrated virtual-lab persons (issue 14): coverage of its mean and spread, and a pair.

Per replicate: persons drawn from a known PI population (log kp ~ N(ln 33.7, 0.25^2), log ti ~ N(ln 0.036,
0.30^2): Table 4.5's means, a spread like Table 4.15's three persons), each tested alone on configuration A's
structure with measured-like records (8 % gain scatter between hits, drift, delay, cleaned zeros; D1 one hit, D2
three, D3 one; exponential window of 1 s); the empty structure calibrated once (Table 3.1), each person's PI
calibrated with the structure's posterior as prior and Table 4.3's boxes; the population fitted to the persons'
posteriors (`hsiloop.crowds.fit_population`). Counts the replicates whose 95 % intervals of each population mean and
sd contain the truth (issue 14: >= 88 % over >= 20 replicates), and predicts a pair of two new persons from the
population, both on the structure at once (eq. 4.2), against the pair's own records: the share of their points inside
the 95 % band (configuration B's groups score 0.8 and more in the demo).

    python benchmarks/population_recovery.py [--replicates 20] [--start 0] [--persons 10] [--jobs 1] [--out DIR]
        [--report-only]

Replicate r uses seed 9000 + r, so ``--start 20 --replicates 10`` runs replicates 20-29, the same on every machine.

A replicate is eleven calibrations of minutes each (about 30 minutes on one core): see benchmarks/README.md for
how far it has been run.

Each replicate is cached in --out (JSON) and skipped when present: a stopped run continues.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one replicate per core: BLAS threads would only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hsiloop import PI, SDOF, ClosedLoop
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.crowds import fit_population
from hsiloop.errors import HsiloopError
from hsiloop.inference import FRFLikelihood, UpdateSettings, calibrate, structure_prior_from, thesis_priors
from hsiloop.inference.predictive import posterior_predictive
from hsiloop.measurements import estimate_frf, measured_like, simulate_hits

#: The true population (transformed space: log kp, log ti).
MEAN = np.log([33.7, 0.036])
SD = np.array([0.25, 0.30])
# Shorter chains than a study's (each extended until converged, up to 4x): eleven calibrations a replicate.
SETTINGS = UpdateSettings(
    n_tmcmc=500, n_chains=8, n_iterations=2000, burn_in=1000, max_iterations=8000, between_hits="gain_and_drift"
)


def _observations(model, seed: int):
    hits = simulate_hits(model, rng=seed, n_hits=5, test=measured_like())
    obs = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    return obs[0], obs[1:4], obs[4:]


def replicate(index: int, n_persons: int) -> dict:
    rng = np.random.default_rng(9000 + index)
    structure = SDOF(**CONFIGURATION_A_STRUCTURE)
    seed = 50_000 + 1000 * index
    empty = calibrate(
        ClosedLoop(SDOF()),
        thesis_priors("table_3_1", "structure"),
        *_observations(ClosedLoop(structure), seed),
        rng=seed,
        settings=SETTINGS,
    )
    prior = structure_prior_from(empty).merged(thesis_priors("table_4_3", "occupant1", ["kp", "ti"]))
    truths = np.exp(MEAN + SD * rng.standard_normal((n_persons, 2)))
    draws, noise, failed, unconverged, persons, priors = [], [], 0, 0, [], []
    likelihood_settings = None
    for p, (kp, ti) in enumerate(truths):
        loop = ClosedLoop(structure, [PI(kp=float(kp), ti=float(ti))])
        try:
            result = calibrate(
                ClosedLoop(SDOF(), [PI()]),
                prior,
                *_observations(loop, seed + 1 + p),
                rng=seed + 1 + p,
                settings=SETTINGS,
                label=f"person {p}",
            )
        except HsiloopError:
            failed += 1
            continue
        unconverged += not result.convergence.converged
        samples = result.samples()
        columns = [result.names.index(f"occupant1.{k}") for k in ("kp", "ti")]
        draws.append(samples[:, columns])
        priors.append(result.prior.marginal_log_density(["occupant1.kp", "occupant1.ti"]))
        # Each person's truth and posterior in the population's space (log kp, log ti), to read a miss by.
        logs = np.log(samples[:, columns])
        persons.append(
            {
                "truth_log": np.log([kp, ti]).tolist(),
                "mean_log": logs.mean(axis=0).tolist(),
                "sd_log": logs.std(axis=0).tolist(),
                "interval_95_log": np.percentile(logs, [2.5, 97.5], axis=0).T.tolist(),
                "converged": bool(result.convergence.converged),
            }
        )
        # The lab's error model (sigma and the between-hit scales), drawn jointly: a new pair's records share it.
        scales = result.hit_scales.reshape(-1, result.hit_scales.shape[2])
        noise.append(np.column_stack([samples[:, -1], scales]))
        likelihood_settings = result.likelihood
    # Each person's box prior (flat in kp and ti, so proportional to theta in log space) divided out of the
    # posterior; the earlier reading, the posteriors taken as the likelihoods, is kept beside it.
    population = fit_population(PI(), draws, rng=rng, prior_log_density=priors)
    naive = fit_population(PI(), draws, rng=np.random.default_rng(19_000 + index))

    def coverage(fitted) -> dict[str, bool]:
        iv = fitted.intervals()
        return {
            f"{kind} {name}": bool(iv[name][kind][0] <= truth <= iv[name][kind][1])
            for j, name in enumerate(("kp", "ti"))
            for kind, truth in (("mean", MEAN[j]), ("sd", SD[j]))
        }

    intervals = population.intervals()
    covered, covered_naive = coverage(population), coverage(naive)
    # A pair of two new persons from the true population, on the structure together, predicted from the fitted one.
    pair = np.exp(MEAN + SD * rng.standard_normal((2, 2)))
    loop = ClosedLoop(
        structure,
        {"a": PI(kp=float(pair[0, 0]), ti=float(pair[0, 1])), "b": PI(kp=float(pair[1, 0]), ti=float(pair[1, 1]))},
    )
    d1, d2, d3 = _observations(loop, seed + 999)
    model = ClosedLoop(SDOF(), {"a": PI(), "b": PI()})
    n = 4000
    people = population.draw_people(2 * n, rng=rng).reshape(n, 2, 2)
    structure_draws = empty.model_samples()[rng.integers(0, empty.model_samples().shape[0], n)]
    pooled = np.concatenate(noise)
    errors = pooled[rng.integers(0, pooled.shape[0], n)]
    samples = np.column_stack([structure_draws, people[:, 0], people[:, 1], errors[:, 0]])
    likelihood = FRFLikelihood(
        model,
        [d1, *d2, *d3],
        "magnitude",
        require_stable=True,
        gain_scatter=likelihood_settings.gain_scatter,
        frequency_drift=likelihood_settings.frequency_drift,
        decay_drift=likelihood_settings.decay_drift,
        noise_floor=likelihood_settings.noise_floor,
    )
    check = posterior_predictive(likelihood, samples, rng, n_draws=n, hit_scales=errors[:, 1:])
    return {
        "covered": covered,
        "covered_posterior_as_likelihood": covered_naive,
        "intervals": {name: {k: list(v) for k, v in kinds.items()} for name, kinds in intervals.items()},
        "truth": {"mean": MEAN.tolist(), "sd": SD.tolist()},
        "person_details": persons,
        "pair_coverage": float(check.coverage),
        "pair_truth_log": np.log(pair).tolist(),
        "failed": failed,
        "unconverged": unconverged,
        "persons": n_persons,
    }


def _oracle(result: dict, n_draws: int = 100_000) -> dict[str, bool]:
    """Whether the population's 95 % intervals from the persons' true (log) parameters hold the truth.

    The exact posterior of the normal population with a flat mean and uniform spreads given the
    persons' values themselves: tau^2 ~ InvGamma((n - 2) / 2, S / 2), mu | tau ~ N(mean, tau^2 / n).
    """
    phi = np.array([p["truth_log"] for p in result["person_details"]])
    n = phi.shape[0]
    rng = np.random.default_rng(0)
    out = {}
    for j, name in enumerate(("kp", "ti")):
        ss = np.sum((phi[:, j] - phi[:, j].mean()) ** 2)
        tau = np.sqrt((ss / 2) / rng.gamma((n - 2) / 2, size=n_draws))
        mu = phi[:, j].mean() + tau / np.sqrt(n) * rng.standard_normal(n_draws)
        for kind, draws, truth in (("mean", mu, MEAN[j]), ("sd", tau, SD[j])):
            lo, hi = np.percentile(draws, [2.5, 97.5])
            out[f"{kind} {name}"] = bool(lo <= truth <= hi)
    return out


def _path(out: Path, index: int) -> Path:
    return out / f"replicate_{index:03d}.json"


def _run(index: int, out: Path, n_persons: int) -> str:
    """One replicate, written to its JSON file when done (a stopped run loses only the replicates under way)."""
    start = time.perf_counter()
    result = replicate(index, n_persons)
    result["seconds"] = time.perf_counter() - start
    result["replicate"] = index
    _path(out, index).write_text(json.dumps(result, indent=1))
    return f"replicate {index}: {result}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=20)
    parser.add_argument("--start", type=int, default=0, help="first replicate's index")
    parser.add_argument("--persons", type=int, default=10)
    parser.add_argument("--out", default="benchmarks/results/population_recovery")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--jobs", type=int, default=1, help="replicates run at once, one process each")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = range(args.start, args.start + args.replicates)
    todo = [] if args.report_only else [r for r in wanted if not _path(out, r).exists()]
    if args.jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for line in pool.map(_run, todo, [out] * len(todo), [args.persons] * len(todo)):
                print(line, flush=True)
    else:
        for r in todo:
            print(_run(r, out, args.persons), flush=True)
    results = [json.loads(p.read_text()) for p in sorted(out.glob("replicate_*.json"))]
    if not results:
        print("no replicates yet")
        return
    keys = list(results[0]["covered"])
    # Replicates run before the box prior was divided out (no "covered_posterior_as_likelihood") are that reading.
    divided = [r for r in results if "covered_posterior_as_likelihood" in r]
    as_likelihood = [r.get("covered_posterior_as_likelihood", r["covered"]) for r in results]
    print(f"\n{len(results)} replicates of {results[0]['persons']} persons each\n")
    print("| quantity (transformed space) | prior divided out | posteriors as likelihoods |")
    print("|---|---|---|")
    for key in keys:
        print(
            f"| population {key} | {sum(r['covered'][key] for r in divided)}/{len(divided)} | "
            f"{sum(c[key] for c in as_likelihood)}/{len(as_likelihood)} |"
        )
    # The oracle: the same population model given each person's true parameters (no calibration at all). Its
    # misses are the sampling of ten persons; where it misses too, the calibrated persons are not the cause.
    detailed = [r for r in results if "person_details" in r]
    if detailed:
        oracle = [_oracle(r) for r in detailed]
        print("\n| quantity | oracle covers (true persons known) | calibrated agrees with the oracle |")
        print("|---|---|---|")
        for key in keys:
            agree = sum(o[key] == r["covered"][key] for o, r in zip(oracle, detailed))
            print(f"| population {key} | {sum(o[key] for o in oracle)}/{len(oracle)} | {agree}/{len(oracle)} |")
    pair = [r["pair_coverage"] for r in results]
    print(
        f"\npair predicted from the population: {np.mean(pair):.2f} of its records' points inside the 95 % band "
        f"(min {np.min(pair):.2f}); failed fits {sum(r['failed'] for r in results)}, unconverged "
        f"{sum(r['unconverged'] for r in results)}; {np.mean([r['seconds'] for r in results]):.0f} s a replicate"
    )


if __name__ == "__main__":
    main()
