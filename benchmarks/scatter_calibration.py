"""Calibration under scatter between hits: the thesis' one-hit path against the between-hit gain model.

Replicate virtual-lab datasets of configuration A's empty structure whose hits scatter in gain (8 % by
default; each replicate's structure drawn from Table 3.1's prior, D1 one hit, D2 and D3 three each),
both readings calibrated on the same records in one run. Prints, per reading, the mean fraction of
held-out D3 points inside the 95 % predictive band, the coverage of each parameter's 95 % HPD interval,
the share of converged runs and the time.

    python benchmarks/scatter_calibration.py [--replicates 30] [--scatter 0.08]
    python benchmarks/scatter_calibration.py --measured-like --readings gain_and_drift gain none

``--measured-like`` simulates the measured-like preset instead (8 % gain scatter, 0.2 % frequency
and 5 % damping drift, 3 ms delay, 0.5 N force noise, cleaned zeros, cut at 16 s).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_updating import scatter_replicates  # the slow test's own replicate loop

from hsiloop.measurements import measured_like


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=30)
    parser.add_argument("--scatter", type=float, default=0.08)
    parser.add_argument("--measured-like", action="store_true", help="the measured-like preset's records")
    parser.add_argument("--readings", nargs="+", default=["none", "gain"], choices=["none", "gain", "gain_and_drift"])
    args = parser.parse_args()
    test = measured_like() if args.measured_like else None
    print("| reading | mean D3 coverage | HPD coverage m, c, k | time [s] |")
    print("|---|---|---|---|")
    for reading in args.readings:
        start = time.perf_counter()
        coverage, parameters = scatter_replicates(
            args.replicates, between_hits=reading, gain_scatter=args.scatter, test=test
        )
        print(
            f"| between_hits = {reading} | {coverage:.3f} | {', '.join(f'{p:.2f}' for p in parameters)} | "
            f"{time.perf_counter() - start:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
