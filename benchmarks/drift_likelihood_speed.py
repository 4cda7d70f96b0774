"""The gain-and-drift likelihood's cost: drifts linearised at zero against recentred, and a decay drift that
scales every root's decay rate (evaluated from the roots) against one that shifts them all (H(s + Delta)),
side by side in one run.

A PI-occupied configuration A, four measured-like hits (D1 + D2 of the model-selection benchmark's first
replicate), 2000 draws near the truth; the median of five evaluations of each form.

    python benchmarks/drift_likelihood_speed.py
"""

from __future__ import annotations

import time

import numpy as np

from hsiloop import PI, SDOF, ClosedLoop
from hsiloop.configurations import CONFIGURATION_A_STRUCTURE
from hsiloop.inference import FRFLikelihood
from hsiloop.inference.distributions import TruncatedNormal
from hsiloop.measurements import estimate_frf, measured_like, simulate_hits


def main() -> None:
    truth = ClosedLoop(SDOF(**CONFIGURATION_A_STRUCTURE), [PI(kp=33.7, ti=0.036)])
    hits = simulate_hits(truth, rng=10_100, n_hits=4, test=measured_like())
    observations = [estimate_frf([h], exponential_tau_s=1.0, force_window_s=0.2).select_peak(25) for h in hits]
    priors = {
        "gain_scatter": TruncatedNormal(0.0, 0.1, 0.0, 0.5),
        "frequency_drift": TruncatedNormal(0.0, 0.005, 0.0, 0.05),
    }
    decay = {"scale": TruncatedNormal(0.0, 0.1, 0.0, 0.9), "shift": TruncatedNormal(0.0, 0.05, 0.0, 0.5)}
    rng = np.random.default_rng(0)
    theta = np.array([350.8, 28.9, 383e3, 33.7, 0.036, 1e-5]) * (1 + 1e-3 * rng.standard_normal((2000, 6)))
    times = {}
    for expansion, form in (
        ("first_order", "scale"),
        ("recentred", "scale"),
        ("first_order", "shift"),
        ("recentred", "shift"),
    ):
        likelihood = FRFLikelihood(
            ClosedLoop(SDOF(), [PI()]),
            observations,
            "magnitude",
            drift_expansion=expansion,
            decay_drift=decay[form],
            decay_form=form,
            **priors,
        )
        likelihood(theta[:10])  # warm-up
        runs = []
        for _ in range(5):
            start = time.perf_counter()
            likelihood(theta)
            runs.append(time.perf_counter() - start)
        times[expansion, form] = float(np.median(runs))
    print("| drifts | decay drift | 2000 draws [s] |")
    print("|---|---|---|")
    for (expansion, form), seconds in times.items():
        print(f"| {expansion} | {form} | {seconds:.3f} |")
    for form in ("scale", "shift"):
        ratio = times["recentred", form] / times["first_order", form]
        print(f"ratio recentred / first order ({form}): {ratio:.2f}")
    print(f"ratio scale / shift (recentred): {times['recentred', 'scale'] / times['recentred', 'shift']:.2f}")


if __name__ == "__main__":
    main()
