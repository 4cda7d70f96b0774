"""Posterior sampling speed: hsiloop's vectorised chains vs one-draw-at-a-time random-walk Metropolis.

The PI model on configuration A (virtual-lab D2, 25 points, correlated errors):
the baseline is the thesis' method, one Metropolis chain that evaluates the
likelihood for one draw per step (the same likelihood code, called with one
row), given the same tuned proposal. Both are run to an ESS of at least
10,000 for every parameter (the baseline's time is measured on a shorter run
and scaled by its ESS rate, which is linear in the run length). Run from the
repository root:

    python benchmarks/sampler_speed.py
"""

from __future__ import annotations

import platform
import time
import warnings

import numpy as np

from hsiloop import PI, SDOF, ClosedLoop
from hsiloop.configurations import configuration_a
from hsiloop.inference import (
    FRFLikelihood,
    InverseGamma,
    JointPrior,
    Normal,
    Target,
    metropolis,
    summarize,
    thesis_priors,
    tmcmc,
)
from hsiloop.measurements import estimate_frf, simulate_hits

TARGET_ESS = 10_000
N_CHAINS = 256


def _problem():
    hits = simulate_hits(configuration_a(), rng=1)
    d2 = estimate_frf([hits[1]], force_window_s=0.2).select_peak(25)
    model = ClosedLoop(SDOF(), [PI()])
    like = FRFLikelihood(model, d2, require_stable=False)
    blocks = {
        **thesis_priors("table_4_2", "structure").blocks,
        **thesis_priors("table_4_3", "occupant1", ["kp", "ti"]).blocks,
    }
    rmse = 1e-4
    prior = JointPrior(like.names, {**blocks, "sigma": InverseGamma(10.0, 9 * rmse)}, stability_model=model)
    return Target(prior, like)


def _min_ess(chains, names):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summaries, _, _ = summarize(chains, names)
    return min(min(s.ess_bulk, s.ess_tail) for s in summaries)


def main() -> None:
    target = _problem()
    names = target.names
    # A pilot from a Gaussian around the generating values (both samplers get its covariance).
    truth = np.r_[configuration_a().values, 1e-4]
    reference = JointPrior(names, {n: Normal(v, abs(v) * 0.01) for n, v in zip(names, truth)})
    t0 = time.perf_counter()
    pilot = tmcmc(target, 0, n_samples=2000, reference=reference)
    t_pilot = time.perf_counter() - t0
    dim = len(names)
    cov = np.cov(pilot.samples, rowvar=False) * 2.38**2 / dim

    # ours: N_CHAINS chains, run length doubled until every parameter has ESS >= 10,000
    n_iter = 1000
    while True:
        e0 = target.n_evaluations
        t0 = time.perf_counter()
        run = metropolis(
            target, pilot.samples[:N_CHAINS], 1, n_iterations=n_iter, burn_in=n_iter // 4, proposal_covariance=cov
        )
        t_ours = time.perf_counter() - t0
        evals_ours = target.n_evaluations - e0
        ess_ours = _min_ess(run.samples, names)
        if ess_ours >= TARGET_ESS:
            break
        n_iter *= 2

    # baseline: one chain, one draw per likelihood call, no adaptation, same proposal
    rng = np.random.default_rng(2)
    chol = np.linalg.cholesky(run.proposal_covariance)
    theta = pilot.samples[0].copy()
    lp, ll = target.evaluate(theta[None, :])
    current = lp[0] + ll[0]
    n_base = 20_000
    kept = np.empty((n_base, dim))
    e0 = target.n_evaluations
    t0 = time.perf_counter()
    for i in range(n_base):
        prop = theta + chol @ rng.standard_normal(dim)
        lp, ll = target.evaluate(prop[None, :])
        value = lp[0] + ll[0]
        if np.log(rng.uniform()) < value - current:
            theta, current = prop, value
        kept[i] = theta
    t_base_run = time.perf_counter() - t0
    evals_base = target.n_evaluations - e0
    # ESS of one chain: split it in two halves so R-hat-style checks have two "chains".
    half = (n_base - n_base // 4) // 2
    ess_base = _min_ess(kept[n_base // 4 :][: 2 * half].reshape(2, half, dim), names)
    t_base = t_base_run * TARGET_ESS / ess_base

    print(f"machine: {platform.machine()}, python {platform.python_version()}, numpy {np.__version__}")
    print(f"TMCMC pilot (2000 particles, {len(pilot.betas) - 1} stages): {t_pilot:.2f} s")
    print(
        f"hsiloop: {N_CHAINS} chains x {n_iter} iterations, min ESS {ess_ours:,.0f} in {t_ours:.2f} s; "
        f"{evals_ours / t_ours:,.0f} likelihood evaluations/s"
    )
    print(
        f"one-draw RWM: {n_base} iterations, min ESS {ess_base:,.0f} in {t_base_run:.2f} s; "
        f"{evals_base / t_base_run:,.0f} likelihood evaluations/s; time to ESS {TARGET_ESS:,}: {t_base:.1f} s"
    )
    print(f"ratio (time to ESS {TARGET_ESS:,}): {t_base / t_ours:.0f}x (target: >= 50x)")


if __name__ == "__main__":
    main()
