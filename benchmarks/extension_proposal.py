"""Extensions of unconverged chains: the first run's proposal ("fixed") against one from every kept draw ("pooled").

``UpdateSettings.extension_proposal``. Each case is one candidate of ``model_selection.py`` calibrated to
one of its datasets with the benchmark's settings (the gain-and-drift model, 16 chains, 3,000 iterations
extended up to 12,000), once per arm from the same seed. The empty structure is calibrated under the same
arm, as a study would, so the occupied fit's prior differs between the arms where the empty fit needed an
extension. Prints, per case and arm, whether the chains converged, their iterations, the largest R-hat,
the smallest ESS and the time; side by side in one process, so the times compare on one machine.

    python benchmarks/extension_proposal.py [--cases body2:100:body2 body2:103:body2 PID:110:PI PI:100:body2]
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import model_selection as ms

ARMS = ("fixed", "pooled")


def run_case(generator: str, seed: int, candidate: str, arm: str) -> dict:
    """One candidate calibrated to one dataset under one arm: convergence, iterations, R-hat, ESS, seconds."""
    settings = replace(ms.SETTINGS, between_hits="gain_and_drift", extension_proposal=arm)
    empty = ms._empty_structure(seed, settings)
    start = time.perf_counter()
    result = ms.calibrate_candidate(candidate, empty, ms.occupied_records(generator, seed), seed, settings)
    return {
        "converged": bool(result.convergence.converged),
        "iterations": int(result.mcmc.n_iterations),
        "max_rhat": float(result.convergence.max_rhat),
        "min_ess": float(result.convergence.min_ess),
        "seconds": time.perf_counter() - start,
    }


def main() -> None:
    parser = ms.case_parser(
        __doc__.splitlines()[0], ["body2:100:body2", "body2:103:body2", "PID:110:PI", "PI:100:body2"]
    )
    todo = ms.cases(parser.parse_args())
    print("| candidate on records | arm | converged | iterations | max R-hat | min ESS | time [s] |")
    print("|---|---|---|---|---|---|---|")
    for generator, seed, candidate in todo:
        for arm in ARMS:
            r = run_case(generator, seed, candidate, arm)
            print(
                f"| {candidate} on {generator} {seed} | {arm} | {'yes' if r['converged'] else 'no'} | "
                f"{r['iterations']} | {r['max_rhat']:.4f} | {r['min_ess']:.0f} | {r['seconds']:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
