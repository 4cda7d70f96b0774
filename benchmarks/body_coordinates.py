"""The bodies' chains in log coordinates against the natural ones, side by side on the same records.

A body's masses, dampings and stiffnesses are positive, and the FRF fixes their ratios and an overall
scale: their posterior spreads in proportion to their size along a ray, which one Gaussian proposal
fits in logs only. ``UpdateSettings.body_coordinates`` chooses ``"log"`` (the default since 2026-12-21)
or ``"natural"`` (every earlier calibration). This script calibrates one candidate to datasets of
``model_selection.py`` under both (the same records, prior, seed and schedule: 3,000 iterations per
chain, extended by half until converged or at 12,000) and prints, per dataset and arm, whether the chains
converged, the iterations they took, max R-hat, min ESS, the wall time, and the held-out log score of
D3 (the same posterior must predict alike: their difference is sampling error only). Each run is kept
as JSON in ``--out`` and read back by a later call, so a stopped run continues; ``--report-only`` prints
what is there.

    python benchmarks/body_coordinates.py [--candidate body2] [--datasets body2:100 body2:101 body:100] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import model_selection as ms
import numpy as np

ARMS = ("natural", "log")
DEFAULT_DATASETS = ("body2:100", "body2:101", "body2:102", "body2:103", "body:100", "body:101")
OUT = Path(__file__).parent / "results" / "body_coordinates"


def _path(out: Path, candidate: str, generator: str, seed: int, arm: str) -> Path:
    return out / f"{candidate}_on_{generator}_{seed}_{arm}.json"


def _run(job: tuple[str, str, int, str, str]) -> str:
    candidate, generator, seed, arm, out = job
    # The benchmark's settings and between-hit model, the coordinates apart; the empty structure has no body.
    settings = replace(ms.SETTINGS, between_hits="gain_and_drift")
    empty = ms._empty_structure(seed, settings)
    records = ms.occupied_records(generator, seed)
    start = time.perf_counter()
    result = ms.calibrate_candidate(candidate, empty, records, seed, replace(settings, body_coordinates=arm))
    entry = {
        "candidate": candidate,
        "generator": generator,
        "seed": seed,
        "arm": arm,
        "converged": bool(result.convergence.converged),
        "iterations": int(result.mcmc.n_iterations),
        "max_rhat": float(result.convergence.max_rhat),
        "min_ess": float(result.convergence.min_ess),
        "seconds": time.perf_counter() - start,
        "heldout_elpd": float(result.heldout.elpd),
        "heldout_se": float(result.heldout.se),
    }
    _path(Path(out), candidate, generator, seed, arm).write_text(json.dumps(entry))
    return f"{candidate} on {generator} {seed}, {arm}: {entry['seconds']:.0f} s, converged {entry['converged']}"


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def report(entries: list[dict]) -> None:
    """Per dataset, both arms; then each arm's totals over the datasets that have both."""
    print(
        "| candidate on dataset | arm | converged | iterations | max R-hat | min ESS | time [s] | held-out D3 [nats] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    by = {(e["candidate"], e["generator"], e["seed"], e["arm"]): e for e in entries}
    pairs = sorted({k[:3] for k in by if all((*k[:3], a) in by for a in ARMS)})
    for key in pairs:
        for arm in ARMS:
            e = by[(*key, arm)]
            print(
                f"| {key[0]} on {key[1]} {key[2]} | {arm} | {'yes' if e['converged'] else 'no'} | {e['iterations']} "
                f"| {e['max_rhat']:.4f} | {e['min_ess']:.0f} | {e['seconds']:.0f} "
                f"| {e['heldout_elpd']:.2f} +- {e['heldout_se']:.2f} |"
            )
    if not pairs:
        return
    print(f"\n{len(pairs)} datasets with both arms")
    print("| arm | converged | median iterations | median max R-hat | median min ESS | total time [s] |")
    print("|---|---|---|---|---|---|")
    for arm in ARMS:
        rows = [by[(*k, arm)] for k in pairs]
        print(
            f"| {arm} | {sum(r['converged'] for r in rows)}/{len(rows)} | {_median([r['iterations'] for r in rows]):.0f} "
            f"| {_median([r['max_rhat'] for r in rows]):.4f} | {_median([r['min_ess'] for r in rows]):.0f} "
            f"| {sum(r['seconds'] for r in rows):.0f} |"
        )
    gaps = [abs(by[(*k, "log")]["heldout_elpd"] - by[(*k, "natural")]["heldout_elpd"]) for k in pairs]
    print(f"\nlargest held-out D3 difference between the arms: {max(gaps):.3f} nats")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--candidate", default="body2", choices=("body", "body2", "mass"))
    parser.add_argument("--datasets", nargs="*", default=list(DEFAULT_DATASETS), metavar="GENERATOR:SEED")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", default=str(OUT))
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    datasets = [(g, int(s)) for g, s in (d.split(":") for d in args.datasets)]
    # The arms alternate, so that the machine's load moves both alike.
    jobs = [(args.candidate, g, s, arm, str(out)) for g, s in datasets for arm in ARMS]
    todo = [j for j in jobs if not _path(out, j[0], j[1], j[2], j[3]).exists()]
    if todo and not args.report_only:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for line in pool.map(_run, todo):
                print(line, flush=True)
    report([json.loads(p.read_text()) for p in sorted(out.glob("*.json"))])


if __name__ == "__main__":
    main()
