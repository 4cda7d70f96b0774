"""The model-selection benchmark's evidence (Vegas, 2,500 evaluations per iteration) against the study's two methods.

``model_selection.py`` reads ln Z from one Vegas run of 2,500 evaluations per iteration and 10 frozen-grid
iterations, a tenth of the study's default, to keep a dataset within minutes. This checks that economy on
stored cases: each case's candidate is calibrated again as the benchmark does today (the same seed), its
ln Z computed with the benchmark's call, and then with the study's defaults, Vegas at 20,000 evaluations and
20 iterations and transitional MCMC (5 runs of 2,000). Prints, per case, the stored value (and the commit
that made it, kept since 2026-12-21: an entry of an earlier commit need not be today's), the thesis' reading
by each method, and the benchmark's value's distance from the others in combined errors. ``--stored-only``
skips the study's methods.

    python benchmarks/selection_evidence.py [--cases PID:100:PID PID:100:body PI:100:PI PI:100:PID] [--stored-only]
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import model_selection as ms
import numpy as np

from hsiloop.evidence import model_evidence


def run_case(generator: str, seed: int, candidate: str, *, study_methods: bool = True) -> dict:
    """One stored candidate calibrated again; its ln Z (the thesis' reading) by the benchmark's call and the study's.

    ``study_methods=False`` skips the study's two methods (minutes of TMCMC): the stored value against today's
    calibration only.
    """
    settings = replace(ms.SETTINGS, between_hits="gain_and_drift")
    empty = ms._empty_structure(seed, settings)
    start = time.perf_counter()
    result = ms.calibrate_candidate(candidate, empty, ms.occupied_records(generator, seed), seed, settings)
    calibration_s = time.perf_counter() - start
    bench = model_evidence(
        result, seed, normalisation="thesis", methods=("vegas",), neval=ms.VEGAS_NEVAL, n_repeats=10
    )["vegas"]
    start = time.perf_counter()
    study = model_evidence(result, seed, normalisation="thesis") if study_methods else {}
    missing = (float("nan"), float("nan"))
    dataset = ms.stored(generator, seed)
    stored = None if dataset is None else dataset["candidates"].get(candidate)
    return {
        "stored": None if stored is None or stored.get("status") != "ok" else stored["log_z_thesis"],
        "bench": (bench.log_evidence, bench.error),
        "vegas": (study["vegas"].log_evidence, study["vegas"].error) if study else missing,
        "tmcmc": (study["tmcmc"].log_evidence, study["tmcmc"].error) if study else missing,
        "code": None if stored is None else stored.get("code", {}).get("commit"),
        "converged": bool(result.convergence.converged),
        "calibration_s": calibration_s,
        "evidence_s": time.perf_counter() - start,
    }


def _apart(a: tuple[float, float], b: tuple[float, float]) -> float:
    """|a - b| in combined standard errors."""
    return abs(a[0] - b[0]) / float(np.hypot(a[1], b[1]))


def main() -> None:
    parser = ms.case_parser(__doc__.splitlines()[0], ["PID:100:PID", "PID:100:body", "PI:100:PI", "PI:100:PID"])
    parser.add_argument(
        "--stored-only", action="store_true", help="compare the stored value with today's benchmark call only"
    )
    args = parser.parse_args()
    todo = ms.cases(args)
    print(
        "| candidate on records | converged | stored (its commit) | benchmark's call now | Vegas 20,000 | TMCMC | "
        "benchmark - Vegas [se] | benchmark - TMCMC [se] | calibration, evidence [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for generator, seed, candidate in todo:
        r = run_case(generator, seed, candidate, study_methods=not args.stored_only)
        stored = (
            "failed or absent"
            if r["stored"] is None
            else f"{r['stored']:.2f} ({r['code'][:7] if r['code'] else 'commit not kept'})"
        )
        print(
            f"| {candidate} on {generator} {seed} | {'yes' if r['converged'] else 'no'} | {stored} | "
            + " | ".join(
                f"{v:.2f} ± {e:.2f}" if np.isfinite(v) else "–" for v, e in (r["bench"], r["vegas"], r["tmcmc"])
            )
            + " | "
            + " | ".join(
                f"{d:.1f}" if np.isfinite(d) else "–"
                for d in (_apart(r["bench"], r["vegas"]), _apart(r["bench"], r["tmcmc"]))
            )
            + f" | {r['calibration_s']:.0f}, {r['evidence_s']:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
