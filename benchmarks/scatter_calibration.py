"""Calibration under scatter between hits: the thesis' one-hit path against the between-hit gain model.

Replicate virtual-lab datasets of configuration A's empty structure whose hits scatter in gain (8 % by
default; each replicate's structure drawn from Table 3.1's prior, D1 one hit, D2 and D3 three each),
both readings calibrated on the same records in one run. Prints, per reading, the mean fraction of
held-out D3 points inside the 95 % predictive band, the coverage of each parameter's 95 % HPD interval,
the share of converged runs and the time.

    python benchmarks/scatter_calibration.py [--replicates 30] [--scatter 0.08]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_updating import scatter_replicates  # the slow test's own replicate loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=30)
    parser.add_argument("--scatter", type=float, default=0.08)
    args = parser.parse_args()
    print("| reading | mean D3 coverage | HPD coverage m, c, k | time [s] |")
    print("|---|---|---|---|")
    for reading in ("none", "gain"):
        start = time.perf_counter()
        coverage, parameters = scatter_replicates(args.replicates, between_hits=reading, gain_scatter=args.scatter)
        print(
            f"| between_hits = {reading} | {coverage:.3f} | {', '.join(f'{p:.2f}' for p in parameters)} | "
            f"{time.perf_counter() - start:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
