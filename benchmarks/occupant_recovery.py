"""Occupied modes recovered on measured-like records: coverage of the true occupied frequency and damping.

Issue 10, section 5. For each generating occupant on configuration A's structure (the model-selection
benchmark's: PI with the thesis' means; a PID whose derivative action matters, kp 250 kg, td 0.07 s,
ti 0.02 s; an SDOF body at 5 Hz, damping ratio 0.4, 75 kg; a 75 kg mass) and each seed: measured-like
records (8 % gain scatter, frequency and damping drift, 3 ms delay, 0.5 N force noise, cleaned zeros; D1
one hit, D2 three, D3 one; exponential window of 1 s on every record), the empty structure calibrated once
per seed (Table 3.1), then the model of the generating kind (Table 4.3 boxes for controllers, the
literature body prior, a lognormal adult mass) with the structure's posterior as prior, under the
model-selection benchmark's settings and its gain-and-drift between-hit model. Counts the replicates whose
95 % HPD intervals of the occupied mode's frequency and damping ratio hold the truth (the bar: at least
88 % for each kind), the failed fits and the unconverged ones.

    python benchmarks/occupant_recovery.py [--replicates 20] [--start 0] [--occupants PI PID body mass] [--test frequency_drift=0]
                                           [--between-hits gain_and_drift] [--noise-floor 1e-3] [--out DIR] [--jobs 2]

Each replicate is cached as JSON in ``--out`` (by default ``benchmarks/results/occupant_recovery``, kept in
the repository so that a run spread over several sessions adds up); a stopped run continues, and the table
is printed from whatever is there (``--report``: the table only, nothing run; it lists the seeds missed and
the rms standardised error, the interval's centre minus the truth over its half-width / 1.96, which is
about 1 for intervals placed and sized right). Seed s's records are the same on every machine.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import partial
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one replicate per core: BLAS threads would only contend
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from model_selection import CANDIDATES, GENERATORS, TEST_OVERRIDES, _observations, mode_intervals
from model_selection import SETTINGS as SELECTION_SETTINGS

from hsiloop import SDOF, ClosedLoop
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.errors import HsiloopError
from hsiloop.inference import UpdateSettings, calibrate, structure_prior_from, thesis_priors

#: The generating occupant and its kind's prior, as in the model-selection benchmark.
OCCUPANTS = {kind: (GENERATORS[kind], CANDIDATES[kind][1]) for kind in ("PI", "PID", "body", "mass")}
#: The model-selection benchmark's settings, with its between-hit model (gain and drift, issue 10 section 1).
SETTINGS = replace(SELECTION_SETTINGS, between_hits="gain_and_drift")


def calibrate_empty(seed: int, settings: UpdateSettings = SETTINGS):
    """The empty structure calibrated on seed ``seed``'s records (the same for every generating occupant)."""
    return calibrate(
        ClosedLoop(SDOF()),
        thesis_priors("table_3_1", "structure"),
        *_observations(ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE)), seed),
        rng=seed,
        settings=settings,
    )


def replicate(kind: str, seed: int, empty, settings: UpdateSettings = SETTINGS) -> dict:
    """The generating kind's model calibrated on its occupied records; its occupied mode's 95 % HPD against the truth."""
    occupant, prior = OCCUPANTS[kind]
    truth_loop = ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [occupant])
    entry: dict = {"kind": kind, "seed": seed}
    model = ClosedLoop(SDOF(), [type(occupant)()])
    try:
        # The exponential window on the occupied records too: a mass leaves the structure lightly damped,
        # ringing past the record (the model is fitted at the window's shifted s, so the window is exact).
        result = calibrate(
            model,
            structure_prior_from(empty).merged(prior()),
            *_observations(truth_loop, seed + 10_000),
            rng=seed,
            settings=settings,
            label=kind,
        )
    except HsiloopError as exc:
        return entry | {"frequency": False, "damping": False, "note": str(exc)}
    return (
        entry
        | mode_intervals(result, occupant, seed)
        | {
            "max_rhat": result.convergence.max_rhat,
            "min_ess": result.convergence.min_ess,
            "note": "" if result.convergence.converged else "not converged",
        }
    )


def _path(out: Path, kind: str, seed: int) -> Path:
    return out / f"{kind}_{seed}.json"


def _run_seed(job: tuple[int, tuple[str, ...]], *, settings: UpdateSettings, out: Path, overrides: dict) -> list[dict]:
    """One seed's replicates of the given kinds, sharing one empty calibration; each cached as it finishes."""
    seed, kinds = job
    kinds = tuple(k for k in kinds if not _path(out, k, seed).exists())  # another run may have done them since
    if not kinds:
        return [json.loads(_path(out, k, seed).read_text()) for k in job[1]]
    TEST_OVERRIDES.update(overrides)  # worker processes do not inherit main()'s assignments under spawn
    start = time.perf_counter()
    empty = calibrate_empty(seed, settings)
    empty_seconds = time.perf_counter() - start
    entries = []
    for kind in kinds:
        start = time.perf_counter()
        entry = replicate(kind, seed, empty, settings)
        entry["seconds"] = time.perf_counter() - start
        entry["empty_seconds"] = empty_seconds
        _path(out, kind, seed).write_text(json.dumps(entry, indent=1))
        print(f"{kind} seed {seed}: {entry}", flush=True)
        entries.append(entry)
    return entries + [json.loads(_path(out, k, seed).read_text()) for k in job[1] if k not in kinds]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=20)
    parser.add_argument("--start", type=int, default=0, help="the first replicate: seeds 100 + start onwards")
    parser.add_argument("--occupants", nargs="+", default=list(OCCUPANTS), choices=list(OCCUPANTS))
    parser.add_argument(
        "--test",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override a measured-like setting, e.g. frequency_drift=0",
    )
    parser.add_argument("--between-hits", default=SETTINGS.between_hits, choices=["gain", "gain_and_drift", "none"])
    parser.add_argument("--noise-floor", type=float, default=SETTINGS.noise_floor)
    parser.add_argument("--max-iterations", type=int, default=SETTINGS.max_iterations, help="the cap per chain")
    parser.add_argument("--out", default="benchmarks/results/occupant_recovery", help="each replicate's JSON")
    parser.add_argument("--jobs", type=int, default=1, help="replicates run at once, one process each")
    parser.add_argument("--report", action="store_true", help="print the table of the replicates cached; run none")
    args = parser.parse_args()
    settings = replace(
        SETTINGS, between_hits=args.between_hits, noise_floor=args.noise_floor, max_iterations=args.max_iterations
    )
    TEST_OVERRIDES.update({k: float(v) for k, v in (item.split("=", 1) for item in args.test)})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [100 + r for r in range(args.start, args.start + args.replicates)]
    cached = {}
    for kind in args.occupants:
        for seed in seeds:
            if _path(out, kind, seed).exists():
                cached[kind, seed] = json.loads(_path(out, kind, seed).read_text())
    todo = [(seed, tuple(k for k in args.occupants if (k, seed) not in cached)) for seed in seeds]
    todo = [job for job in todo if job[1] and not args.report]
    run = partial(_run_seed, settings=settings, out=out, overrides=dict(TEST_OVERRIDES))
    if args.jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for entries in pool.map(run, todo):
                cached.update({(e["kind"], e["seed"]): e for e in entries})
    else:
        for job in todo:
            cached.update({(e["kind"], e["seed"]): e for e in run(job)})
    rows = {kind: [cached[kind, seed] for seed in seeds if (kind, seed) in cached] for kind in args.occupants}
    _print_table(rows)


def _standardised_error(entry: dict, name: str) -> float:
    """The interval's centre minus the truth, over its half-width / 1.96 (a normal posterior's z)."""
    low, high = entry[f"{name}_hdi"]
    return (0.5 * (low + high) - entry[f"{name}_true"]) / (0.5 * (high - low) / 1.96)


def _print_table(rows: dict[str, list[dict]]) -> None:
    """The coverage table of the replicates given, with the seeds missed and the rms standardised errors."""
    print(
        "\n| generating occupant | replicates | frequency covered | damping covered | failed fits | not converged "
        "| rms z frequency, damping |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind, results in rows.items():
        if not results:
            continue
        failed = sum(1 for e in results if e["note"] and e["note"] != "not converged")
        unconverged = sum(1 for e in results if e["note"] == "not converged")
        cells = []
        for name in ("frequency", "damping"):
            missed = [str(e["seed"]) for e in results if not e[name]]
            cells.append(f"{len(results) - len(missed)}" + (f" (misses {', '.join(missed)})" if missed else ""))
        rms = [
            float(np.sqrt(np.mean([_standardised_error(e, name) ** 2 for e in results if f"{name}_hdi" in e])))
            for name in ("frequency", "damping")
        ]
        print(
            f"| {kind} | {len(results)} | {cells[0]} | {cells[1]} | {failed} | {unconverged} "
            f"| {rms[0]:.2f}, {rms[1]:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
