"""Calibration time per candidate: the small-batch stability path against the array path, side by side.

A calibration's preliminary fits (least squares, Nelder-Mead, the occupant's start) evaluate their
objective one point at a time, and each point's prior and likelihood test the loop's stability; the
sampler's differential-evolution moves test 8 chains at a time. ``routh_hurwitz_batch`` builds the
Routh table of a batch in numpy at a fixed cost of about 0.3 ms for a degree-6 table whatever the
batch; batches of at most ``hsiloop.stability.SMALL_BATCH`` rows now take a row-by-row path in Python
floats with the same operations (the same verdicts, asserted here through identical results). This
script calibrates each candidate of ``model_selection.py`` to one of its datasets twice in one process,
once with the array path for every batch (``SMALL_BATCH = 0``, the code before the row path) and once
as shipped, with the same seed, (each ``--repeats`` times, alternated; the fastest of each kept) and prints both times, their ratio and whether the fits agree to the
last bit. The sampler runs a fixed, short schedule (``--iterations``, default 2,000 per chain with
1,000 burn-in, no extension), so the times compare like with like; the benchmark's own schedule runs
up to 12,000.

    python benchmarks/calibration_speed.py [--candidates PI PID body body2] [--generator body2] [--seed 103] [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import model_selection as ms
import numpy as np

import hsiloop.stability


def _calibrate(candidate: str, records, empty, seed: int, settings) -> tuple[float, np.ndarray]:
    start = time.perf_counter()
    result = ms.calibrate_candidate(candidate, empty, records, seed, settings)
    return time.perf_counter() - start, result.mcmc.samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", nargs="+", default=["PI", "PID", "body", "body2"], choices=list(ms.CANDIDATES))
    parser.add_argument("--generator", default="body2", choices=list(ms.GENERATORS))
    parser.add_argument("--seed", type=int, default=103)
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    settings = replace(
        ms.SETTINGS,
        n_iterations=args.iterations,
        burn_in=args.iterations // 2,
        max_iterations=args.iterations,
    )
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    empty = ms._empty_structure(args.seed, settings)
    records = ms.occupied_records(args.generator, args.seed)
    shipped = hsiloop.stability.SMALL_BATCH
    print(f"{args.generator} records, seed {args.seed}, {args.iterations} iterations per chain")
    print("| candidate | array path for every batch [s] | row path for small batches [s] | ratio | same draws |")
    print("|---|---|---|---|---|")
    for candidate in args.candidates:
        times: dict[int, list[float]] = {0: [], shipped: []}
        draws = {}
        for _ in range(args.repeats):  # alternated, the fastest of each kept: the machine's load moves both alike
            for small in (0, shipped):
                try:
                    hsiloop.stability.SMALL_BATCH = small
                    seconds, draws[small] = _calibrate(candidate, records, empty, args.seed, settings)
                finally:
                    hsiloop.stability.SMALL_BATCH = shipped
                times[small].append(seconds)
        before, after = min(times[0]), min(times[shipped])
        same = draws[0].shape == draws[shipped].shape and bool(np.array_equal(draws[0], draws[shipped]))
        print(f"| {candidate} | {before:.1f} | {after:.1f} | {before / after:.2f}x | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
