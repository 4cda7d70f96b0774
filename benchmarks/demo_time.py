"""Wall time of `hsiloop demo` (both example studies) and of each of its stages.

Runs the demo in a temporary folder exactly as the CLI does (no progress bar),
then prints the total wall time (process-level, imports excluded), the time of
writing the outputs, and every stage's time from summary.json.

    python benchmarks/demo_time.py
"""

from __future__ import annotations

import tempfile
import time

from hsiloop.demo import run_demo


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        summary = run_demo(f"{folder}/demo", progress=False)
        total = time.perf_counter() - start
    stage_total = 0.0
    print("| study | stage | wall time [s] |")
    print("|---|---|---|")
    for name, study in summary.studies.items():
        for stage, seconds in study.run_times_s.items():
            stage_total += seconds
            print(f"| {name} | {stage} | {seconds:.1f} |")
    phases = summary.phase_times_s
    print(
        f"\nsum of stage times: {stage_total:.1f} s, run in {phases['stages']:.1f} s of wall time by "
        f"{summary.workers} worker processes; simulating the records, FRFs and input checks: "
        f"{phases['prepare']:.1f} s; tables, figures, netCDF and report: {phases['outputs']:.1f} s; "
        f"total: {total:.1f} s (target: 180 s)"
    )


if __name__ == "__main__":
    main()
