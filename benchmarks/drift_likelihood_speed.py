"""The gain-and-drift likelihood's cost: drifts linearised at zero against recentred, and a decay drift that
scales every root's decay rate (evaluated from the roots) against one that shifts them all (H(s + Delta)),
side by side in one run; then the default form's cost with the draws evaluated in cache-sized blocks
(``FRFLikelihood._NODE_BLOCK`` and ``_DRAW_BLOCK``, 64 since 2026-12-22) against the former blocks (1024 draws at
the quadrature nodes, all at once from the roots), for the sampler's 16 draws, TMCMC's 1000 and a scatter draw's 16000.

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
    blocks(observations, priors, decay["scale"])


def blocks(observations, priors, decay_drift) -> None:
    """The default likelihood at 16, 1000 and 16000 draws, the former blocks against the current, interleaved."""
    likelihood = FRFLikelihood(ClosedLoop(SDOF(), [PI()]), observations, "magnitude", decay_drift=decay_drift, **priors)
    current = (FRFLikelihood._NODE_BLOCK, FRFLikelihood._DRAW_BLOCK)
    settings = {"former (1024, all)": (1024, 10**9), f"current {current}": current}
    rng = np.random.default_rng(1)
    print("\n| draws | " + " | ".join(settings) + " | ratio |")
    print("|---|---|---|---|")
    for n, repeats in ((16, 50), (1000, 5), (16_000, 2)):
        theta = np.array([350.8, 28.9, 383e3, 33.7, 0.036, 1e-5]) * (1 + 1e-3 * rng.standard_normal((n, 6)))
        runs: dict[str, list[float]] = {label: [] for label in settings}
        values = {}
        for _ in range(repeats):  # interleaved, so that other load on the machine falls on both alike
            for label, (node_block, draw_block) in settings.items():
                FRFLikelihood._NODE_BLOCK, FRFLikelihood._DRAW_BLOCK = node_block, draw_block
                start = time.perf_counter()
                values[label] = likelihood(theta)
                runs[label].append(time.perf_counter() - start)
        FRFLikelihood._NODE_BLOCK, FRFLikelihood._DRAW_BLOCK = current
        first, second = values.values()
        if not np.array_equal(first, second):
            raise SystemExit("the blocks changed the log-likelihood: they must be element by element the same")
        former, now = (float(np.median(r)) for r in runs.values())
        print(f"| {n} | {1e3 * former:.1f} ms | {1e3 * now:.1f} ms | {former / now:.2f} |")


if __name__ == "__main__":
    main()
