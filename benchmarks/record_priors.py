"""Priors from the records (issue 16): how often the derived priors contain the virtual lab's true structure, and
the literature reference cases (Table 1.2's bodies, Table 1.1's slab predicted with each of them).

    python benchmarks/record_priors.py [--seeds 50]

For configurations A (SDOF) and B (two poles, one zero), clean ("thesis") and measured-like records, with one
and with three D1 hits: per parameter, the largest |truth - mean| / sd over the seeds and how many seeds put
the truth beyond two sds (for the uniform damping ranges: outside the range). Then the tables.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hsiloop.configurations import (
    CONFIGURATION_A_STRUCTURE,
    CONFIGURATION_B_STRUCTURE,
    configuration_a,
    configuration_b,
)
from hsiloop.identification import structure_priors
from hsiloop.literature import literature_table, table_1_1_predictions
from hsiloop.measurements import estimate_frf, measured_like, simulate_hits


def _z(entry, truth: float) -> float:
    s = entry.spec
    if s["distribution"] == "Uniform":
        return 0.0 if s["lower"] <= truth <= s["upper"] else np.inf
    return (truth - s["mu"]) / s["sigma"]


def coverage(seeds: int) -> None:
    print("| configuration | records | D1 hits | parameter: max abs z, seeds beyond 2 sd |")
    print("|---|---|---|---|")
    for config, truth, make, frf_options, options in (
        (
            "A",
            CONFIGURATION_A_STRUCTURE,
            lambda: configuration_a(None),
            {"exponential_tau_s": 1.0, "force_window_s": 0.2},
            {},
        ),
        (
            "B",
            CONFIGURATION_B_STRUCTURE,
            configuration_b,
            {"exponential_tau_s": 4.0, "force_window_s": 0.2},
            {"model": "PolesZeros", "band_rad_s": (18.0, 28.0)},
        ),
    ):
        for realism in ("thesis", "measured-like"):
            test = measured_like() if realism == "measured-like" else None
            for hits in (1, 3):
                z: dict[str, list[float]] = {}
                for seed in range(seeds):
                    recs = simulate_hits(make(), 5000 + seed, hits, test=test)
                    frfs = [estimate_frf([r], **frf_options) for r in recs]
                    for e in structure_priors(recs, frfs, **options).entries:
                        z.setdefault(e.parameter, []).append(abs(_z(e, truth[e.parameter])))
                cells = ", ".join(f"{k} {max(v):.2f}/{sum(x > 2 for x in v)}" for k, v in z.items())
                print(f"| {config} | {realism} | {hits} | {cells} |")


def tables() -> None:
    print("\nTable 1.2's bodies (75 kg person where the mass is a share), fixed base:\n")
    print("| body | parameters | natural frequencies [Hz] | damping ratios |")
    print("|---|---|---|---|")
    for row in literature_table(person_mass_kg=75.0):
        params = ", ".join(f"{k} {v:.4g}" for k, v in row["parameters"].items())
        print(
            f"| {row['name']} | {params} | {', '.join(f'{f:.2f}' for f in row['natural_frequency_hz'])} | "
            f"{', '.join(f'{z:.3f}' for z in row['damping_ratio'])} |"
        )
    rows = table_1_1_predictions()
    names = list(rows[0]["predicted"])
    print("\nTable 1.1 predicted from the empty and mass rows alone (frequency Hz / damping %):\n")
    print("| slab, row | modal mass [kg] | measured | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for r in rows:
        cells = " | ".join(f"{f:.2f} / {100 * z:.2f}" for f, z in (r["predicted"][n] for n in names))
        print(
            f"| {r['slab']}, {r['row']} | {r['modal_mass_kg']:.0f} | {r['measured'][0]:.1f} / {100 * r['measured'][1]:.1f} | "
            f"{cells} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    args = parser.parse_args()
    start = time.perf_counter()
    coverage(args.seeds)
    tables()
    print(f"\n{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
